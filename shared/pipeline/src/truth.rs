//! The truth process's step: the plant's outputs as shared-memory payloads (field mapping only).

use smsnav_config::Scenario;
use smsnav_geometry::quat_to_xyzw;
use smsnav_gnc::body::body_to_msg as body;
use smsnav_gnc::{ControlError, Controller, DriveCommand, NavSample};
use smsnav_msgs::{Commands, FLAG_END_OF_RUN, Header, MAX_JOINTS, Source, TruthState};
use smsnav_plant::{Options, Plant, PlantError, TruthOut};

fn joints(values: &[f64]) -> [f64; MAX_JOINTS] {
    let mut a = [0.0; MAX_JOINTS];
    a[..values.len()].copy_from_slice(values);
    a
}

/// The truth sample `seq`.
pub fn truth_state(o: &TruthOut, seq: u64, flags: u32) -> TruthState {
    let mut header = Header::new(Source::Truth, seq, o.t_ns);
    header.flags = flags;
    TruthState {
        header,
        base: body(&o.base),
        ee: body(&o.ee),
        r_cam_lvlh_m: o.cameras.map(|c| c.translation.vector.into()),
        q_lvlh_from_cam_xyzw: o.cameras.map(|c| quat_to_xyzw(&c.rotation)),
        q_lvlh_from_target_xyzw: quat_to_xyzw(&o.q_lvlh_from_target),
        omega_target_body_rad_s: o.omega_target_body.into(),
        sun_dir_lvlh: o.sun_dir_lvlh.into(),
        in_shadow: o.in_shadow as u32,
        n_joints: o.q_link.len() as u32,
        q_link_rad: joints(&o.q_link),
        qd_link_rad_s: joints(&o.qd_link),
        q_motor_rad: joints(&o.q_motor),
        qd_motor_rad_s: joints(&o.qd_motor),
    }
}

/// Building or running the truth with its flight software.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// The plant failed.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The controller failed.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// A call out of order (commands for another sample, a sample without the controller).
    #[error("truth: {0}")]
    Sequence(String),
}

/// The truth's sample sequence: samples `seq = 0 … duration / period` at `t = seq × period`,
/// the last flagged `FLAG_END_OF_RUN`, each the plant's output after advancing one truth period
/// (sample 0 is the initial state) under the commands of the previous sample's time, applied
/// zero-order hold until the next.
///
/// In-process ([`TruthRun::new`]) the scenario's flight software (`gnc::Controller`) computes
/// them at each sample ([`TruthRun::next_sample`]; a closed loop gets its estimates through
/// [`TruthRun::observe`]); the truth process ([`TruthRun::driven`]) gets them from the
/// controller process ([`TruthRun::next_state`], then [`TruthRun::apply`]).
pub struct TruthRun {
    plant: Plant,
    controller: Option<Controller>,
    next_seq: u64,
    last_seq: u64,
}

impl TruthRun {
    /// The scenario's truth flown by its flight software, with `options` (the processes use
    /// `Options::default()`).
    pub fn new(scenario: &Scenario, options: Options) -> Result<TruthRun, TruthError> {
        let mut t = TruthRun::driven(scenario, options)?;
        t.controller = Some(Controller::new(
            scenario,
            t.plant.nominal_model(),
            options.gravity,
        )?);
        Ok(t)
    }

    /// The scenario's truth under commands given from outside ([`TruthRun::apply`]).
    pub fn driven(scenario: &Scenario, options: Options) -> Result<TruthRun, TruthError> {
        Ok(TruthRun {
            plant: Plant::new(scenario, options)?,
            controller: None,
            next_seq: 0,
            last_seq: scenario.duration_ns / scenario.truth_period_ns,
        })
    }

    /// The plant (calibration errors, models).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The truth robot's seeded calibration errors as text (joint zero offsets in degrees,
    /// joint origin offsets in mm) and as JSON (the truth process's summary).
    pub fn calibration_report(&self) -> (String, String) {
        let cal = self.plant.calibration();
        let zero_deg: Vec<String> = cal
            .zero_offsets_rad
            .iter()
            .map(|z| format!("{:.4}", z.to_degrees()))
            .collect();
        let origin_mm: Vec<String> = cal
            .origin_offsets_m
            .iter()
            .map(|o| format!("[{:.2},{:.2},{:.2}]", o.x * 1e3, o.y * 1e3, o.z * 1e3))
            .collect();
        (
            format!("joint zero offsets {zero_deg:?} deg, joint origin offsets {origin_mm:?} mm"),
            format!(
                "{{\"zero_offsets_deg\":[{}],\"origin_offsets_mm\":[{}]}}",
                zero_deg.join(","),
                origin_mm.join(",")
            ),
        )
    }

    /// The flight software flying it (in-process).
    pub fn controller_mut(&mut self) -> Option<&mut Controller> {
        self.controller.as_mut()
    }

    /// Hands the controller a published estimate (closed loop; in publication order).
    pub fn observe(&mut self, e: NavSample) {
        if let Some(c) = self.controller.as_mut() {
            c.observe(e);
        }
    }

    /// Sequence number of the last sample.
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// The next sample's sequence number.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The next sample with the commands its own flight software computes for it (in-process):
    /// the plant's output, its payload, the commands' payload and the commands, or `None` after
    /// the last.
    pub fn next_sample(
        &mut self,
    ) -> Option<Result<(TruthOut, TruthState, Commands, DriveCommand), TruthError>> {
        let (out, state) = match self.next_state()? {
            Ok(x) => x,
            Err(e) => return Some(Err(e)),
        };
        let r = (|| {
            let controller = self
                .controller
                .as_mut()
                .ok_or_else(|| TruthError::Sequence("a driven truth has no controller".into()))?;
            let drive = controller.command(out.t_ns)?;
            self.plant.apply(drive.clone())?;
            let cmd = drive.to_msg(state.header.seq, state.header.flags & FLAG_END_OF_RUN);
            Ok((out, state, cmd, drive))
        })();
        if r.is_err() {
            self.next_seq = self.last_seq + 1;
        }
        Some(r)
    }

    /// The next sample's output and payload (advancing the plant under the commands in
    /// force), or `None` after the last; the sample's own commands are applied next.
    pub fn next_state(&mut self) -> Option<Result<(TruthOut, TruthState), TruthError>> {
        let seq = self.next_seq;
        if seq > self.last_seq {
            return None;
        }
        if seq > 0
            && let Err(e) = self.plant.advance_sample()
        {
            self.next_seq = self.last_seq + 1;
            return Some(Err(e.into()));
        }
        self.next_seq += 1;
        let out = self.plant.output();
        let flags = if seq == self.last_seq {
            FLAG_END_OF_RUN
        } else {
            0
        };
        let state = truth_state(&out, seq, flags);
        Some(Ok((out, state)))
    }

    /// Applies the commands of the last sample returned (a validated payload).
    pub fn apply(&mut self, c: &Commands) -> Result<(), TruthError> {
        let expected = self.next_seq.checked_sub(1);
        if expected != Some(c.header.seq) {
            return Err(TruthError::Sequence(format!(
                "commands {} for the sample after {expected:?}",
                c.header.seq
            )));
        }
        Ok(self.plant.apply(DriveCommand::from_msg(c))?)
    }

    /// The state at the last sample returned, before its commands (what
    /// [`TruthRun::restore`] continues from).
    pub fn snapshot(&self) -> Result<TruthSnapshot, TruthError> {
        let seq = self
            .next_seq
            .checked_sub(1)
            .ok_or_else(|| TruthError::Sequence("a snapshot before the first sample".into()))?;
        Ok(TruthSnapshot {
            seq,
            plant: self.plant.snapshot(),
        })
    }

    /// Continues from `s`: the next call must apply sample `s.seq`'s commands.
    pub fn restore(&mut self, s: &TruthSnapshot) -> Result<(), TruthError> {
        if s.seq > self.last_seq {
            return Err(TruthError::Sequence(format!(
                "a snapshot of sample {} in a run of {}",
                s.seq, self.last_seq
            )));
        }
        self.plant.restore(&s.plant)?;
        self.next_seq = s.seq + 1;
        Ok(())
    }
}

/// The truth's state at one sample, before its commands ([`TruthRun::snapshot`]), and its
/// file format: `SMSNTRU1`, then little-endian u64 sample, u64 time, u64 length, the state and
/// its compensation as f64.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSnapshot {
    /// The sample.
    pub seq: u64,
    /// The plant's state then.
    pub plant: smsnav_plant::PlantSnapshot,
}

const SNAPSHOT_MAGIC: &[u8; 8] = b"SMSNTRU1";

impl TruthSnapshot {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let p = &self.plant;
        let mut b = Vec::with_capacity(32 + 16 * p.x.len());
        b.extend_from_slice(SNAPSHOT_MAGIC);
        for v in [self.seq, p.t_ns, p.x.len() as u64] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for v in p.x.iter().chain(&p.comp) {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// From a file's bytes (`None` for anything else than a whole snapshot).
    pub fn from_bytes(b: &[u8]) -> Option<TruthSnapshot> {
        let word = |k: usize| -> Option<[u8; 8]> { b.get(8 * k..8 * k + 8)?.try_into().ok() };
        if word(0)? != *SNAPSHOT_MAGIC {
            return None;
        }
        let (seq, t_ns, n) = (
            u64::from_le_bytes(word(1)?),
            u64::from_le_bytes(word(2)?),
            u64::from_le_bytes(word(3)?) as usize,
        );
        if b.len() != 8 * (4 + 2 * n) {
            return None;
        }
        let v = |k: usize| word(4 + k).map(f64::from_le_bytes);
        Some(TruthSnapshot {
            seq,
            plant: smsnav_plant::PlantSnapshot {
                t_ns,
                x: (0..n).map(v).collect::<Option<_>>()?,
                comp: (n..2 * n).map(v).collect::<Option<_>>()?,
            },
        })
    }
}
