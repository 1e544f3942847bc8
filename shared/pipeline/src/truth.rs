//! The truth process's step: the plant's outputs as shared-memory payloads (field mapping only).

use smsnav_config::Scenario;
use smsnav_geometry::quat_to_xyzw;
use smsnav_gnc::{ControlError, Controller, DriveCommand, NavSample};
use smsnav_msgs::{BodyState, Commands, FLAG_END_OF_RUN, Header, MAX_JOINTS, Source, TruthState};
use smsnav_plant::plant::BodyOut;
use smsnav_plant::{Options, Plant, PlantError, TruthOut};

fn body(b: &BodyOut) -> BodyState {
    BodyState {
        r_lvlh_m: b.r_lvlh.into(),
        v_lvlh_m_s: b.v_lvlh.into(),
        q_lvlh_from_body_xyzw: quat_to_xyzw(&b.q_lvlh_from_body),
        omega_body_rad_s: b.omega_body.into(),
    }
}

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

/// The commands in force from sample `seq`.
pub fn commands(c: &DriveCommand, seq: u64, flags: u32) -> Commands {
    let mut header = Header::new(Source::Truth, seq, c.t_ns);
    header.flags = flags;
    Commands {
        header,
        torque_base_body_nm: c.torque_base_body.into(),
        force_base_body_n: c.force_base_body.into(),
        n_joints: c.tau_joint.len() as u32,
        _pad: 0,
        tau_joint_nm: joints(&c.tau_joint),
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
}

/// The truth process's sample sequence: samples `seq = 0 … duration / period` at
/// `t = seq × period`, the last flagged `FLAG_END_OF_RUN`, each the plant's output after
/// advancing one truth period (sample 0 is the initial state), under the commands of the
/// scenario's flight software (`gnc::Controller`), computed at each sample's time and applied
/// zero-order hold until the next. A closed loop gets its estimates through
/// [`TruthRun::observe`].
pub struct TruthRun {
    plant: Plant,
    controller: Controller,
    next_seq: u64,
    last_seq: u64,
}

impl TruthRun {
    /// The scenario's truth with `options` (the processes use `Options::default()`).
    pub fn new(scenario: &Scenario, options: Options) -> Result<TruthRun, TruthError> {
        let plant = Plant::new(scenario, options)?;
        let controller = Controller::new(scenario, plant.nominal_model(), options.gravity)?;
        Ok(TruthRun {
            plant,
            controller,
            next_seq: 0,
            last_seq: scenario.duration_ns / scenario.truth_period_ns,
        })
    }

    /// The plant (calibration errors, models).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The flight software flying it.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Hands the controller a published estimate (closed loop; in time order).
    pub fn observe(&mut self, e: NavSample) {
        self.controller.observe(e);
    }

    /// Sequence number of the last sample.
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// The next sample: the plant's output, its payload and the commands computed for it, or
    /// `None` after the last.
    pub fn next_sample(
        &mut self,
    ) -> Option<Result<(TruthOut, TruthState, Commands, DriveCommand), TruthError>> {
        let seq = self.next_seq;
        if seq > self.last_seq {
            return None;
        }
        let r = self.sample(seq);
        if r.is_err() {
            self.next_seq = self.last_seq + 1;
        }
        Some(r)
    }

    fn sample(
        &mut self,
        seq: u64,
    ) -> Result<(TruthOut, TruthState, Commands, DriveCommand), TruthError> {
        if seq > 0 {
            self.plant.advance_sample()?;
        }
        self.next_seq += 1;
        let out = self.plant.output();
        let drive = self.controller.command(out.t_ns)?;
        self.plant.apply(drive.clone())?;
        let flags = if seq == self.last_seq {
            FLAG_END_OF_RUN
        } else {
            0
        };
        let state = truth_state(&out, seq, flags);
        let cmd = commands(&drive, seq, flags);
        Ok((out, state, cmd, drive))
    }
}
