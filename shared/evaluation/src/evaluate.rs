//! The evaluation of published estimates against the truth of the same simulation time: one
//! [`Evaluator`] for the in-process runner and the logger process, so both compute the same
//! rows (and `summary::summarize` the same figures) from the same samples.
//!
//! It works on the shared-memory payloads (`TruthState`, `JointReadings`, `Estimate`), the only
//! form the logger has; conversions are exact (`BodyMotion::from_msg`), so an in-process run and a
//! recorded one give bit-identical rows.

use crate::RunError;
use crate::output::Row;
use nalgebra::{Isometry3, Vector6};
use smsnav_config::Scenario;
use smsnav_msgs::{Estimate, JointReadings, MAX_JOINTS, TruthState};
use smsnav_multibody::{BaseKind, Model, State, Workspace};
use smsnav_nav::{BodyMotion, NavState, body_from_msg};
use std::collections::VecDeque;

/// Truth samples kept ahead of the estimates at most (the flow window is far shorter; this
/// only bounds memory if the estimator stops while truth runs on), samples.
const MAX_TRUTH_BACKLOG: usize = 20_000;

/// The truth's base and tool frames of a truth sample, exactly as published.
pub fn truth_nav_state(ts: &TruthState) -> Result<NavState, RunError> {
    nav_state(&ts.base, &ts.ee)
}

/// The estimated state of an estimate, exactly as published.
pub fn estimate_nav_state(e: &Estimate) -> Result<NavState, RunError> {
    nav_state(&e.base, &e.ee)
}

fn nav_state(
    base: &smsnav_msgs::BodyState,
    ee: &smsnav_msgs::BodyState,
) -> Result<NavState, RunError> {
    let b = |x| body_from_msg(x).map_err(|e| RunError::Nav(format!("state: {e}")));
    Ok(NavState {
        base: b(base)?,
        ee: b(ee)?,
    })
}

/// Nominal forward kinematics for the kinematic reconstruction of the EE.
pub struct KinematicReconstruction {
    robot: Model,
    tool: usize,
    ws: Workspace,
}

impl KinematicReconstruction {
    /// From the scenario's nominal URDF and EE link.
    pub fn new(s: &Scenario) -> Result<Self, RunError> {
        let robot = Model::from_urdf_file(&s.urdf_path, BaseKind::Floating)
            .map_err(|e| RunError::Nav(e.to_string()))?;
        let tool = robot
            .frame_index(&s.file.chaser.ee_link)
            .ok_or_else(|| RunError::Nav(format!("no frame {}", s.file.chaser.ee_link)))?;
        let ws = Workspace::new(&robot);
        Ok(KinematicReconstruction { robot, tool, ws })
    }

    /// The EE pose (LVLH) from a base pose and the encoders' link angles (rad).
    pub fn ee_pose(
        &mut self,
        base: &Isometry3<f64>,
        q_link_rad: &[f64; MAX_JOINTS],
    ) -> Result<Isometry3<f64>, RunError> {
        let n = self.robot.n_joints();
        let twist = Vector6::zeros();
        let st = State {
            base_pose: base,
            base_twist: &twist,
            q: &q_link_rad[..n],
            qd: &[0.0; MAX_JOINTS][..n],
        };
        self.ws
            .kinematics(&self.robot, &st)
            .map_err(|e| RunError::Nav(e.to_string()))?;
        Ok(self.ws.frame_pose(&self.robot, self.tool))
    }
}

/// Pairs estimates with the truth sample and the encoder reading of their time, whatever
/// order the three streams arrive in (an estimate waits until both are known).
pub struct Evaluator {
    kin: KinematicReconstruction,
    truth: VecDeque<(u64, TruthState)>,
    joints: VecDeque<(u64, [f64; MAX_JOINTS])>,
    pending: VecDeque<Estimate>,
    /// Estimates dropped because the truth of their time never came.
    pub unmatched: u64,
}

impl Evaluator {
    /// For scenario `s`.
    pub fn new(s: &Scenario) -> Result<Self, RunError> {
        Ok(Evaluator {
            kin: KinematicReconstruction::new(s)?,
            truth: VecDeque::new(),
            joints: VecDeque::new(),
            pending: VecDeque::new(),
            unmatched: 0,
        })
    }

    /// A truth sample (in time order).
    pub fn on_truth(&mut self, ts: &TruthState) {
        self.truth.push_back((ts.header.t_sim_ns, *ts));
        if self.truth.len() > MAX_TRUTH_BACKLOG {
            self.truth.pop_front();
        }
    }

    /// An encoder reading (in time order).
    pub fn on_joints(&mut self, j: &JointReadings) {
        self.joints.push_back((j.header.t_sim_ns, j.q_link_rad));
        if self.joints.len() > MAX_TRUTH_BACKLOG {
            self.joints.pop_front();
        }
    }

    /// A published estimate (in time order).
    pub fn on_estimate(&mut self, e: &Estimate) {
        self.pending.push_back(*e);
    }

    /// The rows whose truth and encoder reading are known, in time order. `end`: the run is
    /// over, so an estimate still waiting never gets its truth (counted in `unmatched`).
    pub fn ready(&mut self, end: bool, out: &mut Vec<Row>) -> Result<(), RunError> {
        while let Some(e) = self.pending.front() {
            let t = e.header.t_sim_ns;
            let truth_known = self.truth.back().is_some_and(|(tt, _)| *tt >= t);
            let joints_known = self.joints.back().is_some_and(|(tj, _)| *tj >= t);
            if !(end || truth_known && joints_known) {
                break;
            }
            let e = self.pending.pop_front().expect("front exists");
            // older samples are of no further use: estimates come in time order
            while self.truth.front().is_some_and(|(tt, _)| *tt < t) {
                self.truth.pop_front();
            }
            let truth = self.truth.front().filter(|(tt, _)| *tt == t);
            // the last reading at or before t (encoders may run slower than truth)
            let q = self.joints.iter().rev().find(|(tj, _)| *tj <= t);
            let (Some((_, ts)), Some((_, q))) = (truth, q) else {
                self.unmatched += 1;
                continue;
            };
            let q = *q;
            while self.joints.len() > 1 && self.joints[1].0 <= t {
                self.joints.pop_front();
            }
            let est = estimate_nav_state(&e)?;
            let base = est.base.pose();
            out.push(Row {
                t_ns: t,
                seq: e.header.seq,
                truth: truth_nav_state(ts)?,
                est,
                sigma3: e.sigma3,
                nis: e.nis,
                n_measurements: e.n_measurements,
                n_rejected: e.n_rejected,
                flags: e.flags,
                kin_ee: self.kin.ee_pose(&base, &q)?,
            });
        }
        Ok(())
    }
}

/// Length of [`row_to_flat`]'s array.
pub const ROW_FLAT_LEN: usize = 2 + 4 * 13 + 24 + 4 + 7;

fn push_body(v: &mut Vec<f64>, b: &BodyMotion) {
    v.extend(
        b.r_lvlh
            .iter()
            .chain(b.v_lvlh.iter())
            .chain(b.q_lvlh_from_body.coords.iter())
            .chain(b.omega_body.iter()),
    );
}

fn body_at(v: &[f64]) -> BodyMotion {
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    BodyMotion {
        r_lvlh: Vector3::new(v[0], v[1], v[2]),
        v_lvlh: Vector3::new(v[3], v[4], v[5]),
        q_lvlh_from_body: UnitQuaternion::new_unchecked(Quaternion::new(v[9], v[6], v[7], v[8])),
        omega_body: Vector3::new(v[10], v[11], v[12]),
    }
}

/// A row as plain numbers (the logger's journal), bit for bit: integers below 2^53 are exact
/// in an f64, and the quaternions are stored as they are (no renormalization on the way back).
pub fn row_to_flat(r: &Row) -> Vec<f64> {
    let mut v = Vec::with_capacity(ROW_FLAT_LEN);
    v.push(r.t_ns as f64);
    v.push(r.seq as f64);
    for b in [&r.truth.base, &r.truth.ee, &r.est.base, &r.est.ee] {
        push_body(&mut v, b);
    }
    v.extend_from_slice(&r.sigma3);
    v.extend([
        r.nis,
        f64::from(r.n_measurements),
        f64::from(r.n_rejected),
        f64::from(r.flags),
    ]);
    let t = r.kin_ee.translation.vector;
    v.extend(t.iter().chain(r.kin_ee.rotation.coords.iter()));
    v
}

/// The inverse of [`row_to_flat`] (`None` for a wrong length).
pub fn row_from_flat(v: &[f64]) -> Option<Row> {
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};
    if v.len() != ROW_FLAT_LEN {
        return None;
    }
    let b = |k: usize| body_at(&v[2 + 13 * k..2 + 13 * (k + 1)]);
    let s = 2 + 4 * 13;
    let k = s + 24 + 4;
    Some(Row {
        t_ns: v[0] as u64,
        seq: v[1] as u64,
        truth: NavState {
            base: b(0),
            ee: b(1),
        },
        est: NavState {
            base: b(2),
            ee: b(3),
        },
        sigma3: std::array::from_fn(|i| v[s + i]),
        nis: v[s + 24],
        n_measurements: v[s + 25] as u32,
        n_rejected: v[s + 26] as u32,
        flags: v[s + 27] as u32,
        kin_ee: Isometry3::from_parts(
            Translation3::new(v[k], v[k + 1], v[k + 2]),
            UnitQuaternion::new_unchecked(Quaternion::new(v[k + 6], v[k + 3], v[k + 4], v[k + 5])),
        ),
    })
}
