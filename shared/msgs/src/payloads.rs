//! Payload types. Every struct is `#[repr(C)]` with explicit padding fields, so its layout is
//! identical in every binary; sizes are asserted at compile time at the bottom of this file.

use iceoryx2::prelude::ZeroCopySend;

/// Joint capacity of every joint array (the default arm has 7).
pub const MAX_JOINTS: usize = 8;
/// Largest valid sequence number, 2^53 (≈ 2.9 million years of 100 Hz samples): anything beyond
/// is corrupt, and keeps `seq + window` arithmetic far from overflow.
pub const MAX_SEQ: u64 = 1 << 53;
/// Number of cameras: 0 = base camera, 1 = end-effector camera.
pub const N_CAMERAS: usize = 2;
/// Largest marker id a feature may carry (exclusive); the target model decides which exist.
pub const MAX_MARKER_ID: u32 = 256;
/// Capacity of one feature frame (both cameras).
pub const MAX_FEATURES: usize = 64;
/// Capacity of one innovation sample (two components per feature).
pub const MAX_INNOVATIONS: usize = MAX_FEATURES;
/// Dimension of the filter's error state: for base and EE, δp (GRP, 3), r (3), ω (3), v (3).
pub const ERROR_STATE_DIM: usize = 24;

/// Index of the first component of each error-state block (see [`ERROR_STATE_DIM`]).
pub mod error_state {
    /// Base attitude error (GRP, dimensionless).
    pub const BASE_ATTITUDE: usize = 0;
    /// Base position error (m, LVLH).
    pub const BASE_POSITION: usize = 3;
    /// Base angular-rate error (rad/s, base body axes).
    pub const BASE_RATE: usize = 6;
    /// Base velocity error (m/s, LVLH).
    pub const BASE_VELOCITY: usize = 9;
    /// End-effector attitude error (GRP).
    pub const EE_ATTITUDE: usize = 12;
    /// End-effector position error (m, LVLH).
    pub const EE_POSITION: usize = 15;
    /// End-effector angular-rate error (rad/s, EE body axes).
    pub const EE_RATE: usize = 18;
    /// End-effector velocity error (m/s, LVLH).
    pub const EE_VELOCITY: usize = 21;
}

/// Identifies the process that produced a sample (`Header::source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u32)]
pub enum Source {
    /// Truth dynamics.
    Truth = 1,
    /// Camera projection and noise.
    Camera = 2,
    /// Joint encoders.
    Encoders = 3,
    /// Estimator (USQUE).
    Estimator = 4,
    /// Logger (Rerun).
    Logger = 5,
    /// Supervisor.
    Supervisor = 6,
    /// IPC probe (diagnostics and transport tests).
    Probe = 7,
    /// Flight software: guidance and control.
    Controller = 8,
    /// Image chain: the cameras' images rendered from the truth.
    Render = 9,
    /// Image chain: the markers extracted from the images.
    Features = 10,
}

impl Source {
    /// All sources, in code order.
    pub const ALL: [Source; 10] = [
        Source::Truth,
        Source::Camera,
        Source::Encoders,
        Source::Estimator,
        Source::Logger,
        Source::Supervisor,
        Source::Probe,
        Source::Controller,
        Source::Render,
        Source::Features,
    ];

    /// Lower-case process name.
    pub fn name(self) -> &'static str {
        match self {
            Source::Truth => "truth",
            Source::Camera => "camera",
            Source::Encoders => "encoders",
            Source::Estimator => "estimator",
            Source::Logger => "logger",
            Source::Supervisor => "supervisor",
            Source::Probe => "probe",
            Source::Controller => "controller",
            Source::Render => "render",
            Source::Features => "features",
        }
    }
}

impl TryFrom<u32> for Source {
    type Error = u32;
    fn try_from(code: u32) -> Result<Self, u32> {
        Source::ALL
            .into_iter()
            .find(|s| *s as u32 == code)
            .ok_or(code)
    }
}

/// Header flag: the producer has published its last sample of the run.
pub const FLAG_END_OF_RUN: u32 = 1 << 0;
/// Header flag: the producer was restarted during the run (its first sample after a restart).
pub const FLAG_RESTARTED: u32 = 1 << 1;
/// All header flags a valid sample may carry.
pub const HEADER_FLAGS_KNOWN: u32 = FLAG_END_OF_RUN | FLAG_RESTARTED;

/// Common header of every sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Header/v1")]
pub struct Header {
    /// Per-producer sequence number, starting at 0 and incremented by one per sample.
    pub seq: u64,
    /// Simulation time of the content, ns since scenario start.
    pub t_sim_ns: u64,
    /// Producing process, a [`Source`] code.
    pub source: u32,
    /// Bit set of `FLAG_*` constants.
    pub flags: u32,
}

impl Header {
    /// Header for `source` at `seq`, `t_sim_ns`, no flags.
    pub fn new(source: Source, seq: u64, t_sim_ns: u64) -> Header {
        Header {
            seq,
            t_sim_ns,
            source: source as u32,
            flags: 0,
        }
    }
}

/// Pose and twist of one rigid body relative to the target's LVLH frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::BodyState/v1")]
pub struct BodyState {
    /// Position of the body frame origin, m, LVLH axes.
    pub r_lvlh_m: [f64; 3],
    /// Velocity of the origin relative to LVLH, m/s, LVLH axes.
    pub v_lvlh_m_s: [f64; 3],
    /// Attitude `q_lvlh_from_body`, `[x, y, z, w]`.
    pub q_lvlh_from_body_xyzw: [f64; 4],
    /// Angular velocity of the body relative to LVLH, rad/s, body axes.
    pub omega_body_rad_s: [f64; 3],
}

/// Truth state published by `truth` (100 Hz default).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::TruthState/v1")]
pub struct TruthState {
    /// Common header.
    pub header: Header,
    /// Base (chaser spacecraft body frame at its CoM).
    pub base: BodyState,
    /// End-effector tool frame.
    pub ee: BodyState,
    /// Camera frames (index 0 base camera, 1 EE camera), position m in LVLH.
    pub r_cam_lvlh_m: [[f64; 3]; N_CAMERAS],
    /// Camera attitudes `q_lvlh_from_cam`, `[x, y, z, w]`.
    pub q_lvlh_from_cam_xyzw: [[f64; 4]; N_CAMERAS],
    /// Target attitude `q_lvlh_from_target`, `[x, y, z, w]`.
    pub q_lvlh_from_target_xyzw: [f64; 4],
    /// Target angular velocity relative to LVLH, rad/s, target body axes.
    pub omega_target_body_rad_s: [f64; 3],
    /// Unit vector from the target towards the Sun, LVLH axes.
    pub sun_dir_lvlh: [f64; 3],
    /// 1 when the target is in the Earth's shadow, else 0.
    pub in_shadow: u32,
    /// Number of valid entries in the joint arrays.
    pub n_joints: u32,
    /// Link-side joint angles, rad.
    pub q_link_rad: [f64; MAX_JOINTS],
    /// Link-side joint rates, rad/s.
    pub qd_link_rad_s: [f64; MAX_JOINTS],
    /// Motor shaft angles (before the gear), rad.
    pub q_motor_rad: [f64; MAX_JOINTS],
    /// Motor shaft rates, rad/s.
    pub qd_motor_rad_s: [f64; MAX_JOINTS],
}

/// Commands applied to the plant, known to the filter as inputs (published by `truth`).
///
/// What the onboard computer commanded, nothing more: the base wrench in base body axes (the
/// thrusters' and wheels' own axes) and the joint torques. In the default scenario both are
/// open-loop functions of the guidance reference; see ARCHITECTURE.md "What each stream knows".
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Commands/v3")]
pub struct Commands {
    /// Common header; `t_sim_ns` is the time from which the command holds.
    pub header: Header,
    /// Torque on the base about its CoM, N·m, base body axes.
    pub torque_base_body_nm: [f64; 3],
    /// Force on the base at its CoM, N, base body axes.
    pub force_base_body_n: [f64; 3],
    /// Number of valid entries in the joint arrays.
    pub n_joints: u32,
    /// Explicit padding (always 0).
    pub _pad: u32,
    /// Link-side joint torque commands, N·m: the drives' feed-forward (rigid model along the
    /// reference, rotors reflected through the gears: `τ_ff + J_m N² q̈_ref`); each drive closes
    /// its own position loop on its motor encoder around it.
    pub tau_joint_nm: [f64; MAX_JOINTS],
    /// The rigid model's feed-forward link torques τ_ff, N·m (the drives' reference deflection).
    pub tau_ff_nm: [f64; MAX_JOINTS],
    /// The drives' joint reference at `t_sim_ns`, rad (ramped with its rate inside the period).
    pub q_ref_rad: [f64; MAX_JOINTS],
    /// Its rate, rad/s.
    pub qd_ref_rad_s: [f64; MAX_JOINTS],
    /// Its acceleration, rad/s².
    pub qdd_ref_rad_s2: [f64; MAX_JOINTS],
    /// The controller's mode, a `CONTROL_MODE_*` code.
    pub mode: u32,
    /// Bit set of `CONTROL_FLAG_*`.
    pub control_flags: u32,
    /// Why the loop holds (a `HOLD_REASON_*` code; 0 unless `mode` is hold).
    pub hold_reason: u32,
    /// Explicit padding (always 0).
    pub _pad2: u32,
    /// The mission clock at this tick, s (the plan's time; behind real time after a hold).
    pub mission_time_s: f64,
    /// Time the controller declared capture (on its estimate), ns; 0 before
    /// (`CONTROL_FLAG_CAPTURED` says which).
    pub captured_t_ns: u64,
}

/// Control mode: the plan's feed-forward alone (the paper's scenario).
pub const CONTROL_MODE_OPEN_LOOP: u32 = 0;
/// Control mode: closed on the published estimates.
pub const CONTROL_MODE_CLOSED_LOOP: u32 = 1;
/// Control mode: hold (the base keeps station on its last trusted estimate, the arm stops).
pub const CONTROL_MODE_HOLD: u32 = 2;
/// Control flag: capture declared (`captured_t_ns` holds its time).
pub const CONTROL_FLAG_CAPTURED: u32 = 1 << 0;
/// All control flags a valid command may carry.
pub const CONTROL_FLAGS_KNOWN: u32 = CONTROL_FLAG_CAPTURED;
/// Hold reason: no estimate for longer than the scenario's silence deadline.
pub const HOLD_REASON_SILENCE: u32 = 1;
/// Hold reason: the estimator flags divergence.
pub const HOLD_REASON_DIVERGED: u32 = 2;
/// Hold reason: the estimator flags a degraded estimate (a camera without accepted features).
pub const HOLD_REASON_DEGRADED: u32 = 3;
/// Hold reason: a position 3σ above the scenario's bound.
pub const HOLD_REASON_COVARIANCE: u32 = 4;
/// Hold reason: a non-finite estimate.
pub const HOLD_REASON_NON_FINITE: u32 = 5;
/// Largest hold-reason code.
pub const HOLD_REASON_MAX: u32 = HOLD_REASON_NON_FINITE;

/// What a hold-reason code means, for events and logs.
pub fn hold_reason_text(code: u32) -> &'static str {
    match code {
        HOLD_REASON_SILENCE => "estimator silent",
        HOLD_REASON_DIVERGED => "the estimator flags divergence",
        HOLD_REASON_DEGRADED => "the estimator is degraded",
        HOLD_REASON_COVARIANCE => "position 3σ above its bound",
        HOLD_REASON_NON_FINITE => "a non-finite estimate",
        _ => "unknown",
    }
}

/// Joint encoder readings (published by `encoders`, 100 Hz default).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::JointReadings/v1")]
pub struct JointReadings {
    /// Common header; `t_sim_ns` equals the truth sample's time.
    pub header: Header,
    /// Number of valid joint entries.
    pub n_joints: u32,
    /// Bit `i` set when joint `i`'s reading is valid.
    pub valid_mask: u32,
    /// Raw motor encoder counts.
    pub counts: [i64; MAX_JOINTS],
    /// Link angle as read through the gear ratio, rad.
    pub q_link_rad: [f64; MAX_JOINTS],
    /// Link rate as the encoder gives it, rad/s.
    pub qd_link_rad_s: [f64; MAX_JOINTS],
}

/// User header of a feature frame (the slice holds the [`Feature`]s).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::FeatureFrameHeader/v1")]
pub struct FeatureFrameHeader {
    /// Common header; `t_sim_ns` is the exposure time (equal to a truth sample's time).
    pub header: Header,
    /// Number of features in the slice.
    pub n_features: u32,
    /// Bit `c` set when camera `c` delivered an image for this frame (clear during an outage).
    pub camera_mask: u32,
}

/// One detected marker in one image.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Feature/v2")]
pub struct Feature {
    /// Camera index (< [`N_CAMERAS`]).
    pub camera: u32,
    /// Marker id (< [`MAX_MARKER_ID`]).
    pub marker_id: u32,
    /// Horizontal pixel coordinate, px (0 = left edge of the first pixel column).
    pub u_px: f64,
    /// Vertical pixel coordinate, px (0 = top edge of the first pixel row).
    pub v_px: f64,
    /// The detector's covariance of `(u, v)`, px²: `[uu, uv, vv]`; all zero when the source
    /// gives none (the projected camera: the estimator uses the scenario's `pixel_sigma_px`).
    pub cov_px2: [f64; 3],
}

impl Feature {
    /// Whether the source gave a covariance.
    pub fn has_covariance(&self) -> bool {
        self.cov_px2 != [0.0; 3]
    }
}

/// Most bytes of one image frame: both cameras' 8-bit images, up to 2048 × 1536 each.
pub const MAX_IMAGE_BYTES: usize = 2 * 2048 * 1536;

/// User header of an image frame: the rendered 8-bit images of the cameras whose frame time it
/// is, row-major one after the other in the slice (camera 0's first).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::ImageFrameHeader/v1")]
pub struct ImageFrameHeader {
    /// Common header; `t_sim_ns` is the exposure time (a truth sample's time).
    pub header: Header,
    /// Width of each camera's image, px (0: no image of that camera in this frame).
    pub width: [u32; 2],
    /// Height of each camera's image, px.
    pub height: [u32; 2],
    /// Bit `c` set when camera `c` had a frame time (its image may still be missing, below).
    pub camera_mask: u32,
    /// Bit `c` set when camera `c` delivered an image (clear during an outage).
    pub delivered_mask: u32,
    /// Exposure of each image, s.
    pub exposure_s: [f64; 2],
    /// Gain of each image, electrons per DN.
    pub electrons_per_dn: [f64; 2],
}

impl ImageFrameHeader {
    /// Bytes of camera `c`'s image in the slice, and where they start.
    pub fn image_range(&self, c: usize) -> core::ops::Range<usize> {
        let len = |k: usize| {
            if self.delivered_mask & (1 << k) != 0 {
                self.width[k] as usize * self.height[k] as usize
            } else {
                0
            }
        };
        let start = (0..c).map(len).sum::<usize>();
        start..start + len(c)
    }

    /// Bytes of all the images.
    pub fn payload_len(&self) -> usize {
        self.image_range(1).end
    }
}

/// Most bytes of one preview frame: both cameras' JPEG files.
pub const MAX_PREVIEW_BYTES: usize = 2 * 384 * 1024;

/// User header of a preview frame (the recording's view of the images the extractor read):
/// each camera's image of the frame, binned, as a JPEG file, one after the other in the slice.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::PreviewHeader/v1")]
pub struct PreviewHeader {
    /// Common header: the image frame's time and sequence number.
    pub header: Header,
    /// Width of each camera's preview, px (0: no image).
    pub width: [u32; 2],
    /// Height of each camera's preview, px.
    pub height: [u32; 2],
    /// Bytes of each camera's JPEG file (0: no image).
    pub jpeg_len: [u32; 2],
    /// JPEG quality used, 1–100 (lowered until the files fit [`MAX_PREVIEW_BYTES`]).
    pub quality: [u32; 2],
    /// Camera pixels per preview pixel along each axis (a preview pixel is the mean of
    /// `binning × binning` camera pixels).
    pub binning: [u32; 2],
}

impl PreviewHeader {
    /// Bytes of camera `c`'s JPEG file in the slice, and where they start.
    pub fn jpeg_range(&self, c: usize) -> core::ops::Range<usize> {
        let start = self.jpeg_len[..c]
            .iter()
            .map(|&n| n as usize)
            .sum::<usize>();
        start..start + self.jpeg_len[c] as usize
    }
}

/// Estimator flag: a measurement update was applied at this time.
pub const EST_FLAG_UPDATED: u32 = 1 << 0;
/// Estimator flag: the covariance needed repair (jitter or eigenvalue clipping) in this step.
pub const EST_FLAG_COVARIANCE_REPAIRED: u32 = 1 << 1;
/// Estimator flag: the estimator resumed from a checkpoint.
pub const EST_FLAG_RESUMED: u32 = 1 << 2;
/// Estimator flag: a consistency alarm (NIS far outside its χ² bounds).
pub const EST_FLAG_INCONSISTENT: u32 = 1 << 3;
/// Estimator flag: degraded: a camera has given no accepted feature for
/// `DEGRADED_AFTER_FRAMES` frames in a row (outage, occlusion or every feature gated); the
/// bodies it observes are propagated on the model alone and their covariance grows.
pub const EST_FLAG_DEGRADED: u32 = 1 << 4;
/// Estimator flag: a camera locked out by the gate (no accepted feature for
/// `DEGRADED_AFTER_FRAMES` frames, every one of at least three features of this frame gated)
/// was re-acquired: the covariance of the body it observes was grown until its features were
/// consistent.
pub const EST_FLAG_REACQUIRED: u32 = 1 << 5;
/// Estimator flag: the frame's features passed the gate but the update was refused: their
/// innovation covariance was not positive definite (the features are counted as rejected).
pub const EST_FLAG_UPDATE_REFUSED: u32 = 1 << 6;
/// Frames in a row without an accepted feature of a camera before [`EST_FLAG_DEGRADED`].
pub const DEGRADED_AFTER_FRAMES: u32 = 3;
/// All estimate flags a valid sample may carry.
pub const EST_FLAGS_KNOWN: u32 = EST_FLAG_UPDATED
    | EST_FLAG_COVARIANCE_REPAIRED
    | EST_FLAG_RESUMED
    | EST_FLAG_INCONSISTENT
    | EST_FLAG_DEGRADED
    | EST_FLAG_REACQUIRED
    | EST_FLAG_UPDATE_REFUSED;

/// The estimate published by `estimator` after every propagation/update.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Estimate/v2")]
pub struct Estimate {
    /// Common header.
    pub header: Header,
    /// Estimated base state.
    pub base: BodyState,
    /// Estimated end-effector state.
    pub ee: BodyState,
    /// 3σ of every error state, in [`error_state`] order (GRP, m, rad/s, m/s).
    pub sigma3: [f64; ERROR_STATE_DIM],
    /// Normalized innovation squared of the last update (0 when none).
    pub nis: f64,
    /// Number of scalar measurements in that update (the NIS's χ² degrees of freedom).
    pub n_measurements: u32,
    /// Number of features rejected (invalid or gated) in that update.
    pub n_rejected: u32,
    /// Bit set of `EST_FLAG_*`.
    pub flags: u32,
    /// Explicit padding (always 0).
    pub _pad: u32,
    /// Simulation time of the feature frame whose processing published this estimate, ns
    /// (≥ `header.t_sim_ns`): it exists from then on (a closed loop uses it `latency_s` later).
    pub t_frame_ns: u64,
}

/// User header of an innovation sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::InnovationHeader/v1")]
pub struct InnovationHeader {
    /// Common header (time of the feature frame).
    pub header: Header,
    /// Number of innovations in the slice.
    pub n_innovations: u32,
    /// Explicit padding (always 0).
    pub _pad: u32,
    /// NIS of the stacked accepted innovations.
    pub nis: f64,
}

/// Innovation of one feature (2-D), with its predicted covariance.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Innovation/v1")]
pub struct Innovation {
    /// Camera index.
    pub camera: u32,
    /// Marker id.
    pub marker_id: u32,
    /// Measured minus predicted, px.
    pub nu_px: [f64; 2],
    /// Innovation covariance `[s_uu, s_uv, s_vv]`, px².
    pub s_px2: [f64; 3],
    /// Squared Mahalanobis distance of this innovation (χ²₂ gate statistic).
    pub d2: f64,
    /// 1 when the feature passed the gate and entered the update, else 0.
    pub accepted: u32,
    /// Explicit padding (always 0).
    pub _pad: u32,
}

/// Most constant parameters a checkpoint carries (a calibrated filter's calibration).
pub const CHECKPOINT_MAX_PARAMS: usize = 40;
/// Largest filter chart a checkpoint carries: the base's 12 error states and the parameters.
pub const CHECKPOINT_MAX_CHART: usize = 12 + CHECKPOINT_MAX_PARAMS;

/// Everything a restarted estimator needs to resume (published after every update, history 1).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("smsnav::EstimatorCheckpoint/v4")]
pub struct EstimatorCheckpoint {
    /// Common header; `t_sim_ns` is the time of the state.
    pub header: Header,
    /// Base state estimate.
    pub base: BodyState,
    /// End-effector state estimate.
    pub ee: BodyState,
    /// Full error-state covariance, row-major, [`error_state`] order.
    pub covariance: [f64; ERROR_STATE_DIM * ERROR_STATE_DIM],
    /// The last command consumed (the input held over the next interval).
    pub last_command: Commands,
    /// The last joint readings consumed.
    pub last_joints: JointReadings,
    /// Sequence number of the last feature frame consumed.
    pub last_feature_seq: u64,
    /// Time of the last feature frame consumed, ns.
    pub last_feature_t_ns: u64,
    /// Updates in a row with NIS above its bound (the divergence flag's streak).
    pub nis_streak: u32,
    /// Per camera (base, EE), frames in a row without an accepted feature.
    pub starved_frames: [u32; 2],
    /// A calibrated filter's chart dimension (12 + its parameters; 0 for the paper's filter,
    /// whose state is `base`, `ee` and `covariance`).
    pub chart_dim: u32,
    /// A calibrated filter's constant parameters (the first `chart_dim − 12`).
    pub params: [f64; CHECKPOINT_MAX_PARAMS],
    /// A calibrated filter's covariance in its chart's coordinates: element (i, j) at
    /// `i · CHECKPOINT_MAX_CHART + j` for i, j < `chart_dim` (the rest zero).
    pub chart_covariance: [f64; CHECKPOINT_MAX_CHART * CHECKPOINT_MAX_CHART],
}

impl Default for EstimatorCheckpoint {
    fn default() -> Self {
        EstimatorCheckpoint {
            header: Header::default(),
            base: BodyState::default(),
            ee: BodyState::default(),
            covariance: [0.0; ERROR_STATE_DIM * ERROR_STATE_DIM],
            last_command: Commands::default(),
            last_joints: JointReadings::default(),
            last_feature_seq: 0,
            last_feature_t_ns: 0,
            nis_streak: 0,
            starved_frames: [0; 2],
            chart_dim: 0,
            params: [0.0; CHECKPOINT_MAX_PARAMS],
            chart_covariance: [0.0; CHECKPOINT_MAX_CHART * CHECKPOINT_MAX_CHART],
        }
    }
}

/// Life-cycle state of a process, carried in [`Health::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u32)]
pub enum HealthState {
    /// Process up, opening its services.
    Starting = 0,
    /// Services open, waiting for input.
    Ready = 1,
    /// Processing.
    Running = 2,
    /// End of run seen, flushing.
    Draining = 3,
    /// Finished normally.
    Finished = 4,
    /// Stopped on an error.
    Failed = 5,
}

impl TryFrom<u32> for HealthState {
    type Error = u32;
    fn try_from(code: u32) -> Result<Self, u32> {
        use HealthState::*;
        [Starting, Ready, Running, Draining, Finished, Failed]
            .into_iter()
            .find(|s| *s as u32 == code)
            .ok_or(code)
    }
}

/// Heartbeat and progress report of one process. Producers use the consumers' progress for
/// application-level flow control; the supervisor uses it for liveness.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("smsnav::Health/v1")]
pub struct Health {
    /// Common header (`source` names the reporting process, `t_sim_ns` its progress time).
    pub header: Header,
    /// Operating-system process id.
    pub pid: u32,
    /// A [`HealthState`] code.
    pub state: u32,
    /// Simulation time up to which all input has been consumed, ns.
    pub progress_t_ns: u64,
    /// Sequence number of the last main-input sample consumed (`u64::MAX` before the first).
    pub progress_seq: u64,
    /// Samples received so far.
    pub received: u64,
    /// Samples rejected by validation so far.
    pub rejected: u64,
    /// How many times this process was restarted in this run.
    pub restarts: u32,
    /// Explicit padding (always 0).
    pub _pad: u32,
}

// Layout assertions: a change here is a change of contract and needs a new `/vN` type name.
const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<Header>() == 24 && align_of::<Header>() == 8);
    assert!(size_of::<BodyState>() == 104 && align_of::<BodyState>() == 8);
    assert!(size_of::<TruthState>() == 24 + 2 * 104 + 48 + 64 + 32 + 24 + 24 + 8 + 4 * 64);
    assert!(offset_of!(TruthState, q_link_rad) == 24 + 208 + 48 + 64 + 32 + 24 + 24 + 8);
    assert!(size_of::<Commands>() == 24 + 48 + 8 + 5 * 64 + 16 + 16);
    assert!(size_of::<JointReadings>() == 24 + 8 + 3 * 64);
    assert!(size_of::<FeatureFrameHeader>() == 32);
    assert!(size_of::<Feature>() == 24 + 24 && align_of::<Feature>() == 8);
    assert!(size_of::<ImageFrameHeader>() == 24 + 8 + 8 + 8 + 16 + 16);
    assert!(size_of::<Estimate>() == 24 + 208 + 192 + 8 + 16 + 8);
    assert!(size_of::<PreviewHeader>() == 24 + 40);
    assert!(size_of::<InnovationHeader>() == 40);
    assert!(size_of::<Innovation>() == 8 + 16 + 24 + 8 + 8);
    assert!(
        size_of::<EstimatorCheckpoint>()
            == 24
                + 208
                + 8 * ERROR_STATE_DIM * ERROR_STATE_DIM
                + size_of::<Commands>()
                + 224
                + 16
                + 16
                + 8 * CHECKPOINT_MAX_PARAMS
                + 8 * CHECKPOINT_MAX_CHART * CHECKPOINT_MAX_CHART
    );
    assert!(size_of::<Health>() == 24 + 8 + 32 + 8);
    assert!(offset_of!(Health, progress_t_ns) == 32);
};

/// Payloads and slice headers that start with the common [`Header`].
pub trait HasHeader {
    /// The common header.
    fn header(&self) -> &Header;
}

macro_rules! has_header {
    ($($t:ty),*) => {$(
        impl HasHeader for $t {
            fn header(&self) -> &Header {
                &self.header
            }
        }
    )*};
}
has_header!(
    TruthState,
    Commands,
    JointReadings,
    FeatureFrameHeader,
    Estimate,
    InnovationHeader,
    EstimatorCheckpoint,
    Health
);

/// Payloads stored as raw bytes in files (checkpoints, journals).
///
/// # Safety
/// Implementors are `#[repr(C)]`, `Copy`, made of integer and float fields and explicit
/// padding fields only (layouts asserted above), so their bytes hold no uninitialized memory
/// and every bit pattern is a value (validate before use).
pub unsafe trait Pod: Copy + Default + 'static {}
// SAFETY: each is repr(C) of u32/u64/f64 fields and explicit padding (asserted above).
unsafe impl Pod for Estimate {}
// SAFETY: as above.
unsafe impl Pod for EstimatorCheckpoint {}
// SAFETY: as above.
unsafe impl Pod for Commands {}

/// The bytes of `x`.
pub fn bytes_of<T: Pod>(x: &T) -> &[u8] {
    // SAFETY: `Pod` guarantees every byte is initialized; the slice covers exactly `x`.
    unsafe { std::slice::from_raw_parts((x as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A value from exactly `size_of::<T>()` bytes (`None` for another length); not validated.
pub fn from_bytes<T: Pod>(b: &[u8]) -> Option<T> {
    if b.len() != size_of::<T>() {
        return None;
    }
    let mut x = T::default();
    // SAFETY: `Pod`: every bit pattern is a value of `T`; the lengths match (checked above).
    unsafe { std::ptr::copy_nonoverlapping(b.as_ptr(), (&mut x as *mut T).cast::<u8>(), b.len()) };
    Some(x)
}
