//! Flight software's control: the commands of every control period (the truth period, 100 Hz
//! default), zero-order hold, from the plan and — in closed loop — the published estimates.
//! Nothing of the truth enters: the target orbit is the onboard ephemeris ([`Ephemeris`], the
//! same RK4 as the truth's, so its bits match), the target attitude is the scenario's model (as
//! the filter's), the base and EE states are the estimator's.
//!
//! * **Feed-forward** (both modes): the flying-base inverse dynamics (RNEA) of the nominal rigid
//!   robot along the reference, with the predicted per-link gravity wrenches; the joints follow
//!   the reference *sequence* of the control ticks, with rates and accelerations its central
//!   differences one tick ahead; the drives get `τ_ff + J_m N² q̈_ref` and close their position
//!   loops on the motor encoders around `q_ref`, `q̇_ref` (inside the plant).
//! * **`open_loop`**: the plan alone; the commands are a function of the reference (the paper's
//!   and the default scenario's; bit-identical to the plant's former built-in controller).
//! * **`closed_loop`**: the base's PD station-keeping on the estimated base (between estimates
//!   the last one propagated with the controller's own correction), and the arm's tool pose
//!   corrected by integral action on the estimated EE-to-goal error at every filter update
//!   (blended in over `ee_blend_s`, so the joint references stay smooth); from
//!   `pregrasp_start_s` the goal moves from the plan's tool pose to the pre-grasp pose on the
//!   spinning target's handle, then along the approach axis onto it; capture when the estimated
//!   EE has met the tolerances for `hold_s`.
//! * **hold** (closed loop only): entered when the newest estimate is older than
//!   `estimate_silence_s` or flagged inconsistent (the filter's divergence monitor), or, from
//!   the pre-grasp start, flagged degraded or with a position 3σ above its bound; the mission clock ramps to a stop over `ramp_s` (the
//!   base keeps station on its plan of that moment, the arm's tool pose freezes), and resumes
//!   after `healthy_updates_to_resume` healthy filter updates. Each transition is an event.

use crate::capture::{BodyMotion, CaptureMonitor, Grasp, smooth};
use crate::guidance::{BodyRef, Guidance, GuidanceError, Posture, Reference};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use smsnav_config::{ControlMode, Scenario};
use smsnav_multibody::{Force, Model, Motion, State, Workspace};
use smsnav_orbit::{Environment, Gravity, LvlhFrame, TargetAttitude};

use smsnav_msgs::{
    CONTROL_FLAG_CAPTURED, CONTROL_MODE_CLOSED_LOOP, CONTROL_MODE_HOLD, CONTROL_MODE_OPEN_LOOP,
};

/// Errors of the controller.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// Guidance failed (IK).
    #[error(transparent)]
    Guidance(#[from] GuidanceError),
    /// The dynamics failed.
    #[error("dynamics: {0}")]
    Dynamics(String),
    /// The scenario and the robot disagree, or ticks out of order.
    #[error("control: {0}")]
    Scenario(String),
}

/// The commands of one control period (zero-order hold from `t_ns`).
#[derive(Debug, Clone, PartialEq)]
pub struct DriveCommand {
    /// Time from which they hold, ns.
    pub t_ns: u64,
    /// Base torque about the base origin, N·m, base axes.
    pub torque_base_body: Vector3<f64>,
    /// Base force, N, base axes (the thrusters are body-fixed).
    pub force_base_body: Vector3<f64>,
    /// Link-side joint torque commands to the drives, N·m: `τ_ff + J_m N² q̈_ref`.
    pub tau_joint: Vec<f64>,
    /// Feed-forward link torques τ_ff, N·m.
    pub tau_ff: Vec<f64>,
    /// The drives' joint reference, rad (at `t_ns`; ramped with `qd_ref` inside the period).
    pub q_ref: Vec<f64>,
    /// Its rate, rad/s.
    pub qd_ref: Vec<f64>,
    /// Its acceleration, rad/s².
    pub qdd_ref: Vec<f64>,
    /// `smsnav_msgs::CONTROL_MODE_*`.
    pub mode: u32,
    /// `smsnav_msgs::CONTROL_FLAG_*`.
    pub flags: u32,
    /// Why it holds (`smsnav_msgs::HOLD_REASON_*`; 0 unless holding).
    pub hold_reason: u32,
    /// The mission clock at this tick, s (real time in open loop).
    pub mission_time_s: f64,
    /// Time the controller declared capture (on its estimate), ns.
    pub captured_ns: Option<u64>,
}

impl DriveCommand {
    /// As the commands payload of tick `seq` (header `flags`).
    pub fn to_msg(&self, seq: u64, flags: u32) -> smsnav_msgs::Commands {
        use smsnav_msgs::MAX_JOINTS;
        let joints = |v: &[f64]| {
            let mut a = [0.0; MAX_JOINTS];
            a[..v.len()].copy_from_slice(v);
            a
        };
        let mut header = smsnav_msgs::Header::new(smsnav_msgs::Source::Controller, seq, self.t_ns);
        header.flags = flags;
        smsnav_msgs::Commands {
            header,
            torque_base_body_nm: self.torque_base_body.into(),
            force_base_body_n: self.force_base_body.into(),
            n_joints: self.tau_joint.len() as u32,
            _pad: 0,
            tau_joint_nm: joints(&self.tau_joint),
            tau_ff_nm: joints(&self.tau_ff),
            q_ref_rad: joints(&self.q_ref),
            qd_ref_rad_s: joints(&self.qd_ref),
            qdd_ref_rad_s2: joints(&self.qdd_ref),
            mode: self.mode,
            control_flags: self.flags,
            hold_reason: self.hold_reason,
            _pad2: 0,
            mission_time_s: self.mission_time_s,
            captured_t_ns: self.captured_ns.unwrap_or(0),
        }
    }

    /// From a (validated) commands payload: the inverse of [`DriveCommand::to_msg`].
    pub fn from_msg(c: &smsnav_msgs::Commands) -> DriveCommand {
        let n = (c.n_joints as usize).min(smsnav_msgs::MAX_JOINTS);
        DriveCommand {
            t_ns: c.header.t_sim_ns,
            torque_base_body: Vector3::from(c.torque_base_body_nm),
            force_base_body: Vector3::from(c.force_base_body_n),
            tau_joint: c.tau_joint_nm[..n].to_vec(),
            tau_ff: c.tau_ff_nm[..n].to_vec(),
            q_ref: c.q_ref_rad[..n].to_vec(),
            qd_ref: c.qd_ref_rad_s[..n].to_vec(),
            qdd_ref: c.qdd_ref_rad_s2[..n].to_vec(),
            mode: c.mode,
            flags: c.control_flags,
            hold_reason: c.hold_reason,
            mission_time_s: c.mission_time_s,
            captured_ns: (c.control_flags & CONTROL_FLAG_CAPTURED != 0).then_some(c.captured_t_ns),
        }
    }
}

/// One published estimate as the controller uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavSample {
    /// Time, ns.
    pub t_ns: u64,
    /// Time it exists from (the frame whose processing published it), ns: it is used from the
    /// first tick after this plus the compute latency.
    pub t_frame_ns: u64,
    /// Base.
    pub base: BodyMotion,
    /// End-effector (tool frame).
    pub ee: BodyMotion,
    /// Largest position 3σ of base and EE, m.
    pub position_sigma3_m: [f64; 2],
    /// `EST_FLAG_*`.
    pub flags: u32,
}

impl NavSample {
    /// From the estimator's payload.
    pub fn from_estimate(e: &smsnav_msgs::Estimate) -> Result<NavSample, ControlError> {
        use smsnav_msgs::error_state as es;
        let body = |b: &smsnav_msgs::BodyState| -> Result<BodyMotion, ControlError> {
            let q = smsnav_geometry::quat_from_xyzw(b.q_lvlh_from_body_xyzw)
                .map_err(|e| ControlError::Scenario(format!("estimate attitude: {e}")))?;
            Ok(BodyMotion {
                r_lvlh: Vector3::from(b.r_lvlh_m),
                q_lvlh_from_body: q,
                v_lvlh: Vector3::from(b.v_lvlh_m_s),
                omega_body: Vector3::from(b.omega_body_rad_s),
            })
        };
        // a NaN σ stays NaN (f64::max would drop it), so the health check sees it
        let sig = |k: usize| {
            e.sigma3[k..k + 3]
                .iter()
                .fold(0.0f64, |a, b| if b.is_nan() { f64::NAN } else { a.max(*b) })
        };
        Ok(NavSample {
            t_ns: e.header.t_sim_ns,
            t_frame_ns: e.t_frame_ns,
            base: body(&e.base)?,
            ee: body(&e.ee)?,
            position_sigma3_m: [sig(es::BASE_POSITION), sig(es::EE_POSITION)],
            flags: e.flags,
        })
    }
}

/// A change of the controller's state worth an event (mode transitions, capture).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlEvent {
    /// Time of the tick that made it, ns.
    pub t_ns: u64,
    /// What happened.
    pub text: String,
}

/// The onboard ephemeris of the target's orbit: RK4 at the truth's integration step with
/// Kahan-compensated accumulation, operation for operation the truth plant's own propagation of
/// the target (its state's last six components), so the frames agree to the bit.
#[derive(Debug, Clone)]
pub struct Ephemeris {
    gravity: Gravity,
    x: DVector<f64>,
    comp: DVector<f64>,
    k: [DVector<f64>; 4],
    tmp: DVector<f64>,
    x0: DVector<f64>,
    t_ns: u64,
    step_ns: u64,
}

impl Ephemeris {
    /// The scenario's target orbit from its initial state.
    pub fn new(scenario: &Scenario) -> Ephemeris {
        let env = Environment::from_scenario(scenario);
        let mut x = DVector::zeros(6);
        x.rows_mut(0, 3).copy_from(&env.r0_inertial_m);
        x.rows_mut(3, 3).copy_from(&env.v0_inertial_m_s);
        let z = || DVector::zeros(6);
        Ephemeris {
            gravity: env.gravity,
            x,
            comp: z(),
            k: [z(), z(), z(), z()],
            tmp: z(),
            x0: z(),
            t_ns: 0,
            step_ns: scenario.integration_step_ns,
        }
    }

    fn derivative(g: &Gravity, x: &DVector<f64>, dx: &mut DVector<f64>) {
        let r: Vector3<f64> = x.fixed_rows::<3>(0).into();
        let v: Vector3<f64> = x.fixed_rows::<3>(3).into();
        dx.rows_mut(0, 3).copy_from(&v);
        dx.rows_mut(3, 3).copy_from(&g.accel(&r));
    }

    /// Propagates to `t_ns` (whole integration steps; never backwards).
    pub fn advance_to(&mut self, t_ns: u64) {
        let dt = self.step_ns as f64 * 1e-9;
        while self.t_ns < t_ns {
            self.x0.copy_from(&self.x);
            let [k1, k2, k3, k4] = &mut self.k;
            Self::derivative(&self.gravity, &self.x0, k1);
            self.tmp.copy_from(&self.x0);
            self.tmp.axpy(dt / 2.0, k1, 1.0);
            Self::derivative(&self.gravity, &self.tmp, k2);
            self.tmp.copy_from(&self.x0);
            self.tmp.axpy(dt / 2.0, k2, 1.0);
            Self::derivative(&self.gravity, &self.tmp, k3);
            self.tmp.copy_from(&self.x0);
            self.tmp.axpy(dt, k3, 1.0);
            Self::derivative(&self.gravity, &self.tmp, k4);
            for i in 0..6 {
                let inc = dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                let y = inc - self.comp[i];
                let t = self.x[i] + y;
                self.comp[i] = (t - self.x[i]) - y;
                self.x[i] = t;
            }
            self.t_ns += self.step_ns;
        }
    }

    /// Target position, m, inertial.
    pub fn r(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into()
    }

    /// Target velocity, m/s, inertial.
    pub fn v(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into()
    }

    /// The LVLH frame now.
    pub fn frame(&self) -> LvlhFrame {
        LvlhFrame::from_gravity(&self.gravity, &self.r(), &self.v())
            .expect("the target orbit is non-degenerate (validated)")
    }
}

/// Whether the closed loop flies or holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Closed,
    Hold,
}

/// The base's error state against its reference, propagated between estimates with the
/// controller's own correction (a double integrator per axis).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct BaseError {
    r: Vector3<f64>,
    v: Vector3<f64>,
    a: Vector3<f64>,
    w: Vector3<f64>,
}

/// Everything the closed loop adds to the plan.
#[derive(Debug, Clone)]
struct ClosedLoop {
    gains: smsnav_config::ClosedLoopGains,
    hold: smsnav_config::HoldPolicy,
    grasp: Grasp,
    target: TargetAttitude,
    latency_ns: u64,
    /// Estimates received and not yet usable (`t + latency` not before the tick).
    pending: std::collections::VecDeque<NavSample>,
    /// The newest usable estimate's time.
    last_estimate_ns: Option<u64>,
    /// The base's error, propagated; `None` before the first estimate.
    base_error: Option<BaseError>,
    mode: Mode,
    /// `HOLD_REASON_*` of the current hold (0 flying).
    hold_reason: u32,
    healthy_streak: u32,
    /// Mission clock, s (at the next tick), that of the last tick, and its rate (1 flying, 0
    /// held).
    tau_s: f64,
    tau_tick_s: f64,
    rate: f64,
    /// The tool-pose correction: blended from `delta_from` to `delta_to` from `delta_t0_s`.
    delta_from: Isometry3<f64>,
    delta_to: Isometry3<f64>,
    delta_t0_s: f64,
    /// The tool pose commanded at the last tick and the one frozen at the last hold entry.
    last_tool: Isometry3<f64>,
    frozen_tool: Isometry3<f64>,
    capture: CaptureMonitor,
    events: Vec<ControlEvent>,
    /// The base correction (acceleration relative to LVLH, angular acceleration) over the
    /// current filter step, and the step, ns.
    correction: Correction,
    step_ns: u64,
    /// The mission clock rate's derivative, 1/s (the rate follows its target through a
    /// critically damped second-order filter: rate and rate_dot continuous whatever the mode
    /// changes, so the plan's accelerations never step).
    rate_dot: f64,
}

fn lerp_pose(a: &Isometry3<f64>, b: &Isometry3<f64>, w: f64) -> Isometry3<f64> {
    if w >= 1.0 {
        *b
    } else if w <= 0.0 {
        *a
    } else {
        let t = a.translation.vector.lerp(&b.translation.vector, w);
        let r = a
            .rotation
            .try_slerp(&b.rotation, w, 1e-12)
            .unwrap_or(b.rotation);
        Isometry3::from_parts(Translation3::from(t), r)
    }
}

fn exp6(e: &Vector6<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(e[3], e[4], e[5]),
        UnitQuaternion::from_scaled_axis(Vector3::new(e[0], e[1], e[2])),
    )
}

fn log6(p: &Isometry3<f64>) -> Vector6<f64> {
    let w = p.rotation.scaled_axis();
    let t = p.translation.vector;
    Vector6::new(w.x, w.y, w.z, t.x, t.y, t.z)
}

/// `ω t` at which a critically damped step response reaches 95 %: `(1 + x) e^{−x} = 0.05`.
const RAMP_95_PERCENT: f64 = 4.744;

/// A base correction moving linearly over one filter step from one value to another:
/// acceleration relative to LVLH (m/s²) and angular acceleration (rad/s², body axes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Correction {
    from: (Vector3<f64>, Vector3<f64>),
    to: (Vector3<f64>, Vector3<f64>),
    t0_s: f64,
}

/// The largest base corrections of the desired accelerations, m/s² and rad/s² (≈ 2 N and
/// 1 N·m on the default chaser).
const MAX_CORRECTION_ACCEL: (f64, f64) = (1e-3, 3e-4);

/// The largest tool-pose correction the closed loop applies (rad, m): beyond it something other
/// than a small model error is wrong, and the loop should not chase it.
const MAX_CORRECTION: (f64, f64) = (0.1, 0.15);

impl ClosedLoop {
    /// The correction at real time `t_s`.
    fn delta_at(&self, t_s: f64) -> Isometry3<f64> {
        let w = smooth((t_s - self.delta_t0_s) / self.gains.ee_blend_s);
        lerp_pose(&self.delta_from, &self.delta_to, w)
    }

    /// The goal tool pose relative to the planned base at plan time `s` and real time `t_s`
    /// (before the correction): the plan's, blending into the grasp's.
    fn goal_tool(&self, g: &Guidance, s: f64, t_s: f64) -> Isometry3<f64> {
        let plan = g.base_from_tool(s);
        let w = self.grasp.weight_at(s);
        if w <= 0.0 {
            return plan;
        }
        let base = g.base_pose_at(s);
        let handle = self.grasp.pose_lvlh(
            &self.target.q_lvlh_from_target(t_s),
            self.grasp.standoff_at(s),
        );
        lerp_pose(&plan, &(base.inverse() * handle), w)
    }

    /// The commanded tool pose at plan time `s`, real time `t_s`.
    fn tool(&self, g: &Guidance, s: f64, t_s: f64) -> Isometry3<f64> {
        let live = self.goal_tool(g, s, t_s) * self.delta_at(t_s);
        lerp_pose(&self.frozen_tool, &live, self.rate.clamp(0.0, 1.0))
    }

    fn event(&mut self, t_ns: u64, text: String) {
        self.events.push(ControlEvent { t_ns, text });
    }

    /// Why `e` is not to be trusted, if it is not. Divergence always; the degraded flag and the
    /// covariance bound guard the grasp and apply from the pre-grasp start (before it a camera
    /// starved for a few frames — the arm hiding the markers — or the centimetres of a distant
    /// monocular fix's depth do not endanger anything the slow station-keeping does).
    fn unhealthy(&self, e: &NavSample) -> Option<(u32, String)> {
        let grasping = self.tau_s >= self.grasp.times_s[0];
        use smsnav_msgs::{EST_FLAG_DEGRADED, EST_FLAG_INCONSISTENT};
        use smsnav_msgs::{
            HOLD_REASON_COVARIANCE, HOLD_REASON_DEGRADED, HOLD_REASON_DIVERGED,
            HOLD_REASON_NON_FINITE,
        };
        if !e.base.is_finite() || !e.ee.is_finite() {
            Some((HOLD_REASON_NON_FINITE, "a non-finite estimate".into()))
        } else if e.flags & EST_FLAG_INCONSISTENT != 0 {
            Some((
                HOLD_REASON_DIVERGED,
                "the estimator flags divergence".into(),
            ))
        } else if grasping && self.hold.on_degraded && e.flags & EST_FLAG_DEGRADED != 0 {
            Some((
                HOLD_REASON_DEGRADED,
                "the estimator is degraded (a camera without accepted features)".into(),
            ))
        } else {
            let bound = self.hold.max_position_sigma3_m;
            // a non-finite σ is never healthy; a large one only near the target
            let too_large = |s: f64| !s.is_finite() || (grasping && s > bound);
            e.position_sigma3_m
                .iter()
                .find(|s| too_large(**s))
                .map(|s| {
                    (
                        HOLD_REASON_COVARIANCE,
                        format!("position 3σ {:.1} mm above {:.1} mm", s * 1e3, bound * 1e3),
                    )
                })
        }
    }

    /// Enters hold (once) at tick `t_ns`.
    fn enter_hold(&mut self, t_ns: u64, (reason, why): (u32, String)) {
        if self.mode == Mode::Hold {
            return;
        }
        self.mode = Mode::Hold;
        self.hold_reason = reason;
        self.healthy_streak = 0;
        self.capture.reset();
        // frozen anew only when flying: entered again during a resume, the arm goes back
        // smoothly to the pose it stopped at (re-freezing mid-ramp would jump the goal)
        if self.rate >= 1.0 {
            self.frozen_tool = self.last_tool;
        }
        self.event(t_ns, format!("control: hold ({why})"));
    }

    /// Uses one estimate at tick `t_ns` (base reference `b`, the goal tool pose `goal_lvlh`,
    /// in LVLH).
    fn use_estimate(&mut self, t_ns: u64, e: &NavSample, b: &BodyRef, goal_lvlh: &Isometry3<f64>) {
        use smsnav_msgs::EST_FLAG_UPDATED;
        self.last_estimate_ns = Some(e.t_ns);
        if let Some(why) = self.unhealthy(e) {
            // an untrusted estimate moves nothing: the base keeps station on the last trusted
            // one, propagated
            self.healthy_streak = 0;
            self.capture.reset();
            self.enter_hold(t_ns, why);
            return;
        }
        let dt = t_ns.saturating_sub(e.t_ns) as f64 * 1e-9;
        // the estimate propagated to the tick on its own rates, against the reference now
        let r = e.base.r_lvlh + e.base.v_lvlh * dt;
        let q = e.base.q_lvlh_from_body * UnitQuaternion::from_scaled_axis(e.base.omega_body * dt);
        self.base_error = Some(BaseError {
            r: r - b.motion.r_lvlh,
            v: e.base.v_lvlh - b.motion.v_lvlh,
            a: (b.motion.q_lvlh_from_body.inverse() * q).scaled_axis(),
            w: e.base.omega_body - b.motion.omega_body,
        });
        let updated = e.flags & EST_FLAG_UPDATED != 0;
        // a resume needs current estimates: an estimator catching up publishes healthy ones
        // older than the silence deadline, on which the loop would hold again at once
        let fresh = dt <= self.hold.estimate_silence_s;
        match self.mode {
            Mode::Hold if updated && fresh => {
                self.healthy_streak += 1;
                if self.healthy_streak >= self.hold.healthy_updates_to_resume {
                    self.mode = Mode::Closed;
                    self.hold_reason = 0;
                    self.event(
                        t_ns,
                        format!("control: resume ({} healthy updates)", self.healthy_streak),
                    );
                }
                return;
            }
            Mode::Hold => return,
            Mode::Closed => {}
        }
        if !updated {
            return;
        }
        // capture: the estimated EE against the handle at the estimate's time
        let t_e = e.t_ns as f64 * 1e-9;
        let qt = self.target.q_lvlh_from_target(t_e);
        let errs = self
            .grasp
            .errors(&e.ee, &qt, &self.target.omega_body_rad_s(t_e));
        let on_handle = self.tau_s >= self.grasp.times_s[2] && self.grasp.within(&errs);
        if self.capture.update(e.t_ns, on_handle) {
            self.event(
                t_ns,
                format!(
                    "control: capture (estimated EE {:.1} mm, {:.2}° from the grasp pose, {:.1} mm/s, {:.3}°/s)",
                    errs.position_m * 1e3,
                    errs.attitude_rad.to_degrees(),
                    errs.speed_m_s * 1e3,
                    errs.rate_rad_s.to_degrees()
                ),
            );
        }
        // integral action on the tool pose, faded in with the grasp goal
        let w = self.grasp.weight_at(self.tau_s);
        if w > 0.0 && self.rate >= 1.0 {
            let ee_now = Isometry3::from_parts(
                Translation3::from(e.ee.r_lvlh + e.ee.v_lvlh * dt),
                e.ee.q_lvlh_from_body * UnitQuaternion::from_scaled_axis(e.ee.omega_body * dt),
            );
            let err = log6(&(ee_now.inverse() * goal_lvlh)) * (self.gains.ee_gain * w);
            let t_s = t_ns as f64 * 1e-9;
            let mut to = self.delta_at(t_s) * exp6(&err);
            // bounded: a correction beyond this is no small model error
            let mut c = log6(&to);
            let (ra, rp) = MAX_CORRECTION;
            let (na, np) = (c.fixed_rows::<3>(0).norm(), c.fixed_rows::<3>(3).norm());
            if na > ra {
                c.fixed_rows_mut::<3>(0).scale_mut(ra / na);
            }
            if np > rp {
                c.fixed_rows_mut::<3>(3).scale_mut(rp / np);
            }
            to = exp6(&c);
            self.delta_from = self.delta_at(t_s);
            self.delta_to = to;
            self.delta_t0_s = t_s;
        }
    }
}

/// The flight software's controller of one scenario.
pub struct Controller {
    guidance: Guidance,
    nominal: Model,
    ws: Workspace,
    gravity: Gravity,
    gravity_on: bool,
    ephemeris: Ephemeris,
    rotor_inertia: Vec<f64>,
    gear: Vec<f64>,
    period_ns: u64,
    /// The previous tick's reference (with the sequence's rates), or the initial one.
    prev: Reference,
    /// The posture one tick ahead, computed at the last tick.
    next_reference: Option<Posture>,
    /// The next tick expected.
    next_tick_ns: u64,
    closed: Option<ClosedLoop>,
}

impl Controller {
    /// The controller of `scenario` on the nominal robot `nominal` (floating base);
    /// `gravity`: include the orbital gravity wrenches in the feed-forward (tests switch it
    /// off with the truth's).
    pub fn new(scenario: &Scenario, nominal: &Model, gravity: bool) -> Result<Self, ControlError> {
        let guidance = Guidance::new(scenario, nominal)?;
        let n = nominal.n_joints();
        let j = &scenario.file.joints;
        if j.gear_ratio.len() != n || j.motor_inertia_kgm2.len() != n {
            return Err(ControlError::Scenario(format!(
                "{n} joints in the robot, {} gear ratios and {} rotor inertias in the scenario",
                j.gear_ratio.len(),
                j.motor_inertia_kgm2.len()
            )));
        }
        let prev = guidance.initial_reference()?;
        let c = &scenario.file.control;
        let closed = match (c.mode, &c.capture) {
            (ControlMode::OpenLoop, _) => None,
            (ControlMode::ClosedLoop, None) => {
                return Err(ControlError::Scenario(
                    "closed_loop needs [control.capture] (validated)".into(),
                ));
            }
            (ControlMode::ClosedLoop, Some(cap)) => {
                let tool0 = guidance.base_from_tool(0.0);
                let grasp = Grasp::from_config(cap);
                let hold_ns = grasp.hold_ns;
                Some(ClosedLoop {
                    gains: c.closed_loop.clone(),
                    hold: c.hold.clone(),
                    grasp,
                    target: TargetAttitude::from_config(&scenario.file.target),
                    latency_ns: (c.latency_s * 1e9).round() as u64,
                    pending: Default::default(),
                    last_estimate_ns: None,
                    base_error: None,
                    mode: Mode::Closed,
                    hold_reason: 0,
                    healthy_streak: 0,
                    tau_s: 0.0,
                    tau_tick_s: 0.0,
                    rate: 1.0,
                    delta_from: Isometry3::identity(),
                    delta_to: Isometry3::identity(),
                    delta_t0_s: 0.0,
                    last_tool: tool0,
                    frozen_tool: tool0,
                    capture: CaptureMonitor::new(hold_ns),
                    events: Vec::new(),
                    correction: Correction::default(),
                    step_ns: scenario.filter_step_ns,
                    rate_dot: 0.0,
                })
            }
        };
        Ok(Controller {
            ws: Workspace::new(nominal),
            nominal: nominal.clone(),
            gravity: Environment::from_scenario(scenario).gravity,
            gravity_on: gravity,
            ephemeris: Ephemeris::new(scenario),
            rotor_inertia: j.motor_inertia_kgm2.clone(),
            gear: j.gear_ratio.clone(),
            period_ns: scenario.truth_period_ns,
            prev,
            next_reference: None,
            next_tick_ns: 0,
            guidance,
            closed,
        })
    }

    /// The guidance flown.
    pub fn guidance(&self) -> &Guidance {
        &self.guidance
    }

    /// Hands the controller a published estimate (in publication order). It is used from the
    /// first tick after the time it exists from (its frame's) plus the compute latency, or at
    /// the next tick if that has passed (an estimator catching up); open loop ignores it.
    pub fn observe(&mut self, e: NavSample) {
        if let Some(c) = self.closed.as_mut() {
            // one at or before the newest received (a re-publication) is dropped
            let newest = c.pending.back().map(|p| p.t_ns).or(c.last_estimate_ns);
            if newest.is_none_or(|t| e.t_ns > t) {
                c.pending.push_back(e);
            }
        }
    }

    /// The next tick expected, ns (the tick an estimate observed now is first usable at, if its
    /// time has come).
    pub fn next_tick_ns(&self) -> u64 {
        self.next_tick_ns
    }

    /// The latency between an estimate's frame and its first use, ns (closed loop).
    pub fn latency_ns(&self) -> Option<u64> {
        self.closed.as_ref().map(|c| c.latency_ns)
    }

    /// The mission clock of the last tick commanded, s (real time unless the loop has held).
    pub fn mission_time_s(&self) -> Option<f64> {
        self.closed.as_ref().map(|c| c.tau_tick_s)
    }

    /// The grasp (closed loop only).
    pub fn grasp(&self) -> Option<&Grasp> {
        self.closed.as_ref().map(|c| &c.grasp)
    }

    /// Time the controller declared capture, ns.
    pub fn captured_ns(&self) -> Option<u64> {
        self.closed.as_ref().and_then(|c| c.capture.captured_ns)
    }

    /// The events since the last call.
    pub fn take_events(&mut self) -> Vec<ControlEvent> {
        self.closed
            .as_mut()
            .map(|c| std::mem::take(&mut c.events))
            .unwrap_or_default()
    }

    /// The commands of the control period starting at `t_ns` (ticks in order, every truth
    /// period from 0).
    pub fn command(&mut self, t_ns: u64) -> Result<DriveCommand, ControlError> {
        if t_ns != self.next_tick_ns {
            return Err(ControlError::Scenario(format!(
                "control tick at {t_ns} ns, expected {} ns",
                self.next_tick_ns
            )));
        }
        self.next_tick_ns += self.period_ns;
        let n = self.nominal.n_joints();
        let t_s = t_ns as f64 * 1e-9;
        let period_s = self.period_ns as f64 * 1e-9;
        // the plan time of this tick and the next (the mission clock; real time in open loop)
        let (s_now, s_next, rate, rate_dot) = match self.closed.as_mut() {
            None => (t_s, t_s + period_s, 1.0, 0.0),
            Some(c) => {
                // the clock's rate follows its target critically damped (95 % in ramp_s):
                // rate and its derivative stay continuous when the mode turns back mid-ramp,
                // so the plan's accelerations (ṡ² a_s + s̈ v_s) never step
                let target = if c.mode == Mode::Closed { 1.0 } else { 0.0 };
                if c.rate != target || c.rate_dot != 0.0 {
                    let w = RAMP_95_PERCENT / c.hold.ramp_s;
                    c.rate_dot += period_s * (w * w * (target - c.rate) - 2.0 * w * c.rate_dot);
                    c.rate += period_s * c.rate_dot;
                    if (c.rate - target).abs() < 1e-9 && c.rate_dot.abs() < 1e-9 {
                        (c.rate, c.rate_dot) = (target, 0.0);
                    }
                }
                let s_now = c.tau_s;
                c.tau_tick_s = s_now;
                c.tau_s += c.rate.max(0.0) * period_s;
                (s_now, c.tau_s, c.rate, c.rate_dot)
            }
        };
        // The joints follow the reference *sequence* q_k of the control ticks, whose self-motion
        // is injected tick by tick; the guidance's own q̇, q̈ (IK neighbours at ±5 ms continuing
        // q_k with a frozen self-motion) miss its rate of change by up to 7e-4 rad/s², and a
        // feed-forward built on them turned the open-loop base by 2.6° in 60 s. So the rates the
        // controller uses are the central differences of the sequence itself, one tick ahead,
        // and the sequence predicts its own next IK start: one IK solve a tick.
        let (current, prev_q, seed_qd) = match self.next_reference.take() {
            Some(current) => {
                // this tick's rate predicted from the sequence, its backward difference and the
                // last tick's acceleration: q_k + T q̇ ≈ 2q_k − 3q_{k−1} + q_{k−2}, O(T³) off
                let seed = (0..n)
                    .map(|i| {
                        (current.q[i] - self.prev.q[i]) / period_s + period_s * self.prev.qdd[i]
                    })
                    .collect();
                (current, self.prev.q.clone(), seed)
            }
            None => {
                // before the run: the guidance's own rates (IK neighbours at ±5 ms) extrapolate
                // one tick back and seed the next tick
                let r = self.plan_with_rates(s_now, t_s, &self.prev)?;
                let back = (0..n)
                    .map(|i| r.q[i] - period_s * r.qd[i] + 0.5 * period_s * period_s * r.qdd[i])
                    .collect();
                let seed = r.qd.clone();
                (Posture::from(r), back, seed)
            }
        };
        let next = self.plan(s_next, t_s + period_s, &current.q, &seed_qd)?;
        let (qd, qdd) = (0..n)
            .map(|i| {
                (
                    (next.q[i] - prev_q[i]) / (2.0 * period_s),
                    (next.q[i] - 2.0 * current.q[i] + prev_q[i]) / (period_s * period_s),
                )
            })
            .unzip();
        let mut reference = current.with_rates(qd, qdd);
        self.next_reference = Some(next);
        if self.closed.is_some() {
            // the base plan on the mission clock: v = ṡ v_s, a = ṡ² a_s + s̈ v_s
            let b = &mut reference.base;
            b.a_lvlh = b.a_lvlh * (rate * rate) + b.motion.v_lvlh * rate_dot;
            b.motion.v_lvlh *= rate;
            b.omega_dot_body = b.omega_dot_body * (rate * rate) + b.motion.omega_body * rate_dot;
            b.motion.omega_body *= rate;
        }
        let (mut mode, mut flags, mut hold_reason, mut captured_ns) =
            (CONTROL_MODE_OPEN_LOOP, 0, 0, None);
        if let Some(c) = self.closed.as_mut() {
            let goal = reference.base.motion.pose() * c.goal_tool(&self.guidance, s_now, t_s);
            // the estimates usable at this tick
            while let Some(e) = c.pending.front().copied() {
                if e.t_frame_ns.saturating_add(c.latency_ns) >= t_ns {
                    break;
                }
                c.pending.pop_front();
                c.use_estimate(t_ns, &e, &reference.base, &goal);
            }
            let silent = c
                .last_estimate_ns
                .is_none_or(|t| t_ns.saturating_sub(t) as f64 * 1e-9 > c.hold.estimate_silence_s);
            if silent && t_s > c.hold.estimate_silence_s && c.mode == Mode::Closed {
                let why = match c.last_estimate_ns {
                    Some(t) => format!(
                        "no estimate for {:.2} s",
                        t_ns.saturating_sub(t) as f64 * 1e-9
                    ),
                    None => "no estimate yet".into(),
                };
                c.enter_hold(t_ns, (smsnav_msgs::HOLD_REASON_SILENCE, why));
            }
            c.last_tool = c.tool(&self.guidance, s_now, t_s);
            // The base's correction enters as a change of the base's desired acceleration, and
            // the inverse dynamics below turn it into the base wrench *and* the joint torques
            // that keep the arm on its reference meanwhile (what the drives' position loops do
            // in the truth, and what the filter's forward dynamics then reproduce). A wrench
            // added after the inverse dynamics would push the arm off its torque balance: the
            // filter's arm, driven by the unchanged joint torques, then swings where the
            // truth's, held by its drives, does not (a known 0.3 N force that way cost the
            // default run's base 13 → 281 mm).
            let (acc, alpha) = c.base_feedback(t_ns, period_s);
            reference.base.a_lvlh += acc;
            reference.base.omega_dot_body += alpha;
            mode = if c.mode == Mode::Closed {
                CONTROL_MODE_CLOSED_LOOP
            } else {
                CONTROL_MODE_HOLD
            };
            hold_reason = c.hold_reason;
            captured_ns = c.capture.captured_ns;
            if captured_ns.is_some() {
                flags |= CONTROL_FLAG_CAPTURED;
            }
        }
        self.ephemeris.advance_to(t_ns);
        let r_t = self.ephemeris.r();
        let frame = self.ephemeris.frame();
        let (wrench, ff) = self.feed_forward(&reference, &r_t, &frame)?;
        // the joint torque commands the onboard computer sends its drives: the feed-forward of
        // the rigid model along the reference with the rotors reflected through the gears
        // (τ_ff + J_m N² q̈_ref); each drive adds its own position loop on its motor encoder
        let tau_joint = (0..n)
            .map(|i| ff[i] + self.rotor_inertia[i] * self.gear[i] * self.gear[i] * reference.qdd[i])
            .collect();
        let cmd = DriveCommand {
            t_ns,
            torque_base_body: Vector3::new(wrench[0], wrench[1], wrench[2]),
            force_base_body: Vector3::new(wrench[3], wrench[4], wrench[5]),
            tau_joint,
            tau_ff: ff,
            q_ref: reference.q.clone(),
            qd_ref: reference.qd.clone(),
            qdd_ref: reference.qdd.clone(),
            mode,
            flags,
            hold_reason,
            mission_time_s: s_now,
            captured_ns,
        };
        self.prev = reference;
        Ok(cmd)
    }

    /// The guidance's posture at plan time `s` (real time `t_s`) continuing the last tick's
    /// `q_prev`, moving at `qd_prev`.
    fn plan(
        &self,
        s: f64,
        t_s: f64,
        q_prev: &[f64],
        qd_prev: &[f64],
    ) -> Result<Posture, ControlError> {
        let g = &self.guidance;
        Ok(match &self.closed {
            None => g.posture(s, q_prev, qd_prev)?,
            Some(c) => g.posture_to(s, q_prev, qd_prev, &|u| c.tool(g, u, t_s + (u - s)))?,
        })
    }

    /// The first tick's reference, with the guidance's own rates (IK neighbours at ±5 ms),
    /// continuing `prev` (the initial reference): no sequence lies behind it yet.
    fn plan_with_rates(
        &self,
        s: f64,
        t_s: f64,
        prev: &Reference,
    ) -> Result<Reference, ControlError> {
        let g = &self.guidance;
        Ok(match &self.closed {
            None => g.reference(s, prev)?,
            Some(c) => g.reference_to(s, prev, &|u| c.tool(g, u, t_s + (u - s)))?,
        })
    }

    /// `[w_b; τ_ff]` of the nominal rigid robot along `reference` (RNEA in the target-centred
    /// inertial frame, with the predicted gravity wrenches).
    fn feed_forward(
        &mut self,
        reference: &Reference,
        r_t: &Vector3<f64>,
        frame: &LvlhFrame,
    ) -> Result<(Vector6<f64>, Vec<f64>), ControlError> {
        let n = self.nominal.n_joints();
        let c = frame.inertial_from_lvlh;
        let (w_l, wd_l) = (frame.omega_lvlh, frame.omega_dot_lvlh);
        // the reference base motion in the target-centred inertial frame
        let b = &reference.base;
        let c_q = UnitQuaternion::from_rotation_matrix(&c);
        let rot_i = c_q * b.motion.q_lvlh_from_body;
        let p_i = c * b.motion.r_lvlh;
        let v_i = c * (b.motion.v_lvlh + w_l.cross(&b.motion.r_lvlh));
        let a_i = c
            * (b.a_lvlh
                + w_l.cross(&b.motion.v_lvlh) * 2.0
                + wd_l.cross(&b.motion.r_lvlh)
                + w_l.cross(&w_l.cross(&b.motion.r_lvlh)));
        let w_l_body = b.motion.q_lvlh_from_body.inverse() * w_l;
        let w_b = b.motion.omega_body + w_l_body;
        let wd_b = b.omega_dot_body - b.motion.omega_body.cross(&w_l_body)
            + b.motion.q_lvlh_from_body.inverse() * wd_l;
        let v_b = rot_i.inverse() * v_i;
        let vd_b = rot_i.inverse() * a_i - w_b.cross(&v_b);
        let pose = Isometry3::from_parts(Translation3::from(p_i), rot_i);
        let twist: Motion = Vector6::new(w_b.x, w_b.y, w_b.z, v_b.x, v_b.y, v_b.z);
        let acc: Motion = Vector6::new(wd_b.x, wd_b.y, wd_b.z, vd_b.x, vd_b.y, vd_b.z);
        let mut tau_ff = vec![0.0; self.nominal.nv()];
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &reference.q,
            qd: &reference.qd,
        };
        let mut fext = vec![Force::zeros(); self.nominal.bodies.len()];
        if self.gravity_on {
            self.ws
                .kinematics(&self.nominal, &st)
                .map_err(|e| ControlError::Dynamics(e.to_string()))?;
            crate::gravity::link_gravity_wrenches(
                &self.nominal,
                &self.ws,
                &self.gravity,
                r_t,
                &mut fext,
            );
        }
        self.ws
            .rnea(&self.nominal, &st, &acc, &reference.qdd, &fext, &mut tau_ff)
            .map_err(|e| ControlError::Dynamics(e.to_string()))?;
        let wrench = Vector6::from_column_slice(&tau_ff[..6]);
        let mut ff = vec![0.0; n];
        ff.copy_from_slice(&tau_ff[6..]);
        Ok((wrench, ff))
    }
}

impl ClosedLoop {
    /// The base's PD correction of the desired accelerations (relative to LVLH, m/s², LVLH
    /// axes; angular, rad/s², body axes) on its propagated error, which it then propagates over
    /// the period with the correction it applies. The correction is piecewise
    /// linear in time with its knots on the filter steps' boundaries: at each boundary the
    /// value for the next one is set from the latest estimate. The estimator integrates the
    /// commands with one RK4 step per filter step, which is exact for a linear input over the
    /// step and continuous at its ends, whereas a correction that jumped (at each estimate's
    /// arrival, or held per step and sampled at the step's end) or bent inside a step left the
    /// filter ≈ 1e-6 m/s of base velocity per step it did not know — 6σ of its base process
    /// noise — and diverged it within 30–70 s.
    fn base_feedback(&mut self, t_ns: u64, period_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let Some(e) = self.base_error.as_mut() else {
            return (Vector3::zeros(), Vector3::zeros());
        };
        let t_s = t_ns as f64 * 1e-9;
        let step_s = self.step_ns as f64 * 1e-9;
        let blend = |c: &Correction, t: f64| -> (Vector3<f64>, Vector3<f64>) {
            let w = ((t - c.t0_s) / step_s).clamp(0.0, 1.0);
            (c.from.0.lerp(&c.to.0, w), c.from.1.lerp(&c.to.1, w))
        };
        if t_ns.is_multiple_of(self.step_ns) {
            let g = &self.gains;
            let (wp, wa, z) = (
                g.base_position_bandwidth_rad_s,
                g.base_attitude_bandwidth_rad_s,
                g.base_damping,
            );
            // bounded like thrusters and wheels: a correction never outgrows what
            // station-keeping needs, whatever the error
            let clamp = |v: Vector3<f64>, max: f64| {
                let n = v.norm();
                if n > max { v * (max / n) } else { v }
            };
            let to = (
                clamp(
                    -(e.r * (wp * wp) + e.v * (2.0 * z * wp)),
                    MAX_CORRECTION_ACCEL.0,
                ),
                clamp(
                    -(e.a * (wa * wa) + e.w * (2.0 * z * wa)),
                    MAX_CORRECTION_ACCEL.1,
                ),
            );
            let from = blend(&self.correction, t_s);
            self.correction = Correction {
                from,
                to,
                t0_s: t_s,
            };
        }
        let (acc, alpha) = blend(&self.correction, t_s);
        let h = period_s;
        e.r += e.v * h + acc * (0.5 * h * h);
        e.v += acc * h;
        e.a += e.w * h + alpha * (0.5 * h * h);
        e.w += alpha * h;
        (acc, alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::test_scenario as scenario;

    fn sample(t_ns: u64) -> NavSample {
        let body = BodyMotion {
            r_lvlh: Vector3::new(1.0, 2.0, 3.0),
            q_lvlh_from_body: UnitQuaternion::identity(),
            v_lvlh: Vector3::zeros(),
            omega_body: Vector3::zeros(),
        };
        NavSample {
            t_ns,
            t_frame_ns: t_ns,
            base: body,
            ee: body,
            position_sigma3_m: [0.01; 2],
            flags: smsnav_msgs::EST_FLAG_UPDATED,
        }
    }

    /// Setup: the default scenario's open-loop controller over 2 s, once fed (absurd)
    /// estimates and once not. Expected: the commands bit-identical (open loop flies the plan
    /// alone), and ticks out of order refused.
    #[test]
    fn open_loop_ignores_the_estimates_and_ticks_must_come_in_order() {
        let (s, robot) = scenario("default.toml");
        let mut a = Controller::new(&s, &robot, true).unwrap();
        let mut b = Controller::new(&s, &robot, true).unwrap();
        for k in 0..200u64 {
            let t = k * s.truth_period_ns;
            b.observe(sample(t));
            assert_eq!(a.command(t).unwrap(), b.command(t).unwrap());
        }
        assert!(a.command(0).is_err());
    }

    /// Setup: the closed-loop scenario's controller fed estimates every 0.5 s, then none from
    /// 10 s, then again from 20 s. Expected: closed loop, then hold once the newest estimate is
    /// older than 2.5 s (with its event), then closed loop again after two updates.
    #[test]
    fn closed_loop_holds_on_silence_and_resumes_on_healthy_updates() {
        let (s, robot) = scenario("closed_loop.toml");
        let mut c = Controller::new(&s, &robot, true).unwrap();
        let g = Guidance::new(&s, &robot).unwrap();
        let mut modes = Vec::new();
        for k in 0..3000u64 {
            let t = k * s.truth_period_ns;
            if t.is_multiple_of(500_000_000) && !(10_000_000_000..20_000_000_000).contains(&t) {
                // the plan itself as the estimate: zero errors
                let b = g.base(t as f64 * 1e-9);
                let mut e = sample(t);
                e.base.r_lvlh = b.motion.r_lvlh;
                e.base.q_lvlh_from_body = b.motion.q_lvlh_from_body;
                e.base.v_lvlh = b.motion.v_lvlh;
                e.base.omega_body = b.motion.omega_body;
                c.observe(e);
            }
            modes.push((t, c.command(t).unwrap().mode));
        }
        let mode_at = |t_s: f64| modes[(t_s * 100.0) as usize].1;
        assert_eq!(mode_at(5.0), CONTROL_MODE_CLOSED_LOOP);
        assert_eq!(mode_at(12.0), CONTROL_MODE_CLOSED_LOOP);
        assert_eq!(mode_at(13.0), CONTROL_MODE_HOLD);
        assert_eq!(mode_at(19.9), CONTROL_MODE_HOLD);
        assert_eq!(mode_at(22.0), CONTROL_MODE_CLOSED_LOOP);
        let events = c.take_events();
        assert_eq!(events.len(), 2, "{events:?}");
        assert!(events[0].text.contains("no estimate for"), "{events:?}");
        assert!(events[1].text.contains("resume"), "{events:?}");
    }

    /// Setup: the default scenario's 600 s of 10 ms ticks, the joint sequence solved twice:
    /// the controller's (each tick's IK started from the rate the sequence predicts, one solve a
    /// tick) and one started from the guidance's own rates (its IK neighbours at ±5 ms, three
    /// solves a tick). Expected: both follow the same tool poses, so they differ only by where
    /// the minimum-norm IK lands along the arm's self-motion (a start moved along the task
    /// directions moves it at second order, and the injected self-motion decays it over 20 s):
    /// ≤ 2e-6 rad and ≤ 2e-6 rad/s; and the controller's sequence is at least as smooth (the RMS
    /// tick-to-tick change of its accelerations).
    #[test]
    fn the_sequence_s_own_predictor_resolves_the_redundancy_as_the_guidance_s_rates_do() {
        let (s, robot) = crate::test_scenario("default.toml");
        let g = Guidance::new(&s, &robot).unwrap();
        let mut c = Controller::new(&s, &robot, true).unwrap();
        let period_s = s.truth_period_ns as f64 * 1e-9;
        let ticks = (s.duration_ns / s.truth_period_ns) as usize;
        let mut own = g.reference(0.0, &g.initial_reference().unwrap()).unwrap();
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for k in 0..ticks {
            ours.push(c.command(k as u64 * s.truth_period_ns).unwrap().q_ref);
            theirs.push(own.q.clone());
            own = g.reference((k + 1) as f64 * period_s, &own).unwrap();
        }
        let n = own.q.len();
        let (mut q_err, mut qd_err) = (0.0f64, 0.0f64);
        // RMS change of the second difference from tick to tick, rad/s² per tick
        let (mut jerk_ours, mut jerk_theirs) = (0.0, 0.0);
        let dd = |x: &[Vec<f64>], k: usize, i: usize| {
            (x[k + 1][i] - 2.0 * x[k][i] + x[k - 1][i]) / (period_s * period_s)
        };
        for k in 1..ticks - 2 {
            for i in 0..n {
                q_err = q_err.max((ours[k][i] - theirs[k][i]).abs());
                let qd = |x: &[Vec<f64>]| (x[k + 1][i] - x[k - 1][i]) / (2.0 * period_s);
                qd_err = qd_err.max((qd(&ours) - qd(&theirs)).abs());
                jerk_ours += (dd(&ours, k + 1, i) - dd(&ours, k, i)).powi(2);
                jerk_theirs += (dd(&theirs, k + 1, i) - dd(&theirs, k, i)).powi(2);
            }
        }
        let m = ((ticks - 3) * n) as f64;
        let (jerk_ours, jerk_theirs) = ((jerk_ours / m).sqrt(), (jerk_theirs / m).sqrt());
        println!(
            "largest difference: q {q_err:.2e} rad, q̇ {qd_err:.2e} rad/s; RMS change of q̈ a tick: \
             {jerk_ours:.2e} (one solve) vs {jerk_theirs:.2e} (three) rad/s²"
        );
        assert!(
            q_err > 0.0,
            "the two predictors start the IK at different points"
        );
        assert!(q_err <= 2e-6, "q differs by {q_err:e} rad");
        assert!(qd_err <= 2e-6, "q̇ differs by {qd_err:e} rad/s");
        assert!(
            jerk_ours <= jerk_theirs * 1.05,
            "{jerk_ours:e} vs {jerk_theirs:e}"
        );
    }
}
