//! The estimator's event-driven front end on the shared-memory payloads: commands, joint
//! readings and feature frames go in (any interleaving), and a frame is processed as soon as
//! the inputs cover its time (joints and commands up to the frame's time), in simulation-time
//! order. Out come estimates (propagated ones between updates, then the update's), the
//! update's innovations and a checkpoint. The estimator process and the in-process runner
//! both drive this type, so the same inputs give the same bits.

use crate::inputs::{InputRejection, Inputs};

// a checkpoint carries every constant parameter a filter point can hold
const _: () = assert!(crate::state::MAX_PARAMS == smsnav_msgs::CHECKPOINT_MAX_PARAMS);
use crate::state::NavState;
use crate::usque::{Filter, FilterError, Mat24, Published, StepReport};
use smsnav_msgs::{
    Commands, EST_FLAG_RESUMED, Estimate, EstimatorCheckpoint, Feature, FeatureFrameHeader, Header,
    Innovation, InnovationHeader, JointReadings, MAX_INNOVATIONS, Source,
};
use std::collections::VecDeque;

/// One output sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// An estimate (with its covariance, for the in-process evaluation).
    Estimate(Box<Estimate>, Box<Published>),
    /// The innovations of an update.
    Innovations(InnovationHeader, Vec<Innovation>),
    /// The checkpoint after an update.
    Checkpoint(Box<EstimatorCheckpoint>),
}

/// Counters of refused or skipped input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputCounters {
    /// Joint readings refused (out of order, wrong arm, invalid joints).
    pub joints_rejected: u64,
    /// Joint readings with a joint held as stuck (extrapolated instead of read).
    pub joints_stuck: u64,
    /// Commands refused.
    pub commands_rejected: u64,
    /// Frames refused (not after the last processed one).
    pub frames_rejected: u64,
    /// Features refused inside frames (non-finite, unknown) or gated.
    pub features_rejected: u64,
    /// Filter steps that failed and were skipped.
    pub steps_failed: u64,
}

/// The estimator.
pub struct Estimator {
    filter: Filter,
    inputs: Inputs,
    frames: VecDeque<(FeatureFrameHeader, Vec<Feature>)>,
    last_frame: Option<(u64, u64)>,
    seq: u64,
    resumed: bool,
    /// Refusals so far.
    pub counters: InputCounters,
    /// Why the last failed step failed (the process logs it; the library has no logger).
    pub last_error: Option<FilterError>,
    published: Vec<Published>,
}

impl Estimator {
    /// An estimator starting from `filter` (its state and time).
    pub fn new(filter: Filter) -> Estimator {
        let n = filter.model().n_joints();
        let inputs = Inputs::new(n).with_stuck_check(&filter.model().encoder_count_rad);
        Estimator {
            filter,
            inputs,
            frames: VecDeque::new(),
            last_frame: None,
            seq: 0,
            resumed: false,
            counters: InputCounters::default(),
            last_error: None,
            published: Vec::new(),
        }
    }

    /// Resumes from a checkpoint: state, covariance and time, and the last inputs it had
    /// consumed (to bracket the next interpolation). Publishing continues after its sequence.
    pub fn resume(mut filter: Filter, cp: &EstimatorCheckpoint) -> Result<Estimator, String> {
        let base = crate::state::body_from_msg(&cp.base).map_err(|e| e.to_string())?;
        let ee = crate::state::body_from_msg(&cp.ee).map_err(|e| e.to_string())?;
        let p = Mat24::from_row_slice(&cp.covariance);
        filter = Filter::new(
            filter.config().clone(),
            filter.model().clone(),
            cp.header.t_sim_ns,
            NavState { base, ee },
            &p,
        );
        filter.set_streaks(cp.nis_streak, cp.starved_frames);
        let n = filter.config().dim();
        match (
            filter.config().param_sigma.is_empty(),
            cp.chart_dim as usize,
        ) {
            (true, 0) => {}
            (false, m) if m == n => {
                let mut c = crate::state::Params::zeros();
                c.as_mut_slice()[..smsnav_msgs::CHECKPOINT_MAX_PARAMS].copy_from_slice(&cp.params);
                let p = nalgebra::DMatrix::from_fn(n, n, |i, j| {
                    cp.chart_covariance[i * smsnav_msgs::CHECKPOINT_MAX_CHART + j]
                });
                filter.restore_chart(&c, p).map_err(|e| e.to_string())?;
            }
            (_, m) => {
                return Err(format!(
                    "a checkpoint of a {m}-dimensional calibrated chart (0: the paper's filter) for a filter of dimension {n}"
                ));
            }
        }
        let mut e = Estimator::new(filter);
        e.inputs
            .push_commands(&cp.last_command)
            .map_err(|r| format!("checkpoint command: {r}"))?;
        e.inputs
            .push_joints(&cp.last_joints)
            .map_err(|r| format!("checkpoint joints: {r}"))?;
        e.last_frame = Some((cp.last_feature_seq, cp.last_feature_t_ns));
        e.seq = cp.header.seq + 1;
        e.resumed = true;
        Ok(e)
    }

    /// The filter.
    pub fn filter(&self) -> &Filter {
        &self.filter
    }

    /// A command (validated payload).
    pub fn on_commands(&mut self, c: &Commands) -> Result<(), InputRejection> {
        let r = self.inputs.push_commands(c);
        if r.is_err() {
            self.counters.commands_rejected += 1;
        }
        r
    }

    /// A joint reading (validated payload).
    pub fn on_joints(&mut self, j: &JointReadings) -> Result<(), InputRejection> {
        let r = self.inputs.push_joints(j);
        if r.is_err() {
            self.counters.joints_rejected += 1;
        }
        self.counters.joints_stuck = self.inputs.stuck_readings;
        r
    }

    /// A feature frame (structurally validated; bad features inside are refused per feature).
    /// Returns false when the frame is not after the last one accepted.
    pub fn on_frame(&mut self, h: &FeatureFrameHeader, features: &[Feature]) -> bool {
        let t = h.header.t_sim_ns;
        let last_t = self
            .frames
            .back()
            .map(|(f, _)| f.header.t_sim_ns)
            .or(self.last_frame.map(|l| l.1));
        if last_t.is_some_and(|l| t <= l) || t < self.filter.t_ns() {
            self.counters.frames_rejected += 1;
            return false;
        }
        self.frames.push_back((*h, features.to_vec()));
        true
    }

    /// Time up to which every input is known (the minimum over joints and commands), ns.
    pub fn inputs_until(&self) -> Option<u64> {
        Some(
            self.inputs
                .joints_until()?
                .min(self.inputs.commands_until()?),
        )
    }

    /// Processes every frame the inputs cover, appending the outputs.
    pub fn poll(&mut self, out: &mut Vec<Output>) {
        while let Some((h, _)) = self.frames.front() {
            let t = h.header.t_sim_ns;
            if self.inputs_until().is_none_or(|u| u < t) {
                break;
            }
            let (h, f) = self.frames.pop_front().expect("front exists");
            self.process(&h, &f, out);
        }
    }

    fn process(&mut self, h: &FeatureFrameHeader, f: &[Feature], out: &mut Vec<Output>) {
        let t1 = h.header.t_sim_ns;
        self.published.clear();
        let step = self.filter.step(t1, &self.inputs, f, &mut self.published);
        let report = match step {
            Ok(r) => r,
            Err(e) => {
                // never publish a broken state: skip the frame, keep the last good estimate
                self.counters.steps_failed += 1;
                self.last_error = Some(e);
                self.last_frame = Some((h.header.seq, t1));
                return;
            }
        };
        self.counters.features_rejected +=
            (report.invalid_features + report.gated_features + report.refused_features) as u64;
        self.last_frame = Some((h.header.seq, t1));
        let published = std::mem::take(&mut self.published);
        for p in &published {
            let mut flags = p.flags;
            if self.resumed {
                flags |= EST_FLAG_RESUMED;
                self.resumed = false;
            }
            let est = self.estimate_msg(p, flags, t1);
            out.push(Output::Estimate(Box::new(est), Box::new(p.clone())));
        }
        self.published = published;
        out.push(self.innovations_msg(h.header.seq, t1, &report));
        out.push(Output::Checkpoint(Box::new(self.checkpoint(h))));
        // a calibrated filter fits the joints' rates over the readings since its last step
        self.inputs.prune_before(t1);
    }

    fn estimate_msg(&mut self, p: &Published, flags: u32, t_frame_ns: u64) -> Estimate {
        let e = Estimate {
            header: Header::new(Source::Estimator, self.seq, p.t_ns),
            base: crate::state::body_to_msg(&p.state.base),
            ee: crate::state::body_to_msg(&p.state.ee),
            sigma3: p.sigma3(),
            nis: p.nis,
            n_measurements: p.n_measurements,
            n_rejected: p.n_rejected,
            flags,
            _pad: 0,
            t_frame_ns,
        };
        self.seq += 1;
        e
    }

    /// Innovations of the update of frame `frame_seq` (their sequence number: one message per
    /// processed frame; a failed step leaves a gap).
    fn innovations_msg(&self, frame_seq: u64, t_ns: u64, r: &StepReport) -> Output {
        let items: Vec<Innovation> = r
            .innovations
            .iter()
            .take(MAX_INNOVATIONS)
            .map(|i| Innovation {
                camera: i.id.camera,
                marker_id: i.id.marker,
                nu_px: [
                    i.measured_px[0] - i.predicted_px[0],
                    i.measured_px[1] - i.predicted_px[1],
                ],
                s_px2: i.s_px2,
                d2: if i.d2.is_finite() { i.d2 } else { f64::MAX },
                accepted: i.accepted as u32,
                _pad: 0,
            })
            .collect();
        let h = InnovationHeader {
            header: Header::new(Source::Estimator, frame_seq, t_ns),
            n_innovations: items.len() as u32,
            _pad: 0,
            nis: r.nis,
        };
        Output::Innovations(h, items)
    }

    fn checkpoint(&self, frame: &FeatureFrameHeader) -> EstimatorCheckpoint {
        let x = self.filter.state();
        let p = self.filter.covariance24();
        let mut cov = [0.0; 24 * 24];
        for i in 0..24 {
            for j in 0..24 {
                cov[24 * i + j] = p[(i, j)];
            }
        }
        let (j, c) = self.inputs.last_at_or_before(self.filter.t_ns());
        let n = self.filter.model().n_joints() as u32;
        let mut cp = EstimatorCheckpoint {
            header: Header::new(
                Source::Estimator,
                self.seq.saturating_sub(1),
                self.filter.t_ns(),
            ),
            base: crate::state::body_to_msg(&x.base),
            ee: crate::state::body_to_msg(&x.ee),
            covariance: cov,
            last_feature_seq: frame.header.seq,
            last_feature_t_ns: frame.header.t_sim_ns,
            nis_streak: self.filter.streaks().0,
            starved_frames: self.filter.streaks().1,
            ..EstimatorCheckpoint::default()
        };
        // a calibrated filter's own state: its parameters and its chart's covariance
        let s = self.filter.filter_state();
        if !self.filter.config().param_sigma.is_empty() {
            let n = s.p.nrows();
            cp.chart_dim = n as u32;
            cp.params
                .copy_from_slice(&s.x.c.as_slice()[..smsnav_msgs::CHECKPOINT_MAX_PARAMS]);
            for i in 0..n {
                for j in 0..n {
                    cp.chart_covariance[i * smsnav_msgs::CHECKPOINT_MAX_CHART + j] = s.p[(i, j)];
                }
            }
        }
        if let Some(j) = j {
            cp.last_joints.header = Header::new(Source::Encoders, 0, j.t_ns);
            cp.last_joints.n_joints = n;
            cp.last_joints.valid_mask = ((1u64 << n) - 1) as u32;
            cp.last_joints.q_link_rad = j.q;
            cp.last_joints.qd_link_rad_s = j.qd;
        }
        if let Some(c) = c {
            cp.last_command = c.message(Source::Truth, n);
        }
        cp
    }
}
