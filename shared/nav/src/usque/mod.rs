//! USQUE (Crassidis & Markley, JGCD 26(4), 2003) on two attitude blocks, and the plain UKF the
//! paper compares it with.
//!
//! One cycle, from the last update at `t0` to the next frame at `t1` (domain-notes §2):
//!
//! 1. sigma points `χ = x̂ ⊞ ±cols(L)`, `L` the **lower** Cholesky factor of `(n + λ) P`;
//! 2. USQUE: the attitude of each sigma point is `q̂ δq(δp)` per block (body-frame error, right
//!    multiplication for Hamilton `q_lvlh_from_body`, GRP → quaternion eq. 34);
//! 3. every sigma point is integrated with RK4 through the process model (`dynamics`);
//! 4. errors of the propagated points **relative to propagated sigma point 0**, attitude as the
//!    GRP of `q(0)⁻¹ q(i)` (with the `δq4 ≥ 0` flip);
//! 5. weighted mean and covariance, plus `Q_d`, the exact discretization of the white
//!    accelerations over the interval. Crassidis & Markley add a first-order `Q̄ = Δt G Q Gᵀ / 2`
//!    before the sigma points and again after (together ≈ `Q_d`); adding half of the already
//!    exact `Q_d` twice gave `½(Φ Q_d Φᵀ + Q_d)`, 4× the position/attitude variance and 2× the
//!    cross term of the model, so it is added once, here;
//! 6. sigma points drawn again from `(x̄, P⁻)` (so that the measurement's moments carry the
//!    process noise, which the propagated points do not) and their predicted pixels; `P_yy`,
//!    `P_xy`, `P_vv = P_yy + R`;
//! 7. per-feature χ²₂ gate on each 2-D innovation, then `K = P_xy P_vv⁻¹` by Cholesky solves on
//!    the accepted features, `x̂⁺ = x̄ + K ν`, `P⁺ = P⁻ − K P_vv Kᵀ`;
//! 8. the multiplicative reset per block: `q̂⁺ = q(0) δq(δp̂⁺)`, `δp̂⁺ = 0` (the Euclidean parts
//!    likewise about point 0).
//!
//! The UKF variant keeps each quaternion as four additive components (26 states), averages
//! and updates them as vectors and normalizes: the textbook filter the paper argues against.
//!
//! Covariance hygiene: symmetrized after every step and checked by a Cholesky factorization;
//! if that fails, eigenvalues are clipped to a floor, counted and flagged.
//!
//! The parts, one concern each: [`Filter`] (an immutable model — settings, navigation model,
//! error chart — and its [`FilterState`], which a checkpoint serializes) runs the cycle over
//! the error chart (`chart`: USQUE's GRP chart, the UKF's quaternion components), the
//! unscented transform (`ut`), the process noise (`noise`), the update and its gate
//! (`update`), the health monitors (`monitors`) and the covariance repair (`repair`).

mod chart;
mod monitors;
mod noise;
mod repair;
mod update;
mod ut;

pub use chart::{ErrorChart, GrpChart, KinematicChart, QuaternionChart, chart_of};
pub use monitors::{DIVERGENCE_STREAK, Monitors, Z_975, Z_999, chi2_quantile};
pub use noise::{Psd, process_noise24};
pub use update::{
    MAX_LOCKOUT_INFLATION, REACQUIRE_MIN_FEATURES, Update, linearized_update, lockout_inflation,
    schmidt, unscented_update,
};
pub use ut::{Weights, chart_points, sigma_offsets, weighted_moments};

use crate::NavError;
use crate::arm::ArmKinematics;
use crate::dynamics::{
    Accels, DynWorkspace, NavDot, NavModel, cv_derivative, nav_derivative, nav_rk4_combine,
    nav_step, rk4_weights,
};
use crate::inputs::Inputs;
use crate::measurement::FeatureId;
use crate::state::{FilterPoint, MAX_PARAMS, NavState, Params};
use nalgebra::{DMatrix, DVector, Quaternion, SMatrix, Vector3};
use repair::{repair, symmetrize};
use smsnav_config::{CalibrationMode, FilterVariant, ProcessModel, Scenario};
use smsnav_geometry::Grp;
use smsnav_msgs::{
    ERROR_STATE_DIM, EST_FLAG_COVARIANCE_REPAIRED, EST_FLAG_DEGRADED, EST_FLAG_REACQUIRED,
    EST_FLAG_UPDATE_REFUSED, EST_FLAG_UPDATED, Feature, error_state as es,
};
use std::sync::Arc;

/// 24 × 24 matrix (error-state covariance).
pub type Mat24 = SMatrix<f64, ERROR_STATE_DIM, ERROR_STATE_DIM>;

/// Errors the filter reports (it never panics and never publishes a NaN).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// A model or input problem.
    #[error(transparent)]
    Nav(#[from] NavError),
    /// The state or covariance became non-finite; the step was not applied.
    #[error("the filter state became non-finite at {t_ns} ns; step discarded")]
    NonFinite {
        /// Time of the discarded step.
        t_ns: u64,
    },
    /// Asked to go backwards.
    #[error("cannot propagate from {from_ns} ns back to {to_ns} ns")]
    Backwards {
        /// Current time.
        from_ns: u64,
        /// Requested time.
        to_ns: u64,
    },
}

/// The filter's settings, from the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterConfig {
    /// USQUE or UKF.
    pub variant: FilterVariant,
    /// GRP parameters (USQUE).
    pub grp: Grp,
    /// UT α, β, κ.
    pub ut: [f64; 3],
    /// Process noise.
    pub psd: Psd,
    /// χ²₂ gate (0: off).
    pub gate_chi2: f64,
    /// RK4 step, ns.
    pub step_ns: u64,
    /// Propagated outputs between updates, ns (0: none).
    pub output_period_ns: u64,
    /// Run the forward dynamics once per group of sigma points sharing base attitude and rate
    /// (exact, see `dynamics`); `false` runs it for every sigma point (for tests).
    pub share_dynamics: bool,
    /// The arm's calibration in the filter.
    pub calibration: CalibrationMode,
    /// Prior 1σ of each calibration parameter (`arm` layout, then the camera mounts'
    /// [`MOUNT_PARAMS`] each with `mount_states`; empty without calibration).
    pub param_sigma: Vec<f64>,
    /// The camera mounts' errors are calibration parameters (after the arm's).
    pub mount_states: bool,
    /// A calibrated filter's joint rates: what their fit misses of the links', variance per
    /// joint in a quiet stretch, rad²/s² (`[filter.calibrated_process_noise]`; empty: none).
    pub joint_rate_floor_var: Vec<f64>,
    /// And 1σ per rad/s² the reference acceleration moved over the fit's window, s.
    pub joint_rate_per_accel_change_s: f64,
    /// And 1σ per rad/s² of the reference acceleration at the fit's end, per joint, s.
    pub joint_rate_per_accel_s: Vec<f64>,
}

/// Calibration parameters of one camera mount: its error's rotation vector (rad), then its
/// translation (m), camera axes (the truth's `plant::camera_mount_errors`: true mount = nominal
/// mount ∘ error).
pub const MOUNT_PARAMS: usize = 6;

/// Smallest prior σ of a calibration parameter (rad or m): a scenario without calibration
/// errors (σ = 0) gives parameters known to this, so that the covariance stays positive
/// definite.
pub const MIN_PARAM_SIGMA: f64 = 1e-9;

impl FilterConfig {
    /// From a validated scenario.
    pub fn from_scenario(s: &Scenario) -> Result<FilterConfig, NavError> {
        let f = &s.file.filter;
        let q = &f.process_noise;
        if f.calibration != CalibrationMode::None && f.variant != FilterVariant::Usque {
            return Err(NavError::Model(format!(
                "filter.calibration = {:?} with variant = {:?}: allowed with usque only",
                f.calibration, f.variant
            )));
        }
        Ok(FilterConfig {
            variant: f.variant,
            grp: Grp::new(f.grp_a, f.grp_f).map_err(|e| NavError::Model(e.to_string()))?,
            ut: [f.ut_alpha, f.ut_beta, f.ut_kappa],
            psd: match (&f.calibrated_process_noise, f.calibration) {
                (Some(c), CalibrationMode::Consider | CalibrationMode::Estimate) => Psd {
                    base_lin: c.base_linear_accel_psd_m2_s3,
                    base_ang: c.base_angular_accel_psd_rad2_s3,
                    // a calibrated filter's EE is the base's kinematic output
                    ee_lin: q.ee_linear_accel_psd_m2_s3,
                    ee_ang: q.ee_angular_accel_psd_rad2_s3,
                },
                _ => Psd {
                    base_lin: q.base_linear_accel_psd_m2_s3,
                    base_ang: q.base_angular_accel_psd_rad2_s3,
                    ee_lin: q.ee_linear_accel_psd_m2_s3,
                    ee_ang: q.ee_angular_accel_psd_rad2_s3,
                },
            },
            gate_chi2: f.feature_gate_chi2,
            step_ns: s.filter_step_ns,
            output_period_ns: s.filter_output_period_ns,
            share_dynamics: true,
            calibration: f.calibration,
            mount_states: f.camera_mount_states && f.calibration != CalibrationMode::None,
            joint_rate_floor_var: f.calibrated_process_noise.as_ref().map_or(Vec::new(), |c| {
                c.joint_rate_floor_rad_s.iter().map(|x| x * x).collect()
            }),
            joint_rate_per_accel_change_s: f
                .calibrated_process_noise
                .as_ref()
                .map_or(0.0, |c| c.joint_rate_per_accel_change_s),
            joint_rate_per_accel_s: f
                .calibrated_process_noise
                .as_ref()
                .map_or(Vec::new(), |c| c.joint_rate_per_accel_s.clone()),
            param_sigma: if f.calibration == CalibrationMode::None {
                Vec::new()
            } else {
                let j = &s.file.joints;
                let n = s.n_joints;
                let zero = j.zero_offset_sigma_deg.to_radians().max(MIN_PARAM_SIGMA);
                let origin = j.link_length_sigma_m.max(MIN_PARAM_SIGMA);
                let mut v = vec![zero; n];
                v.extend(std::iter::repeat_n(origin, 3 * n));
                if f.camera_mount_states {
                    let cams = &s.file.sensors.cameras;
                    for cam in [&cams.base, &cams.ee] {
                        let att = cam.mount_attitude_sigma_deg.to_radians();
                        let pos = cam.mount_position_sigma_m;
                        v.extend([att, att, att, pos, pos, pos].map(|x| x.max(MIN_PARAM_SIGMA)));
                    }
                }
                if v.len() > MAX_PARAMS {
                    return Err(NavError::Model(format!(
                        "{} calibration parameters; at most {MAX_PARAMS}",
                        v.len()
                    )));
                }
                v
            },
        })
    }

    /// Dimension of the filter's (error) state: 24 (USQUE), 26 (UKF), or the base's 12 and the
    /// calibration parameters (calibrated USQUE).
    pub fn dim(&self) -> usize {
        match self.variant {
            FilterVariant::Usque => match self.param_sigma.len() {
                0 => ERROR_STATE_DIM,
                n => 12 + n,
            },
            FilterVariant::Ukf => ERROR_STATE_DIM + 2,
        }
    }

    /// Number of the arm's calibration parameters (the first of `param_sigma`).
    pub fn n_arm_params(&self) -> usize {
        let mounts = if self.mount_states {
            2 * MOUNT_PARAMS
        } else {
            0
        };
        self.param_sigma.len().saturating_sub(mounts)
    }

    /// States the update corrects: all, or the base's only with the calibration as consider
    /// parameters.
    pub fn n_updated(&self) -> usize {
        match self.calibration {
            CalibrationMode::Consider => 12,
            _ => self.dim(),
        }
    }

    fn weights(&self) -> Weights {
        let [alpha, beta, kappa] = self.ut;
        Weights::new(self.dim(), alpha, beta, kappa)
    }
}

/// One feature's innovation in an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureInnovation {
    /// Camera and marker.
    pub id: FeatureId,
    /// Measured pixel, px.
    pub measured_px: [f64; 2],
    /// Predicted pixel (sigma-point mean), px.
    pub predicted_px: [f64; 2],
    /// Innovation covariance `[s_uu, s_uv, s_vv]`, px².
    pub s_px2: [f64; 3],
    /// Gate statistic.
    pub d2: f64,
    /// Passed the gate and entered the update.
    pub accepted: bool,
}

/// One published estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// Time, ns.
    pub t_ns: u64,
    /// The estimate.
    pub state: NavState,
    /// Error-state covariance in `msgs::error_state` order (GRP for attitude).
    pub p: Mat24,
    /// NIS of this update (0 for a propagated estimate).
    pub nis: f64,
    /// Scalar measurements in the update.
    pub n_measurements: u32,
    /// Features rejected (invalid, gated, or in a refused update).
    pub n_rejected: u32,
    /// `EST_FLAG_*`.
    pub flags: u32,
    /// The calibration's estimate (`arm` layout; empty without calibration).
    pub params: Vec<f64>,
    /// Its 1σ.
    pub params_sigma: Vec<f64>,
}

impl Published {
    /// 3σ of every error state.
    pub fn sigma3(&self) -> [f64; ERROR_STATE_DIM] {
        std::array::from_fn(|i| 3.0 * self.p[(i, i)].max(0.0).sqrt())
    }
}

/// What one step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepReport {
    /// Per-feature innovations (empty without features).
    pub innovations: Vec<FeatureInnovation>,
    /// Features refused before gating (non-finite pixel, unknown marker or camera).
    pub invalid_features: u32,
    /// Features rejected by the gate.
    pub gated_features: u32,
    /// Features that passed the gate in an update refused because their innovation
    /// covariance was not positive definite (`EST_FLAG_UPDATE_REFUSED`).
    pub refused_features: u32,
    /// NIS of the accepted features (0 without an update).
    pub nis: f64,
    /// Scalar measurements used.
    pub n_measurements: u32,
    /// Covariance repaired in this step.
    pub repaired: bool,
    /// Distinct forward-dynamics evaluations in the propagation.
    pub dynamics_evaluations: u64,
    /// Per camera, the growth of its body's covariance block on re-acquiring it after a gating
    /// lockout (0: not re-acquired in this step; see `Filter::lockout_inflation`).
    pub reacquired: [f64; 2],
}

/// The filter's state: what a checkpoint carries.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterState {
    /// Current estimate (after the last update; a calibrated filter's EE filled in from the
    /// arm at its time).
    pub x: FilterPoint,
    /// Covariance in the chart's coordinates (dim × dim).
    pub p: DMatrix<f64>,
    /// Time of the estimate, ns.
    pub t_ns: u64,
    /// The monitors' streaks.
    pub monitors: Monitors,
}

/// The filter: an immutable model (settings, navigation model, error chart) and its state.
pub struct Filter {
    cfg: FilterConfig,
    model: Arc<NavModel>,
    chart: Box<dyn ErrorChart>,
    /// The arm's kinematics (a calibrated filter's EE).
    arm: Option<ArmKinematics>,
    s: FilterState,
    /// The 24 error states' covariance of the last published estimate (a calibrated filter's
    /// EE block comes from the arm at the estimate's time).
    p24: Mat24,
    dw: DynWorkspace,
    /// The RK4 stages of every sigma point in the last step (kept for outputs inside it).
    stages: Vec<[NavDot; 4]>,
    /// Covariance repairs so far.
    pub repairs: u64,
}

/// Link angles, rates and the rates' variances at one time (joint order; the first
/// `n_joints` used).
struct Joints {
    q: [f64; 16],
    qd: [f64; 16],
    qd_var: [f64; 16],
}

/// Longest window of encoder readings a calibrated filter's EE rates are fitted over
/// (`Inputs::joint_rates_tracking`; never before the step's start, so a filter resumed from
/// its checkpoint sees the readings an uninterrupted one does), ns.
pub const JOINT_RATE_WINDOW_NS: u64 = 1_000_000_000;

/// Posterior-linearization passes after the unscented update (see `Filter::relinearized`).
pub const POSTERIOR_ITERATIONS: usize = 2;

/// The passes run when some accepted feature's predicted pixel variance from the state
/// exceeds this many times its noise variance (the prior spread over which the measurement's
/// curvature matters: early, with degrees of attitude uncertainty, it is hundreds; in the
/// steady state of the default scenario ≈ 1–3, where the passes would change nothing).
pub const RELINEARIZE_SPREAD: f64 = 10.0;

impl Filter {
    /// A filter at `t_ns` with estimate `x` and error-state covariance `p24` (USQUE order;
    /// converted for the UKF). A calibrated filter starts with the nominal calibration and its
    /// prior (`FilterConfig::param_sigma`); its EE comes from the arm from the first step on.
    pub fn new(
        cfg: FilterConfig,
        model: Arc<NavModel>,
        t_ns: u64,
        x: NavState,
        p24: &Mat24,
    ) -> Filter {
        let n_params = cfg.param_sigma.len();
        let chart = chart_of(cfg.variant, cfg.grp, n_params);
        let mut p = chart.cov_from_error(&x, p24);
        for (k, sd) in cfg.param_sigma.iter().enumerate() {
            p[(12 + k, 12 + k)] = sd * sd;
        }
        let arm = (n_params > 0).then(|| {
            ArmKinematics::new(&model.robot, &model.tool)
                .expect("a calibrated model's arm is a serial revolute chain (NavModel::new)")
        });
        Filter {
            dw: model.workspace(),
            stages: Vec::new(),
            cfg,
            model,
            chart,
            arm,
            s: FilterState {
                x: FilterPoint::of(x),
                p,
                t_ns,
                monitors: Monitors::default(),
            },
            p24: *p24,
            repairs: 0,
        }
    }

    /// The streaks behind the divergence and degraded flags: updates in a row with NIS above
    /// its bound, and per camera updates in a row without an accepted feature (a checkpoint
    /// carries them, so a resumed filter flags exactly as the uninterrupted one).
    pub fn streaks(&self) -> (u32, [u32; 2]) {
        (self.s.monitors.nis_streak, self.s.monitors.starved)
    }

    /// Whether a camera has given no accepted feature for `DEGRADED_AFTER_FRAMES` updates.
    pub fn degraded(&self) -> bool {
        self.s.monitors.degraded()
    }

    /// Restores [`Filter::streaks`].
    pub fn set_streaks(&mut self, nis_streak: u32, starved: [u32; 2]) {
        self.s.monitors = Monitors {
            nis_streak,
            starved,
        };
    }

    /// The filter's state (what a checkpoint carries).
    pub fn filter_state(&self) -> &FilterState {
        &self.s
    }

    /// Restores a calibrated filter's constant parameters `c` and its chart covariance `p`
    /// (from a checkpoint of the same filter; the state and the 24 error states' covariance
    /// come from [`Filter::new`]). Refused unless `p` is the chart's size.
    pub fn restore_chart(&mut self, c: &Params, p: DMatrix<f64>) -> Result<(), NavError> {
        let n = self.cfg.dim();
        if p.nrows() != n || p.ncols() != n {
            return Err(NavError::Model(format!(
                "a {}-dimensional chart covariance for a {n}-dimensional filter",
                p.nrows()
            )));
        }
        self.s.x.c = *c;
        self.s.p = p;
        Ok(())
    }

    /// The settings.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The model.
    pub fn model(&self) -> &Arc<NavModel> {
        &self.model
    }

    /// Current time, ns.
    pub fn t_ns(&self) -> u64 {
        self.s.t_ns
    }

    /// Current estimate.
    pub fn state(&self) -> &NavState {
        &self.s.x.nav
    }

    /// A calibration's estimate and 1σ (`arm` layout; empty without calibration).
    fn params_of(&self, x: &FilterPoint, p: &DMatrix<f64>) -> (Vec<f64>, Vec<f64>) {
        let n = self.cfg.param_sigma.len();
        (
            x.c.as_slice()[..n].to_vec(),
            (0..n)
                .map(|k| p[(12 + k, 12 + k)].max(0.0).sqrt())
                .collect(),
        )
    }

    /// Current covariance in error-state (USQUE) form (a calibrated filter's: that of the last
    /// published estimate, whose EE block comes from the arm).
    pub fn covariance24(&self) -> Mat24 {
        self.chart
            .cov_to_error(&self.s.x.nav, &self.s.p)
            .unwrap_or(self.p24)
    }

    fn retract(&self, x: &FilterPoint, e: &[f64]) -> FilterPoint {
        self.chart.retract(x, e)
    }

    fn local(&self, x: &FilterPoint, reference: &FilterPoint, out: &mut [f64]) {
        self.chart.local(x, reference, out)
    }

    /// The link angles and rates at `t_ns` where a calibrated filter needs them (its EE), the
    /// rates from the readings since `from_ns` (at most [`JOINT_RATE_WINDOW_NS`] back).
    fn joints_for_ee(
        &self,
        inputs: &Inputs,
        from_ns: u64,
        t_ns: u64,
    ) -> Result<Option<Joints>, NavError> {
        if self.arm.is_none() {
            return Ok(None);
        }
        let mut j = Joints {
            q: [0.0; 16],
            qd: [0.0; 16],
            qd_var: [0.0; 16],
        };
        inputs.joints_at(t_ns, &mut j.q, &mut j.qd)?;
        // the readings' own rates (10 ms differences) are quantization-limited: the drives'
        // reference and the tracking residual fitted over the readings
        let var = &self.model.encoder_angle_var_rad2;
        let from = from_ns.max(t_ns.saturating_sub(JOINT_RATE_WINDOW_NS));
        match inputs.joint_rates_tracking(
            from,
            t_ns,
            &self.model.joint_compliance_rad_per_nm,
            &mut j.qd,
        ) {
            Some(f) => {
                // the readings' quantization through the fit, and what the fit misses of the
                // links' rates: a floor, a part that follows the reference's acceleration (the
                // misses grow with it on the tuning scenario) and one that follows how
                // far that acceleration moved over the window (the drives' motion the
                // motor-side readings do not hold; all sized on the tuning scenario)
                let c = self.cfg.joint_rate_per_accel_change_s;
                let ends = inputs
                    .command_at(from)
                    .ok()
                    .zip(inputs.command_at(t_ns).ok());
                for (i, v) in var.iter().enumerate() {
                    let floor = self.cfg.joint_rate_floor_var.get(i).copied().unwrap_or(0.0);
                    let moved = ends.map_or(0.0, |(a, b)| (b.qdd_ref[i] - a.qdd_ref[i]).abs());
                    let accel = ends.map_or(0.0, |(_, b)| b.qdd_ref[i].abs());
                    let per_accel = self
                        .cfg
                        .joint_rate_per_accel_s
                        .get(i)
                        .copied()
                        .unwrap_or(0.0);
                    j.qd_var[i] = v * f + floor + (c * moved).powi(2) + (per_accel * accel).powi(2);
                }
            }
            // a 10 ms difference of two readings
            None => (0..var.len()).for_each(|i| j.qd_var[i] = 2.0 * var[i] / 1e-4),
        }
        Ok(Some(j))
    }

    /// The navigation state a sigma point stands for: a calibrated filter's EE from the arm
    /// with the point's calibration at the joints `j`.
    fn observed(&self, x: &FilterPoint, j: &Option<Joints>) -> NavState {
        match (&self.arm, j) {
            (Some(arm), Some(j)) => {
                let n = self.cfg.n_arm_params();
                let tool = arm.tool(&x.c.as_slice()[..n], &j.q, &j.qd);
                NavState {
                    base: x.nav.base,
                    ee: ArmKinematics::ee_of(&x.nav.base, &tool),
                }
            }
            _ => x.nav,
        }
    }

    /// The predicted pixels of `ids` at `t_s` of the sigma point `x` (its EE from the arm at
    /// the joints `j`, its camera mounts with its mount errors where those are states).
    fn predict_point(
        &self,
        x: &FilterPoint,
        j: &Option<Joints>,
        t_s: f64,
        ids: &[FeatureId],
        out: &mut [f64],
    ) {
        let nav = self.observed(x, j);
        if !self.cfg.mount_states {
            return self.model.predict(&nav, t_s, ids, out);
        }
        let k = self.cfg.n_arm_params();
        let mounts = [0usize, 1].map(|c| {
            let e = &x.c.as_slice()[k + MOUNT_PARAMS * c..k + MOUNT_PARAMS * (c + 1)];
            crate::measurement::mount_with_error(&self.model.cam_mounts[c], e)
        });
        self.model.predict_with_mounts(&nav, &mounts, t_s, ids, out)
    }

    /// The estimate `x` with covariance `p` (chart coordinates) as published: the state and the
    /// 24 error states' covariance. A calibrated filter's EE and its covariance (and its
    /// cross-covariance with the base) are the unscented transform of base and calibration
    /// through the arm at the joints `j`.
    fn published(
        &self,
        x: &FilterPoint,
        p: &DMatrix<f64>,
        j: &Option<Joints>,
    ) -> (NavState, Mat24) {
        if let Some(p24) = self.chart.cov_to_error(&x.nav, p) {
            return (x.nav, p24);
        }
        let w = self.cfg.weights();
        let l = sigma_offsets(p, w.scale)
            .or_else(|| sigma_offsets(&repair(p), w.scale))
            .unwrap_or_else(|| DMatrix::zeros(p.nrows(), p.ncols()));
        let navs: Vec<NavState> = self
            .sigma_points(x, &l)
            .iter()
            .map(|s| self.observed(s, j))
            .collect();
        let mut errs = DMatrix::<f64>::zeros(ERROR_STATE_DIM, navs.len());
        for (i, s) in navs.iter().enumerate() {
            errs.column_mut(i)
                .copy_from(&s.error_from(&navs[0], &self.cfg.grp));
        }
        let (_, p24) = weighted_moments(&errs, &w, &DMatrix::zeros(24, 24));
        let mut p24 = Mat24::from_fn(|i, k| p24[(i, k)]);
        // the fitted joint rates' errors in the EE's rate and velocity (linear in the rates)
        if let (Some(arm), Some(j)) = (&self.arm, j) {
            let n = self.cfg.n_arm_params();
            let c = &x.c.as_slice()[..n];
            let base = &navs[0].base;
            let t0 = arm.tool(c, &j.q, &j.qd);
            for i in 0..self.model.n_joints() {
                let mut qd = j.qd;
                qd[i] += 1.0;
                let t1 = arm.tool(c, &j.q, &qd);
                let dw = t0.pose.rotation.inverse() * (t1.w - t0.w);
                let dv = base.q_lvlh_from_body * (t1.v - t0.v);
                let g = [dw.x, dw.y, dw.z, dv.x, dv.y, dv.z];
                let (r, v) = (es::EE_RATE, es::EE_VELOCITY);
                let idx = [r, r + 1, r + 2, v, v + 1, v + 2];
                for a in 0..6 {
                    for b in 0..6 {
                        p24[(idx[a], idx[b])] += j.qd_var[i] * g[a] * g[b];
                    }
                }
            }
        }
        (navs[0], p24)
    }

    /// Discrete process noise over `dt_s` (white accelerations) in the chart's coordinates at
    /// `at` (the propagated state it is added at).
    pub fn process_noise(&self, dt_s: f64, at: &NavState) -> DMatrix<f64> {
        let q24 = process_noise24(&self.cfg.psd, dt_s, &self.cfg.grp);
        self.chart.cov_from_error(at, &q24)
    }

    /// Sigma points about `x` with covariance `p`, their errors about the centre (columns) and
    /// the mean of those (≈ 0; `None` when `p` is not positive definite).
    fn points_about(
        &self,
        x: &FilterPoint,
        p: &DMatrix<f64>,
        w: &Weights,
    ) -> Option<(Vec<FilterPoint>, DMatrix<f64>, DVector<f64>)> {
        let n = self.cfg.dim();
        let l = sigma_offsets(p, w.scale)?;
        let points = self.sigma_points(x, &l);
        let mut errs = DMatrix::<f64>::zeros(n, points.len());
        let (mean, _) = self.moments(&points, &mut errs, w, &DMatrix::zeros(n, n));
        Some((points, errs, mean))
    }

    /// Propagates to `t1_ns` and updates with `features` (empty: propagation only), appending
    /// the published estimates (propagated ones at the output period strictly inside the
    /// interval, then the one at `t1_ns`) to `out`.
    pub fn step(
        &mut self,
        t1_ns: u64,
        inputs: &Inputs,
        features: &[Feature],
        out: &mut Vec<Published>,
    ) -> Result<StepReport, FilterError> {
        let t0 = self.s.t_ns;
        if t1_ns < t0 {
            return Err(FilterError::Backwards {
                from_ns: t0,
                to_ns: t1_ns,
            });
        }
        let mut report = StepReport::default();
        let n = self.cfg.dim();
        let w = self.cfg.weights();
        let dt_total = (t1_ns - t0) as f64 * 1e-9;
        // 1–2: sigma points (the process noise is added once, after the propagation)
        let mut pq = self.s.p.clone();
        let l = match pq.clone().cholesky() {
            Some(c) => c.l(),
            None => {
                report.repaired = true;
                self.repairs += 1;
                pq = repair(&pq);
                pq.clone()
                    .cholesky()
                    .map(|c| c.l())
                    .ok_or(FilterError::NonFinite { t_ns: t0 })?
            }
        } * w.scale.sqrt();
        let mut sigma = self.sigma_points(&self.s.x, &l);
        // 3: propagation, with propagated outputs on the way: at the output period, strictly
        // inside the interval; one inside an RK4 step from the step's own stages
        // (`rk4_weights`), so the output rate does not set the integration step
        let mut t = t0;
        let step = self.cfg.step_ns;
        let op = self.cfg.output_period_ns;
        let mut errs = DMatrix::<f64>::zeros(n, sigma.len());
        let mut start = Vec::new();
        while t < t1_ns {
            let h_ns = step.min(t1_ns - t);
            let outputs: Vec<u64> = match t.checked_div(op) {
                None => Vec::new(),
                Some(k0) => (k0 + 1..)
                    .map(|k| k * op)
                    .take_while(|to| *to <= t + h_ns && *to < t1_ns)
                    .collect(),
            };
            if outputs.iter().any(|to| *to < t + h_ns) {
                start.clone_from(&sigma);
            }
            report.dynamics_evaluations += self.rk4_all(&mut sigma, t, h_ns, inputs)?;
            for to in outputs {
                let dense: Vec<FilterPoint>;
                let points = if to == t + h_ns {
                    &sigma
                } else {
                    let b = rk4_weights((to - t) as f64 / h_ns as f64);
                    let h = h_ns as f64 * 1e-9;
                    dense = start
                        .iter()
                        .zip(&self.stages)
                        .map(|(x, k)| FilterPoint {
                            nav: nav_rk4_combine(&x.nav, k, b, h),
                            c: x.c,
                        })
                        .collect();
                    &dense
                };
                let q = self.process_noise((to - t0) as f64 * 1e-9, &points[0].nav);
                let (mean, p) = self.moments(points, &mut errs, &w, &q);
                let x = self.retract(&points[0], mean.as_slice());
                let (state, p24) = self.published(&x, &p, &self.joints_for_ee(inputs, t0, to)?);
                let (params, params_sigma) = self.params_of(&x, &p);
                out.push(Published {
                    t_ns: to,
                    p: p24,
                    state,
                    params,
                    params_sigma,
                    nis: 0.0,
                    n_measurements: 0,
                    n_rejected: 0,
                    // between updates the state is what the last update left
                    flags: if self.degraded() {
                        EST_FLAG_DEGRADED
                    } else {
                        0
                    },
                });
            }
            t += h_ns;
        }
        // 4–5: mean and covariance about propagated point 0
        let q = self.process_noise(dt_total, &sigma[0].nav);
        let j1 = self.joints_for_ee(inputs, t0, t1_ns)?;
        let (mean, p_minus) = self.moments(&sigma, &mut errs, &w, &q);
        // 6–7: measurements
        let t1_s = t1_ns as f64 * 1e-9;
        let mut ids = Vec::with_capacity(features.len());
        let mut z = Vec::with_capacity(2 * features.len());
        // each coordinate's variance: the detector's when it gives one (its u–v correlation is
        // left out: the update takes a diagonal R), else the scenario's pixel σ
        let mut r = Vec::with_capacity(2 * features.len());
        for f in features {
            let id = FeatureId {
                camera: f.camera,
                marker: f.marker_id,
            };
            if f.check().is_ok() && self.model.knows(&id) {
                ids.push(id);
                z.push(f.u_px);
                z.push(f.v_px);
                if f.has_covariance() {
                    r.extend([f.cov_px2[0], f.cov_px2[2]]);
                } else {
                    r.extend([self.model.pixel_sigma_px[f.camera as usize].powi(2); 2]);
                }
            } else {
                report.invalid_features += 1;
            }
        }
        let mut state = self.retract(&sigma[0], mean.as_slice());
        let mut p_plus = p_minus.clone();
        let mut flags = 0u32;
        if !ids.is_empty() {
            // the update's sigma points are drawn from (x̄, P⁻): the propagated ones carry
            // F P Fᵀ only, and the predicted measurements' covariance must carry Q as well
            let (mut u, mut reference) = match self.points_about(&state, &p_minus, &w) {
                Some((points, errs_u, mean_u)) => (
                    self.unscented_update_at(
                        &points, &errs_u, &mean_u, &p_minus, &ids, &r, &z, t1_s, &w, &j1,
                    ),
                    (state, mean_u),
                ),
                None => (
                    self.unscented_update_at(
                        &sigma, &errs, &mean, &p_minus, &ids, &r, &z, t1_s, &w, &j1,
                    ),
                    (sigma[0], mean.clone()),
                ),
            };
            // 7b: re-acquisition of a locked-out camera (see `lockout_inflation`)
            let inflation = lockout_inflation(
                self.cfg.gate_chi2,
                &self.s.monitors.starved,
                &ids,
                &u,
                &r,
                &z,
            );
            if inflation.iter().any(|s| *s > 1.0) {
                let p_infl = self.inflated(&p_minus, &inflation);
                if let Some((points, errs2, mean2)) = self.points_about(&state, &p_infl, &w) {
                    u = self.unscented_update_at(
                        &points, &errs2, &mean2, &p_infl, &ids, &r, &z, t1_s, &w, &j1,
                    );
                    report.reacquired = inflation;
                    flags |= EST_FLAG_REACQUIRED;
                    // without an accepted feature the inflated covariance stands (and it is
                    // the prior of the update below)
                    p_plus = p_infl;
                    reference = (state, mean2);
                }
            }
            for (k, id) in ids.iter().enumerate() {
                report.innovations.push(FeatureInnovation {
                    id: *id,
                    measured_px: [z[2 * k], z[2 * k + 1]],
                    predicted_px: [u.y_mean[2 * k], u.y_mean[2 * k + 1]],
                    s_px2: u.s_px2[k],
                    d2: u.d2[k],
                    accepted: u.accepted[k],
                });
            }
            let not_accepted = u.accepted.iter().filter(|a| !**a).count() as u32;
            if u.refused > 0 {
                report.refused_features += u.refused;
                report.gated_features += not_accepted - u.refused;
                flags |= EST_FLAG_UPDATE_REFUSED;
            } else {
                report.gated_features += not_accepted;
            }
            if let Some(dx) = &u.dx {
                report.nis = u.nis;
                report.n_measurements = u.n_measurements;
                let (mut dx, mut p) = (dx.clone(), u.p_plus.clone());
                // 7c: posterior linearization (see `relinearized`), where the prior's
                // prediction is uncertain enough for the measurement's curvature to matter
                let spread = (0..ids.len())
                    .filter(|k| u.accepted[*k])
                    .map(|k| {
                        let [a, _, c] = u.s_px2[k];
                        (a + c - r[2 * k] - r[2 * k + 1]) / (r[2 * k] + r[2 * k + 1])
                    })
                    .fold(0.0, f64::max);
                let passes = if spread > RELINEARIZE_SPREAD {
                    POSTERIOR_ITERATIONS
                } else {
                    0
                };
                for _ in 0..passes {
                    match self.relinearized(
                        &reference,
                        &p_plus,
                        (&dx, &p),
                        &ids,
                        &u,
                        &r,
                        &z,
                        t1_s,
                        &w,
                        &j1,
                    ) {
                        // the published NIS is that of the update applied
                        Some((d, pp, nis)) => (dx, p, report.nis) = (d, pp, nis),
                        None => break,
                    }
                }
                p_plus = p;
                state = self.retract(&reference.0, (&reference.1 + &dx).as_slice());
                flags |= EST_FLAG_UPDATED;
            }
        }
        // 8: reset (the state above is already reset about point 0), hygiene, checks
        symmetrize(&mut p_plus);
        if p_plus.clone().cholesky().is_none() {
            p_plus = repair(&p_plus);
            report.repaired = true;
            self.repairs += 1;
        }
        if report.repaired {
            flags |= EST_FLAG_COVARIANCE_REPAIRED;
        }
        if !state.nav.is_finite()
            || state.c.iter().any(|v| !v.is_finite())
            || p_plus.iter().any(|v| !v.is_finite())
        {
            return Err(FilterError::NonFinite { t_ns: t1_ns });
        }
        let seen = [0usize, 1].map(|c| {
            report
                .innovations
                .iter()
                .any(|i| i.accepted && i.id.camera as usize == c)
        });
        flags |= self
            .s
            .monitors
            .record(report.nis, report.n_measurements, seen);
        let (nav, p24) = self.published(&state, &p_plus, &j1);
        let (params, params_sigma) = self.params_of(&state, &p_plus);
        self.s.x = FilterPoint { nav, ..state };
        self.s.p = p_plus;
        self.s.t_ns = t1_ns;
        self.p24 = p24;
        out.push(Published {
            t_ns: t1_ns,
            state: nav,
            p: p24,
            params,
            params_sigma,
            nis: report.nis,
            n_measurements: report.n_measurements,
            n_rejected: report.invalid_features + report.gated_features + report.refused_features,
            flags,
        });
        Ok(report)
    }

    /// Propagates `states` from `t0_ns` to `t1_ns` through the process model (RK4 at the
    /// filter's step), without touching the filter's own state: the bound's linearization and
    /// the tests use it. Returns the distinct forward-dynamics evaluations.
    pub fn propagate_states(
        &mut self,
        states: &mut [NavState],
        t0_ns: u64,
        t1_ns: u64,
        inputs: &Inputs,
    ) -> Result<u64, NavError> {
        let mut t = t0_ns;
        let mut evals = 0;
        let mut points: Vec<FilterPoint> = states.iter().map(|x| FilterPoint::of(*x)).collect();
        while t < t1_ns {
            let h = self.cfg.step_ns.min(t1_ns - t);
            evals += self.rk4_all(&mut points, t, h, inputs)?;
            t += h;
        }
        for (x, p) in states.iter_mut().zip(&points) {
            *x = p.nav;
        }
        Ok(evals)
    }

    /// `x` and `x ⊞ ±cols(l)` (centre first, then the + and the − offsets).
    fn sigma_points(&self, x: &FilterPoint, l: &DMatrix<f64>) -> Vec<FilterPoint> {
        let n = l.ncols();
        let mut points = Vec::with_capacity(2 * n + 1);
        points.push(*x);
        for sign in [1.0, -1.0] {
            for k in 0..n {
                let col: Vec<f64> = l.column(k).iter().map(|v| v * sign).collect();
                points.push(self.retract(x, &col));
            }
        }
        points
    }

    /// Steps 6–7 for sigma points `points` (errors `errs` about point 0, mean `mean`, covariance
    /// `p_minus`): their predicted pixels of `ids` at `t1_s`, then [`unscented_update`].
    #[allow(clippy::too_many_arguments)]
    fn unscented_update_at(
        &self,
        points: &[FilterPoint],
        errs: &DMatrix<f64>,
        mean: &DVector<f64>,
        p_minus: &DMatrix<f64>,
        ids: &[FeatureId],
        r: &[f64],
        z: &[f64],
        t1_s: f64,
        w: &Weights,
        j1: &Option<Joints>,
    ) -> Update {
        let m = 2 * ids.len();
        let mut y = DMatrix::<f64>::zeros(m, points.len());
        let mut buf = vec![0.0; m];
        for (i, s) in points.iter().enumerate() {
            self.predict_point(s, j1, t1_s, ids, &mut buf);
            y.column_mut(i).copy_from_slice(&buf);
        }
        let n_updated = self.cfg.n_updated();
        unscented_update(
            errs,
            mean,
            p_minus,
            &y,
            r,
            z,
            w,
            self.cfg.gate_chi2,
            n_updated,
        )
    }

    /// One iteration of the posterior-linearized update (García-Fernández et al., "Posterior
    /// linearization filter", 2015): the measurement is linearized statistically over sigma
    /// points of the current posterior `(dx, p)` instead of the prior (the slope `A = Ψᵀ P⁻¹`,
    /// the residual `Ω = Φ − A P Aᵀ`), and the prior `(reference, prior_p)` is updated with
    /// that linear model: `S = A P⁻ Aᵀ + Ω + R`, `K = P⁻ Aᵀ S⁻¹`,
    /// `dx' = K (z − ȳ − A (0 − dx))` about the prior mean. The first pass (about the prior) is
    /// the plain unscented update. Why: with few markers and degrees of uncertainty, the prior's
    /// sigma points put a marker's pixels where the predicted pose puts them, and its slope in
    /// the weakly observed directions (a base camera's roll about the line of sight to a lone
    /// marker) is that of the wrong pose: the update gained confidence along it while moving
    /// away from the truth (design-model campaign: base roll 14σ off in the worst of 900 runs,
    /// the ensemble's base-roll variance 4× the filter's over 50–130 s). The accepted features
    /// of the first pass are kept. `None` when a covariance is not positive definite.
    #[allow(clippy::too_many_arguments)]
    fn relinearized(
        &self,
        reference: &(FilterPoint, DVector<f64>),
        prior_p: &DMatrix<f64>,
        (dx, p): (&DVector<f64>, &DMatrix<f64>),
        ids: &[FeatureId],
        first: &Update,
        r: &[f64],
        z: &[f64],
        t1_s: f64,
        w: &Weights,
        j1: &Option<Joints>,
    ) -> Option<(DVector<f64>, DMatrix<f64>, f64)> {
        let keep: Vec<usize> = (0..ids.len()).filter(|k| first.accepted[*k]).collect();
        let ids_a: Vec<FeatureId> = keep.iter().map(|k| ids[*k]).collect();
        let rows: Vec<usize> = keep.iter().flat_map(|k| [2 * k, 2 * k + 1]).collect();
        let m = rows.len();
        let errs = chart_points(&(&reference.1 + dx), &sigma_offsets(p, w.scale)?);
        let mut y = DMatrix::<f64>::zeros(m, errs.ncols());
        let mut buf = vec![0.0; m];
        for i in 0..errs.ncols() {
            let x = self.retract(&reference.0, errs.column(i).as_slice());
            self.predict_point(&x, j1, t1_s, &ids_a, &mut buf);
            y.column_mut(i).copy_from_slice(&buf);
        }
        let z_a: Vec<f64> = rows.iter().map(|i| z[*i]).collect();
        let r_a: Vec<f64> = rows.iter().map(|i| r[*i]).collect();
        linearized_update(
            &errs,
            &y,
            w,
            p,
            prior_p,
            dx,
            &z_a,
            &r_a,
            self.cfg.n_updated(),
        )
    }

    /// `D P D` with `D` = √s on the block of the body camera c observes (base for camera 0,
    /// EE for camera 1: `ErrorChart::camera_block`), 1 elsewhere; `s ≤ 1` leaves a block as
    /// it is (where both cameras observe one block, the larger growth).
    fn inflated(&self, p: &DMatrix<f64>, inflation: &[f64; 2]) -> DMatrix<f64> {
        let mut d = vec![1.0f64; self.cfg.dim()];
        for (c, s) in inflation.iter().enumerate() {
            for i in self.chart.camera_block(c) {
                d[i] = d[i].max(s.max(1.0).sqrt());
            }
        }
        DMatrix::from_fn(p.nrows(), p.ncols(), |i, j| d[i] * p[(i, j)] * d[j])
    }

    /// Mean (about point 0) and covariance of the sigma points, plus `q_add`.
    fn moments(
        &self,
        sigma: &[FilterPoint],
        errs: &mut DMatrix<f64>,
        w: &Weights,
        q_add: &DMatrix<f64>,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let mut buf = vec![0.0; self.cfg.dim()];
        for (i, s) in sigma.iter().enumerate() {
            self.local(s, &sigma[0], &mut buf);
            errs.column_mut(i).copy_from_slice(&buf);
        }
        weighted_moments(errs, w, q_add)
    }

    /// One RK4 step of every sigma point over `[t, t + h]` (its stages left in `self.stages`);
    /// returns the number of distinct forward-dynamics evaluations.
    fn rk4_all(
        &mut self,
        sigma: &mut [FilterPoint],
        t_ns: u64,
        h_ns: u64,
        inputs: &Inputs,
    ) -> Result<u64, NavError> {
        let h = h_ns as f64 * 1e-9;
        let stage_t = [t_ns, t_ns + h_ns / 2, t_ns + h_ns / 2, t_ns + h_ns];
        let stage_dt = [0.0, h / 2.0, h / 2.0, h];
        let mut evals = 0u64;
        let mut k = std::mem::take(&mut self.stages);
        k.clear();
        k.resize(sigma.len(), [zero_dot(); 4]);
        let mut stage: Vec<NavState> = sigma.iter().map(|x| x.nav).collect();
        let nj = self.model.n_joints();
        let (mut q, mut qd) = ([0.0; 16], [0.0; 16]);
        // a calibrated filter's base reacts as the robot of each sigma point's calibration:
        // the centre's exactly, the others' to first order about it
        let calibrated = match (&self.arm, self.model.process) {
            (Some(_), ProcessModel::Dynamics) => {
                Some(self.calibration_sensitivity(&sigma[0], t_ns, inputs)?)
            }
            _ => None,
        };
        let n_par = self.cfg.n_arm_params();
        for s in 0..4 {
            if s > 0 {
                for (i, x) in sigma.iter().enumerate() {
                    stage[i] = nav_step(&x.nav, &k[i][s - 1], stage_dt[s]);
                }
            }
            let at = *self.model.orbit.at(stage_t[s])?;
            if self.model.process == ProcessModel::ConstantVelocity {
                for (i, x) in stage.iter().enumerate() {
                    k[i][s] = cv_derivative(x);
                }
                continue;
            }
            inputs.joints_at(stage_t[s], &mut q[..nj], &mut qd[..nj])?;
            let cmd = *inputs.command_at(stage_t[s])?;
            let model = Arc::clone(&self.model);
            let dynamics =
                |dw: &mut DynWorkspace, base: &crate::state::BodyMotion| match &calibrated {
                    Some((robot, _)) => model
                        .base_accelerations_referenced(robot, dw, &at, base, &q, &cmd, stage_t[s]),
                    None => model.accelerations(dw, &at, base, &q, &qd, &cmd),
                };
            let centre = dynamics(&mut self.dw, &stage[0].base)?;
            evals += 1;
            let tidal = model.orbit.tidal_lvlh(&at);
            for (i, x) in stage.iter().enumerate() {
                let mut acc: Accels = if i == 0 {
                    centre
                } else if self.cfg.share_dynamics
                    && x.base.q_lvlh_from_body == stage[0].base.q_lvlh_from_body
                    && x.base.omega_body == stage[0].base.omega_body
                {
                    // same base attitude and rate: the same dynamics, moved by the tidal
                    // acceleration of the base's offset (see `dynamics`)
                    centre.shifted(&(tidal * (x.base.r_lvlh - stage[0].base.r_lvlh)))
                } else {
                    evals += 1;
                    dynamics(&mut self.dw, &x.base)?
                };
                if let Some((_, sens)) = &calibrated {
                    for (kk, (da, dv)) in sens.iter().enumerate().take(n_par) {
                        let dc = sigma[i].c[kk] - sigma[0].c[kk];
                        if dc != 0.0 {
                            acc.alpha_base += da * dc;
                            acc.a_base += dv * dc;
                        }
                    }
                }
                k[i][s] = nav_derivative(x, &acc, &at);
            }
        }
        let b = rk4_weights(1.0);
        for (i, x) in sigma.iter_mut().enumerate() {
            x.nav = nav_rk4_combine(&x.nav, &k[i], b, h);
        }
        self.stages = k;
        Ok(evals)
    }
}

/// Step of the one-sided difference of the base's accelerations along each
/// calibration parameter (rad or m).
const CALIBRATION_EPS: f64 = 1e-6;

impl Filter {
    /// The robot of `x`'s calibration and the base's acceleration sensitivity to each
    /// calibration parameter (`∂α/∂c`, `∂a/∂c`, LVLH axes) at `x` and `t_ns` (one-sided
    /// differences of `NavModel::base_accelerations_referenced`, held over the step).
    #[allow(clippy::type_complexity)]
    fn calibration_sensitivity(
        &mut self,
        x: &FilterPoint,
        t_ns: u64,
        inputs: &Inputs,
    ) -> Result<(smsnav_multibody::Model, Vec<(Vector3<f64>, Vector3<f64>)>), NavError> {
        let n = self.model.n_joints();
        let n_par = self.cfg.n_arm_params();
        let robot_of = |c: &[f64]| {
            let (zero, origin) = crate::arm::split_params(c, n);
            self.model.robot.with_joint_offsets(&zero, &origin)
        };
        let c0: Vec<f64> = x.c.as_slice()[..n_par].to_vec();
        let robot = robot_of(&c0);
        let (mut q, mut qd) = ([0.0; 16], [0.0; 16]);
        inputs.joints_at(t_ns, &mut q[..n], &mut qd[..n])?;
        let cmd = *inputs.command_at(t_ns)?;
        let at = *self.model.orbit.at(t_ns)?;
        let model = Arc::clone(&self.model);
        let acc = |dw: &mut DynWorkspace, robot: &smsnav_multibody::Model| {
            model.base_accelerations_referenced(robot, dw, &at, &x.nav.base, &q, &cmd, t_ns)
        };
        let a0 = acc(&mut self.dw, &robot)?;
        let mut sens = Vec::with_capacity(n_par);
        for k in 0..n_par {
            let mut c = c0.clone();
            c[k] += CALIBRATION_EPS;
            let a = acc(&mut self.dw, &robot_of(&c))?;
            sens.push((
                (a.alpha_base - a0.alpha_base) / CALIBRATION_EPS,
                (a.a_base - a0.a_base) / CALIBRATION_EPS,
            ));
        }
        Ok((robot, sens))
    }
}

/// Step of the central differences of [`Filter::chart_transition`] and
/// [`Filter::chart_pixel_jacobian`] (chart units: GRP, rad, m, m/s …).
pub const CHART_EPS: f64 = 1e-6;

/// The filter's own model linearized in its chart's coordinates, along a given state (the
/// bounds of `bound` for the structure of the filter, whatever its chart: a calibrated
/// filter's base and calibration, the EE their kinematic output).
impl Filter {
    /// `x ⊞ ±ε eᵢ` for every chart coordinate (centre first, then + and − of each).
    pub fn perturbed_points(&self, x: &FilterPoint) -> Vec<FilterPoint> {
        let n = self.cfg.dim();
        let mut points = Vec::with_capacity(2 * n + 1);
        points.push(*x);
        let mut e = vec![0.0; n];
        for i in 0..n {
            for sign in [1.0, -1.0] {
                e[i] = sign * CHART_EPS;
                points.push(self.retract(x, &e));
            }
            e[i] = 0.0;
        }
        points
    }

    /// The central-difference columns of perturbed points (as [`Filter::perturbed_points`]
    /// orders them) after a map (a propagation), about the mapped centre.
    pub fn chart_columns(&self, points: &[FilterPoint]) -> DMatrix<f64> {
        let n = self.cfg.dim();
        let mut f = DMatrix::zeros(n, n);
        let (mut ep, mut em) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            self.local(&points[1 + 2 * i], &points[0], &mut ep);
            self.local(&points[2 + 2 * i], &points[0], &mut em);
            for r in 0..n {
                f[(r, i)] = (ep[r] - em[r]) / (2.0 * CHART_EPS);
            }
        }
        f
    }

    /// Propagates every point from `t0_ns` to `t1_ns` through the process model, as the
    /// filter's cycle propagates its sigma points (the first point is the centre the
    /// calibrated base's sensitivity is taken at), without touching the filter's state.
    pub fn propagate_points(
        &mut self,
        points: &mut [FilterPoint],
        t0_ns: u64,
        t1_ns: u64,
        inputs: &Inputs,
    ) -> Result<(), NavError> {
        let mut t = t0_ns;
        while t < t1_ns {
            let h = self.cfg.step_ns.min(t1_ns - t);
            self.rk4_all(points, t, h, inputs)?;
            t += h;
        }
        Ok(())
    }

    /// The transition (dim × dim) in chart coordinates of the propagation from `x` over
    /// `[t0_ns, t1_ns]`, central differences; also the propagated `x`.
    pub fn chart_transition(
        &mut self,
        x: &FilterPoint,
        t0_ns: u64,
        t1_ns: u64,
        inputs: &Inputs,
    ) -> Result<(DMatrix<f64>, FilterPoint), NavError> {
        let mut points = self.perturbed_points(x);
        self.propagate_points(&mut points, t0_ns, t1_ns, inputs)?;
        Ok((self.chart_columns(&points), points[0]))
    }

    /// The pixel Jacobian (2m × dim) of `ids` at `x` and `t_ns` in chart coordinates, central
    /// differences (a calibrated filter's EE from the arm at the joints of `inputs`).
    pub fn chart_pixel_jacobian(
        &self,
        x: &FilterPoint,
        t_ns: u64,
        ids: &[FeatureId],
        inputs: &Inputs,
    ) -> Result<DMatrix<f64>, NavError> {
        let j = self.joints_for_ee(inputs, 0, t_ns)?;
        let n = self.cfg.dim();
        let m = 2 * ids.len();
        let t_s = t_ns as f64 * 1e-9;
        let mut h = DMatrix::zeros(m, n);
        let (mut yp, mut ym) = (vec![0.0; m], vec![0.0; m]);
        let points = self.perturbed_points(x);
        for i in 0..n {
            self.predict_point(&points[1 + 2 * i], &j, t_s, ids, &mut yp);
            self.predict_point(&points[2 + 2 * i], &j, t_s, ids, &mut ym);
            for r in 0..m {
                h[(r, i)] = (yp[r] - ym[r]) / (2.0 * CHART_EPS);
            }
        }
        Ok(h)
    }

    /// The predicted pixels (2m: u, v per feature) of `ids` at `x` and `t_ns` (a calibrated
    /// filter's EE from the arm at the joints of `inputs`).
    pub fn chart_pixels(
        &self,
        x: &FilterPoint,
        t_ns: u64,
        ids: &[FeatureId],
        inputs: &Inputs,
    ) -> Result<DVector<f64>, NavError> {
        let j = self.joints_for_ee(inputs, 0, t_ns)?;
        let mut y = vec![0.0; 2 * ids.len()];
        self.predict_point(x, &j, t_ns as f64 * 1e-9, ids, &mut y);
        Ok(DVector::from_vec(y))
    }

    /// The chart coordinates (dim) of `x` about `reference`.
    pub fn chart_local(&self, x: &FilterPoint, reference: &FilterPoint) -> DVector<f64> {
        let mut e = vec![0.0; self.cfg.dim()];
        self.local(x, reference, &mut e);
        DVector::from_vec(e)
    }

    /// The Jacobian (24 × dim) of the navigation state a point stands for (its 24 error
    /// states: a calibrated filter's EE from the arm at the joints of `inputs`) in chart
    /// coordinates at `x` and `t_ns`, central differences.
    pub fn chart_output_jacobian(
        &self,
        x: &FilterPoint,
        t_ns: u64,
        inputs: &Inputs,
    ) -> Result<DMatrix<f64>, NavError> {
        let j = self.joints_for_ee(inputs, 0, t_ns)?;
        let n = self.cfg.dim();
        let centre = self.observed(x, &j);
        let points = self.perturbed_points(x);
        let mut g = DMatrix::zeros(ERROR_STATE_DIM, n);
        for i in 0..n {
            let ep = self
                .observed(&points[1 + 2 * i], &j)
                .error_from(&centre, &self.cfg.grp);
            let em = self
                .observed(&points[2 + 2 * i], &j)
                .error_from(&centre, &self.cfg.grp);
            g.set_column(i, &((ep - em) / (2.0 * CHART_EPS)));
        }
        Ok(g)
    }
}

fn zero_dot() -> NavDot {
    let b = crate::dynamics::BodyDot {
        q: Quaternion::new(0.0, 0.0, 0.0, 0.0),
        r: Vector3::zeros(),
        w: Vector3::zeros(),
        v: Vector3::zeros(),
    };
    NavDot { base: b, ee: b }
}

#[cfg(test)]
mod tests {
    use super::chart::{ukf_cov_from_error, ukf_error_cov};
    use super::repair::repair;
    use super::*;
    use crate::state::BodyMotion;
    use approx::assert_relative_eq;
    use nalgebra::UnitQuaternion;

    /// A fixed SPD matrix and linear maps for the linear-Gaussian checks.
    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) as f64 * 0.37).sin());
        &a * a.transpose() + DMatrix::identity(n, n) * 0.5
    }

    /// On a linear-Gaussian problem the unscented transform is exact: propagating the sigma
    /// points through `F` gives `F P Fᵀ + Q`, and the unscented update with linear measurements
    /// `H` is the Kalman filter's update (gain, correction, covariance, NIS). The update runs
    /// on the propagated points, whose spread is `F P Fᵀ` (Crassidis & Markley add the second
    /// half of `Q` to `P⁻` only), so it is compared with `Q = 0`.
    #[test]
    fn on_a_linear_gaussian_problem_the_filter_is_a_kalman_filter() {
        let n = 6;
        let w = Weights::new(n, 1.0, 2.0, 1.0);
        let p = spd(n);
        let f = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                1.0
            } else {
                0.1 * (i as f64 - j as f64)
            }
        });
        let q = DMatrix::identity(n, n) * 0.01;
        let l = sigma_offsets(&p, w.scale).unwrap();
        let mut pts = DMatrix::<f64>::zeros(n, 2 * n + 1);
        for k in 0..n {
            pts.set_column(1 + k, &l.column(k));
            pts.set_column(1 + n + k, &(-l.column(k)));
        }
        let prop = &f * &pts;
        let (mean, p_minus) = weighted_moments(&prop, &w, &q);
        assert_relative_eq!(mean, DVector::zeros(n), epsilon = 1e-14);
        let p_kf = &f * &p * f.transpose() + &q;
        assert_relative_eq!(p_minus, p_kf, epsilon = 1e-12);
        let (mean, p_minus) = weighted_moments(&prop, &w, &DMatrix::zeros(n, n));
        let p_kf = &f * &p * f.transpose();
        // two 2-D features of a linear measurement
        let h = DMatrix::from_fn(4, n, |i, j| ((i + 2 * j) as f64 * 0.9).cos());
        let y = &h * &prop;
        let r = [0.3, 0.3, 0.5, 0.5];
        let z = [0.4, -0.2, 0.1, 0.3];
        let u = unscented_update(&prop, &mean, &p_minus, &y, &r, &z, &w, 0.0, n);
        let rm = DMatrix::from_diagonal(&DVector::from_column_slice(&r));
        let s = &h * &p_kf * h.transpose() + &rm;
        let k = &p_kf * h.transpose() * s.clone().try_inverse().unwrap();
        let nu = DVector::from_column_slice(&z);
        assert_relative_eq!(u.dx.clone().unwrap(), &k * &nu, epsilon = 1e-12);
        assert_relative_eq!(u.p_plus, &p_kf - &k * &s * k.transpose(), epsilon = 1e-12);
        let nis = (nu.transpose() * s.try_inverse().unwrap() * &nu)[(0, 0)];
        assert_relative_eq!(u.nis, nis, epsilon = 1e-12);
        assert_eq!(u.n_measurements, 4);
    }

    /// For a linear measurement the posterior-linearized pass is the Kalman update whatever
    /// its linearization point (the slope is exact, the residual zero): from sigma points about
    /// an arbitrary `dx` and covariance it gives the Kalman correction and covariance. With a
    /// quadratic term it differs (the test can tell a pass that ignores its point).
    #[test]
    fn a_posterior_linearized_pass_on_a_linear_measurement_is_the_kalman_update() {
        let n = 5;
        let w = Weights::new(n, 1.0, 2.0, 1.0);
        let prior = spd(n);
        let h = DMatrix::from_fn(3, n, |i, j| ((i * n + j) as f64 * 0.37).sin());
        let r = [0.2, 0.3, 0.25];
        let z = [0.4, -0.1, 0.7];
        let rm = DMatrix::from_diagonal(&DVector::from_column_slice(&r));
        let s = &h * &prior * h.transpose() + &rm;
        let k = &prior * h.transpose() * s.clone().try_inverse().unwrap();
        let dx_kf = &k * DVector::from_column_slice(&z);
        let p_kf = &prior - &k * &s * k.transpose();
        // an arbitrary linearization point and spread
        let dx = DVector::from_fn(n, |i, _| 0.3 * (i as f64 - 2.0));
        let p = &prior * 0.3 + DMatrix::identity(n, n) * 0.05;
        let points = |f: &dyn Fn(&DVector<f64>) -> DVector<f64>| {
            let e = chart_points(&dx, &sigma_offsets(&p, w.scale).unwrap());
            let y = DMatrix::from_fn(3, 2 * n + 1, |i, j| f(&e.column(j).into_owned())[i]);
            (e, y)
        };
        let (e, y) = points(&|x| &h * x);
        let (d, pp, nis) = linearized_update(&e, &y, &w, &p, &prior, &dx, &z, &r, n).unwrap();
        assert_relative_eq!(d, dx_kf, epsilon = 1e-10);
        assert_relative_eq!(pp, p_kf, epsilon = 1e-10);
        // the NIS of the innovation it applied: the Kalman update's zᵀ S⁻¹ z
        let zv = DVector::from_column_slice(&z);
        let nis_kf = zv.dot(&(s.clone().try_inverse().unwrap() * &zv));
        assert_relative_eq!(nis, nis_kf, max_relative = 1e-10);
        let (e, y) = points(&|x| &h * x + DVector::from_element(3, 0.5 * x[0] * x[0]));
        let (d2, _, _) = linearized_update(&e, &y, &w, &p, &prior, &dx, &z, &r, n).unwrap();
        assert!((d2 - &dx_kf).norm() > 1e-3);
    }

    /// The per-feature gate: a 50 px outlier in one feature is rejected by its own χ²₂ test
    /// while the other feature enters the update (a gate on the stacked vector would not
    /// separate them).
    #[test]
    fn the_gate_rejects_one_outlying_feature_and_keeps_the_other() {
        let n = 4;
        let w = Weights::new(n, 1.0, 2.0, 1.0);
        let p = DMatrix::identity(n, n) * 0.01;
        let l = sigma_offsets(&p, w.scale).unwrap();
        let mut pts = DMatrix::<f64>::zeros(n, 2 * n + 1);
        for k in 0..n {
            pts.set_column(1 + k, &l.column(k));
            pts.set_column(1 + n + k, &(-l.column(k)));
        }
        let h = DMatrix::identity(n, n) * 10.0; // px per unit
        let y = &h * &pts;
        let (mean, p_minus) = weighted_moments(&pts, &w, &DMatrix::zeros(n, n));
        let z = [0.5, -0.3, 50.0, 0.2];
        let u = unscented_update(&pts, &mean, &p_minus, &y, &[1.0; 4], &z, &w, 13.82, n);
        assert_eq!(u.accepted, vec![true, false]);
        assert!(u.d2[1] > 13.82 && u.d2[0] < 13.82, "{:?}", u.d2);
        assert_eq!(u.n_measurements, 2);
        let dx = u.dx.unwrap();
        assert!(dx[2].abs() < 1e-12 && dx[0].abs() > 1e-3, "{dx}");
    }

    /// An innovation covariance that is not positive definite (here a negative noise variance)
    /// refuses the update and says so: the features that passed the gate are counted refused,
    /// not gated, and no correction is applied.
    #[test]
    fn a_non_positive_innovation_covariance_refuses_the_update_and_says_so() {
        let n = 4;
        let w = Weights::new(n, 1.0, 2.0, 1.0);
        let p = DMatrix::identity(n, n) * 0.01;
        let pts = chart_points(&DVector::zeros(n), &sigma_offsets(&p, w.scale).unwrap());
        let (mean, p_minus) = weighted_moments(&pts, &w, &DMatrix::zeros(n, n));
        // two features predicting the same pixels: each 2 × 2 `S = A − εI` is positive, the
        // stacked `[[A − εI, A], [A, A − εI]]` has the eigenvalue −ε
        let y = DMatrix::from_fn(4, 2 * n + 1, |i, j| pts[(i % 2, j)]);
        let r = [-1e-3; 4];
        let u = unscented_update(&pts, &mean, &p_minus, &y, &r, &[0.0; 4], &w, 0.0, n);
        assert!(u.dx.is_none());
        assert!(
            u.d2.iter().all(|d| d.is_finite()),
            "both pass the gate: {u:?}"
        );
        assert!(u.accepted.iter().all(|a| !a));
        assert_eq!(u.refused, 2, "{u:?}");
    }

    /// Eigenvalue repair leaves a non-finite covariance visible (before: a NaN eigenvalue was
    /// clipped to the floor).
    #[test]
    fn repair_does_not_hide_a_non_finite_covariance() {
        let mut p = spd(5);
        p[(2, 3)] = f64::NAN;
        p[(3, 2)] = f64::NAN;
        assert!(repair(&p).iter().any(|v| !v.is_finite()));
        let mut q = spd(5);
        q[(1, 1)] = -1.0;
        let r = repair(&q);
        assert!(r.iter().all(|v| v.is_finite()) && r.clone().cholesky().is_some());
    }

    /// The attitude error states are GRP units, `per_radian()` of them per radian: the same
    /// physical process noise and the same physical covariance, expressed in modified Rodrigues
    /// parameters (`a = 1, f = 1`, ¼ per radian), give the same UKF quaternion covariance and
    /// scale the attitude blocks by ¼ and ⅟₁₆ (before: both ignored `f`).
    #[test]
    fn grp_units_scale_the_process_noise_and_the_ukf_map() {
        let psd = Psd {
            base_lin: 1e-6,
            base_ang: 2e-8,
            ee_lin: 3e-6,
            ee_ang: 4e-8,
        };
        let mrp = Grp::new(1.0, 1.0).unwrap();
        let g = mrp.per_radian();
        assert_eq!(g, 0.25);
        let q4 = process_noise24(&psd, 1.0, &Grp::A1_F4);
        let q1 = process_noise24(&psd, 1.0, &mrp);
        let d = Mat24::from_diagonal(&nalgebra::SVector::<f64, 24>::from_fn(|i, _| {
            if i % 12 < 3 { g } else { 1.0 }
        }));
        assert_relative_eq!(q1, d * q4 * d, epsilon = 1e-20);
        let x = NavState {
            base: BodyMotion {
                q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
                ..BodyMotion::identity()
            },
            ee: BodyMotion {
                q_lvlh_from_body: UnitQuaternion::from_euler_angles(-1.0, 0.4, 0.2),
                ..BodyMotion::identity()
            },
        };
        let p_rad = Mat24::from_diagonal(&nalgebra::SVector::<f64, 24>::from_fn(|i, _| {
            1e-4 * (1.0 + i as f64)
        }));
        let c4 = ukf_cov_from_error(&x, &p_rad, &Grp::A1_F4);
        let c1 = ukf_cov_from_error(&x, &(d * p_rad * d), &mrp);
        assert_relative_eq!(c1, c4, epsilon = 1e-15);
        assert_relative_eq!(ukf_error_cov(&x, &c1, &mrp), d * p_rad * d, epsilon = 1e-12);
    }

    /// Wilson–Hilferty against tabulated χ² quantiles.
    #[test]
    fn chi2_quantiles_match_the_tables() {
        for (k, z, table) in [
            (2.0, Z_999, 13.816),
            (10.0, Z_975, 20.483),
            (10.0, -Z_975, 3.247),
            (100.0, Z_975, 129.561),
        ] {
            let q = chi2_quantile(k, z);
            let tol = if k < 100.0 { 0.03 } else { 1e-3 };
            assert!((q - table).abs() / table < tol, "k {k}: {q} vs {table}");
        }
    }
}
