//! The scenario file schema (`configs/default.toml` documents every field with its unit).
//! Every struct rejects unknown fields, so a typo is an error and never a silently ignored value.

use serde::{Deserialize, Serialize};

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Duration, rates, seed, pacing, output.
    pub run: Run,
    /// Target orbit and gravity model.
    pub orbit: Orbit,
    /// Target geometry, markers, spin.
    pub target: Target,
    /// Sun direction and eclipses.
    pub sun: Sun,
    /// Chaser robot model and frames.
    pub chaser: Chaser,
    /// Guidance: base line and EE keypoints.
    pub trajectory: Trajectory,
    /// Geared flexible joint drives and calibration errors.
    pub joints: Joints,
    /// Base control.
    pub control: Control,
    /// Cameras and encoders.
    pub sensors: Sensors,
    /// Estimator settings.
    pub filter: Filter,
    /// Data and process faults at simulation times.
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// How the supervisor restarts processes (defaults when absent).
    #[serde(default)]
    pub supervisor: Supervisor,
}

/// When the supervisor restarts a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RestartPolicy {
    /// Restart a process that exits abnormally, is killed, or misses its health deadline.
    OnFailure,
    /// Never restart: the first failure ends the run.
    Never,
}

/// Process supervision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Supervisor {
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Restarts allowed per process over the run, [0, 100].
    pub max_restarts: u32,
    /// Wait before the first restart of a process, s, [0, 60]; doubled at each further one.
    pub backoff_s: f64,
    /// A running process silent on the health service for longer than this is declared hung,
    /// killed and restarted, s, [0.5, 600].
    pub health_deadline_s: f64,
    /// Give up on a run whose processes do not all finish within this much wall time after
    /// truth finished, s, [1, 3600].
    pub drain_timeout_s: f64,
}

impl Default for Supervisor {
    fn default() -> Self {
        Supervisor {
            restart: RestartPolicy::OnFailure,
            max_restarts: 3,
            backoff_s: 0.5,
            health_deadline_s: 10.0,
            drain_timeout_s: 120.0,
        }
    }
}

/// Run settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Rate of truth samples (state and commands), Hz; its period must be a whole number of ns.
    pub truth_rate_hz: f64,
    /// Integration step of the truth plant, s; must divide the truth period.
    pub integration_step_s: f64,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// 0 = as fast as possible; > 0 = simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// Directory for recordings and summaries (relative to the working directory).
    pub output_dir: String,
    /// The logger stops, with the cause, when less than this is free on the output
    /// directory's file system, MiB (a full disk truncates the recording silently otherwise).
    #[serde(default = "default_min_free_disk_mib")]
    pub min_free_disk_mib: f64,
}

fn default_min_free_disk_mib() -> f64 {
    16.0
}

/// Gravity model of the truth simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GravityModel {
    /// Point-mass Earth.
    Kepler,
    /// Point mass + J2 zonal harmonic.
    J2,
}

/// Target orbit (osculating Keplerian elements at scenario start, Earth-centred inertial).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Orbit {
    /// Semi-major axis, m.
    pub semi_major_axis_m: f64,
    /// Eccentricity, [0, 1).
    pub eccentricity: f64,
    /// Inclination, deg.
    pub inclination_deg: f64,
    /// Right ascension of the ascending node, deg.
    pub raan_deg: f64,
    /// Argument of perigee, deg.
    pub arg_perigee_deg: f64,
    /// True anomaly at scenario start, deg.
    pub true_anomaly_deg: f64,
    /// Gravity model.
    pub gravity: GravityModel,
    /// Earth's gravitational parameter, m³/s².
    pub mu_m3_s2: f64,
    /// Earth's equatorial radius, m.
    pub earth_radius_m: f64,
    /// J2 coefficient (dimensionless).
    pub j2: f64,
}

/// One fiducial marker on the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Marker {
    /// Marker id (what the feature detector reports), < 256.
    pub id: u32,
    /// Position in the target body frame (origin at the box centre), m.
    pub position_body_m: [f64; 3],
}

/// The uncooperative target: a box spinning about LVLH Z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Box edge lengths along body x, y, z, m.
    pub size_m: [f64; 3],
    /// Spin rate about LVLH Z, deg/s (sign gives the direction).
    pub spin_rate_deg_s: f64,
    /// Fixed tilt of the body axes from the spin frame, roll-pitch-yaw (x-y-z), deg; must not
    /// align LVLH Z with a body (principal) axis.
    pub tilt_deg: [f64; 3],
    /// Spin angle at scenario start, deg.
    pub initial_spin_angle_deg: f64,
    /// Markers (the default scenario: the eight corners).
    pub markers: Vec<Marker>,
}

/// Sun direction model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SunModel {
    /// A fixed direction in the Earth-centred inertial frame.
    FixedInertial,
}

/// The Sun.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sun {
    /// Direction model.
    pub model: SunModel,
    /// Right ascension of the Sun direction (inertial), deg.
    pub right_ascension_deg: f64,
    /// Declination of the Sun direction (inertial), deg.
    pub declination_deg: f64,
    /// Whether the Earth's shadow darkens the target.
    pub eclipses: bool,
}

/// The chaser robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chaser {
    /// URDF file, relative to the scenario file's directory.
    pub urdf: String,
    /// URDF link of the spacecraft base (floating).
    pub base_link: String,
    /// URDF link of the end-effector tool frame.
    pub ee_link: String,
    /// URDF link of the base camera's optical frame (z forward, x right, y down).
    pub base_camera_link: String,
    /// URDF link of the EE camera's optical frame.
    pub ee_camera_link: String,
    /// Radius of the capsules the arm's links are for the cameras' occlusion check, m (every
    /// camera model, in one process or many, must use the same: bit-identity depends on it).
    #[serde(default = "default_link_radius_m")]
    pub link_radius_m: f64,
}

fn default_link_radius_m() -> f64 {
    0.1
}

/// One progress keypoint of the base line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgressKeypoint {
    /// Time, s.
    pub t_s: f64,
    /// Fraction of the line covered, [0, 1].
    pub fraction: f64,
}

/// Base guidance: a straight line in LVLH with a non-uniform speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseTrajectory {
    /// Start of the line (base CoM), m, LVLH.
    pub start_lvlh_m: [f64; 3],
    /// End of the line, m, LVLH.
    pub end_lvlh_m: [f64; 3],
    /// Progress along the line, joined by minimum-jerk segments (strictly increasing times,
    /// first at 0 s, last at or after the run's end).
    pub progress: Vec<ProgressKeypoint>,
    /// Direction (LVLH) the camera's image "up" (−y optical) is kept closest to.
    pub camera_up_lvlh: [f64; 3],
}

/// One EE keypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EeKeypoint {
    /// Time, s.
    pub t_s: f64,
    /// EE tool frame origin relative to the base CoM, m, base body axes.
    pub r_base_m: [f64; 3],
}

/// EE guidance: keypoints relative to the base, minimum-jerk in between, camera on the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EeTrajectory {
    /// Keypoints (strictly increasing times, first at 0 s).
    pub keypoints: Vec<EeKeypoint>,
    /// Direction (LVLH) the EE camera's image "up" is kept closest to.
    pub camera_up_lvlh: [f64; 3],
}

/// Guidance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// Base line.
    pub base: BaseTrajectory,
    /// EE keypoints.
    pub ee: EeTrajectory,
}

/// Geared, flexible joint drives (one entry per actuated URDF joint, in URDF order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joints {
    /// Gear ratio (motor turns per link turn).
    pub gear_ratio: Vec<f64>,
    /// Motor rotor inertia, kg·m² (motor side).
    pub motor_inertia_kgm2: Vec<f64>,
    /// Torsional stiffness between gear output and link, N·m/rad (link side).
    pub stiffness_nm_rad: Vec<f64>,
    /// Torsional damping between gear output and link, N·m·s/rad (link side).
    pub damping_nms_rad: Vec<f64>,
    /// Motor position loop proportional gain, N·m/rad (motor side).
    pub motor_kp_nm_rad: Vec<f64>,
    /// Motor position loop derivative gain, N·m·s/rad (motor side).
    pub motor_kd_nms_rad: Vec<f64>,
    /// Calibration error: joint zero offsets, 1σ, deg (truth robot vs nominal URDF).
    pub zero_offset_sigma_deg: f64,
    /// Calibration error: link lengths (joint origin offsets), 1σ, m.
    pub link_length_sigma_m: f64,
}

/// Control: who flies the chaser (the plan's feed-forward, or the flight software on the
/// estimate) and the closed loop's settings. The `base_*` gains are the removed truth-state PD's
/// and must be 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Control {
    /// Removed (the truth-state PD): must be 0.
    pub base_kp_n_m: f64,
    /// Removed: must be 0.
    pub base_kd_ns_m: f64,
    /// Removed: must be 0.
    pub base_kp_nm_rad: f64,
    /// Removed: must be 0.
    pub base_kd_nms_rad: f64,
    /// Who flies the chaser: the plan's feed-forward alone (`open_loop`, the paper's and the
    /// default) or the flight software on the estimate (`closed_loop`).
    #[serde(default)]
    pub mode: ControlMode,
    /// Compute latency, s: a command in force from `t` uses only estimates of times before
    /// `t − latency_s` (a whole number of truth periods, ≤ 1 s).
    #[serde(default = "default_latency_s")]
    pub latency_s: f64,
    /// The closed loop's gains (`mode = "closed_loop"`).
    #[serde(default)]
    pub closed_loop: ClosedLoopGains,
    /// When the closed loop holds (estimate unhealthy) and how it leaves it.
    #[serde(default)]
    pub hold: HoldPolicy,
    /// The grasp: the handle on the target and the final approach (required by `closed_loop`).
    #[serde(default)]
    pub capture: Option<Capture>,
}

fn default_latency_s() -> f64 {
    0.02
}

/// Who flies the chaser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// The feed-forward of the plan: commands are a function of the reference alone.
    #[default]
    OpenLoop,
    /// Base station-keeping on the estimated base, the arm's inverse-dynamics control on the
    /// estimated EE with the approach to the grasp handle; hold when the estimate is unhealthy.
    ClosedLoop,
}

/// Gains of the closed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClosedLoopGains {
    /// Natural frequency of the base position loop, rad/s (on the estimated base position).
    pub base_position_bandwidth_rad_s: f64,
    /// Natural frequency of the base attitude loop, rad/s.
    pub base_attitude_bandwidth_rad_s: f64,
    /// Damping ratio of both base loops.
    pub base_damping: f64,
    /// Fraction of the estimated EE-to-goal error removed per estimator update (integral
    /// action on the commanded tool pose), [0, 1]; 0 flies the approach on the plan alone.
    pub ee_gain: f64,
    /// Time over which each EE correction is blended in, s (smooth joint references).
    pub ee_blend_s: f64,
}

impl Default for ClosedLoopGains {
    fn default() -> Self {
        ClosedLoopGains {
            base_position_bandwidth_rad_s: 0.05,
            base_attitude_bandwidth_rad_s: 0.1,
            base_damping: 0.9,
            ee_gain: 0.5,
            ee_blend_s: 1.0,
        }
    }
}

/// When the closed loop stops trusting the estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoldPolicy {
    /// Hold when the newest estimate is older than this, s of simulation time.
    pub estimate_silence_s: f64,
    /// Hold when either body's position 3σ (any axis) exceeds this from the pre-grasp start,
    /// m.
    pub max_position_sigma3_m: f64,
    /// Hold on the estimator's degraded flag (a camera without accepted features).
    pub on_degraded: bool,
    /// Healthy filter updates in a row before the loop resumes.
    pub healthy_updates_to_resume: u32,
    /// Time to stop (and to resume) the plan smoothly, s.
    pub ramp_s: f64,
}

impl Default for HoldPolicy {
    fn default() -> Self {
        HoldPolicy {
            estimate_silence_s: 2.5,
            max_position_sigma3_m: 0.05,
            on_degraded: true,
            healthy_updates_to_resume: 2,
            ramp_s: 10.0,
        }
    }
}

/// The grasp handle on the target and the final approach to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Capture {
    /// The grasp point: where the tool frame's origin must be, target body frame, m.
    pub handle_position_body_m: [f64; 3],
    /// The tool's approach axis (its +z) at grasp, target body axes (pointing into the face).
    pub handle_approach_body: [f64; 3],
    /// The tool's +x at grasp, target body axes (made orthogonal to the approach axis).
    pub handle_x_body: [f64; 3],
    /// Mission time the EE starts leaving its plan for the pre-grasp pose, s.
    pub pregrasp_start_s: f64,
    /// Mission time it is at the pre-grasp pose and the final approach starts, s.
    pub approach_start_s: f64,
    /// Mission time the final approach ends on the handle, s.
    pub approach_end_s: f64,
    /// Pre-grasp stand-off along the approach axis, m.
    pub standoff_m: f64,
    /// Capture: EE position within this of the grasp pose, m.
    #[serde(default = "default_capture_position_m")]
    pub position_tolerance_m: f64,
    /// Capture: EE attitude within this of the grasp pose, deg.
    #[serde(default = "default_capture_attitude_deg")]
    pub attitude_tolerance_deg: f64,
    /// Capture: EE speed relative to the handle below this, m/s.
    #[serde(default = "default_capture_speed_m_s")]
    pub speed_tolerance_m_s: f64,
    /// Capture: EE angular rate relative to the handle below this, deg/s.
    #[serde(default = "default_capture_rate_deg_s")]
    pub rate_tolerance_deg_s: f64,
    /// Capture: the conditions held this long, s.
    #[serde(default = "default_capture_hold_s")]
    pub hold_s: f64,
}

fn default_capture_position_m() -> f64 {
    0.01
}
fn default_capture_attitude_deg() -> f64 {
    1.0
}
fn default_capture_speed_m_s() -> f64 {
    0.005
}
fn default_capture_rate_deg_s() -> f64 {
    0.2
}
fn default_capture_hold_s() -> f64 {
    2.0
}

/// A pinhole camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Image width and height, px.
    pub resolution_px: [u32; 2],
    /// Focal length along u, px.
    pub fx_px: f64,
    /// Focal length along v, px.
    pub fy_px: f64,
    /// Principal point u, px.
    pub cx_px: f64,
    /// Principal point v, px.
    pub cy_px: f64,
    /// Radial-tangential distortion `[k1, k2, p1, p2, k3]` (OpenCV order); zeros = none.
    pub distortion: [f64; 5],
    /// Pixel noise, 1σ on each coordinate, px.
    pub pixel_sigma_px: f64,
    /// Markers closer than this to the image border are not reported, px.
    pub image_margin_px: f64,
    /// Frame rate, Hz; at most 1 Hz (the paper: measurements at intervals ≥ 1 s).
    pub rate_hz: f64,
    /// Whether the arm's links can hide markers from this camera.
    pub occlusion_by_arm: bool,
    /// Truth only: 1σ per axis of the camera's mount attitude error, deg (a constant of the
    /// run, drawn from the run seed; the filter assumes the nominal mount). 0: exact.
    #[serde(default)]
    pub mount_attitude_sigma_deg: f64,
    /// Truth only: 1σ per axis of the camera's mount position error, m. 0: exact.
    #[serde(default)]
    pub mount_position_sigma_m: f64,
}

/// The two cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cameras {
    /// Camera on the base (wider).
    pub base: Camera,
    /// Camera on the end-effector (narrower).
    pub ee: Camera,
}

/// Motor-side joint encoders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Encoders {
    /// Sample rate, Hz; its period must be a multiple of the truth period.
    pub rate_hz: f64,
    /// Counts per motor revolution.
    pub counts_per_rev: u32,
    /// Additive noise, 1σ, counts (0 = none).
    pub noise_sigma_counts: f64,
}

/// Sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// Where the cameras' features come from: the projected markers with Gaussian noise (the
    /// paper's model) or rendered images and a marker extractor.
    #[serde(default)]
    pub pipeline: SensorPipeline,
    /// The image chain's scene, optics and detector (used when `pipeline = "images"`).
    #[serde(default)]
    pub images: Images,
    /// Cameras.
    pub cameras: Cameras,
    /// Encoders.
    pub encoders: Encoders,
}

/// Source of the feature frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorPipeline {
    /// Each visible marker's exact projection plus Gaussian pixel noise (`pixel_sigma_px`).
    #[default]
    Projected,
    /// Rendered 8-bit images (AprilTag fiducials on the target's faces) and a marker extractor.
    Images,
}

/// The image chain: the fiducials on the target, the light, the optics and the detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Images {
    /// Edge of each AprilTag 36h11 fiducial including its white border (10 cells), m. Each
    /// marker (a box corner) carries one tag on each of its three faces, flush in the corner.
    pub tag_size_m: f64,
    /// Albedo of the target's faces around the tags.
    pub face_albedo: f64,
    /// Albedo of a tag's white cells.
    pub tag_white_albedo: f64,
    /// Albedo of a tag's black cells.
    pub tag_black_albedo: f64,
    /// Albedo of the arm's links.
    pub arm_albedo: f64,
    /// Diffuse light (Earth albedo) as a fraction of direct sunlight on a face-on surface.
    pub ambient_fraction: f64,
    /// Signal of an albedo-1 surface lit face-on by the Sun at the cameras' exposure, DN.
    pub sun_signal_dn: f64,
    /// Exposure, s (the frame header's; `sun_signal_dn` is the signal at it).
    pub exposure_s: f64,
    /// Sensor gain, electrons per DN (shot noise: √electrons).
    pub electrons_per_dn: f64,
    /// Read noise, electrons (1σ).
    pub read_noise_e: f64,
    /// Black level of the 8-bit output, DN.
    pub black_level_dn: f64,
    /// Optics: 1σ of the Gaussian point-spread function, px.
    pub psf_sigma_px: f64,
    /// Anti-aliasing where the coverage is not exact (the arm's silhouettes, a distorting lens):
    /// a pixel on an edge is the mean of `supersampling²` rays, one in each row and column of a
    /// `supersampling² × supersampling²` grid. Elsewhere a pixel takes its exact area coverage.
    pub supersampling: u32,
    /// Motion blur: each image integrates the scene over the exposure while the camera turns
    /// at its body's angular rate (a linear smear along the image motion at the target).
    pub motion_blur: bool,
    /// The extractor's second pass: the target's pose fitted to the decoded tags, and the tags
    /// too small to decode measured where it puts them (identified by the target's geometry;
    /// pinhole cameras only).
    pub identify_by_pose: bool,
}

impl Default for Images {
    fn default() -> Self {
        Images {
            tag_size_m: 0.6,
            face_albedo: 0.3,
            tag_white_albedo: 0.85,
            tag_black_albedo: 0.04,
            arm_albedo: 0.5,
            ambient_fraction: 0.02,
            sun_signal_dn: 240.0,
            exposure_s: 0.002,
            electrons_per_dn: 40.0,
            read_noise_e: 20.0,
            black_level_dn: 4.0,
            psf_sigma_px: 0.7,
            supersampling: 4,
            motion_blur: false,
            identify_by_pose: false,
        }
    }
}

/// Filter variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterVariant {
    /// Unscented quaternion estimator (multiplicative attitude error).
    Usque,
    /// Plain UKF on additive quaternion components (the paper's comparison).
    Ukf,
}

/// Initial 1σ errors of the filter (the Monte-Carlo dispersions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSigma {
    /// Position, m per axis.
    pub position_m: f64,
    /// Velocity, m/s per axis.
    pub velocity_m_s: f64,
    /// Attitude, deg per axis.
    pub attitude_deg: f64,
    /// Angular rate, deg/s per axis.
    pub rate_deg_s: f64,
}

/// Process noise: white accelerations per body (power spectral densities), what the filter's
/// model leaves out (flexibility, calibration, rotor inertia, integration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessNoise {
    /// Base linear acceleration PSD, m²/s³ (per LVLH axis).
    pub base_linear_accel_psd_m2_s3: f64,
    /// Base angular acceleration PSD, rad²/s³ (per body axis).
    pub base_angular_accel_psd_rad2_s3: f64,
    /// EE linear acceleration PSD, m²/s³.
    pub ee_linear_accel_psd_m2_s3: f64,
    /// EE angular acceleration PSD, rad²/s³.
    pub ee_angular_accel_psd_rad2_s3: f64,
}

/// The filter's process model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessModel {
    /// The paper's eq. (3): the nominal rigid multibody dynamics with the commands as inputs.
    Dynamics,
    /// Constant velocity (zero accelerations relative to LVLH, orbital terms kept): the
    /// baseline without manipulator dynamics that the paper argues against.
    ConstantVelocity,
}

/// What the filter does with the arm's calibration (joint zero offsets and joint-origin
/// offsets, the truth's `[joints]` σ as prior).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationMode {
    /// The paper's 24-state filter: the nominal robot, the EE a state of its own.
    #[default]
    None,
    /// The calibration as consider parameters (Schmidt: carried in the covariance, never
    /// updated); the EE the kinematic output of base, encoders and calibration.
    Consider,
    /// The calibration as estimated states; the EE as for `consider`.
    Estimate,
}

/// Estimator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Filter {
    /// USQUE or UKF.
    pub variant: FilterVariant,
    /// Manipulator dynamics (eq. 3) or constant velocity.
    pub process_model: ProcessModel,
    /// RK4 step of the sigma-point propagation, s; divides every camera period.
    pub integration_step_s: f64,
    /// Propagated estimates published between updates, Hz (0 = only at updates); any whole-ns
    /// period (an output inside an integration step is the step's RK4 continuous extension).
    pub output_rate_hz: f64,
    /// GRP parameter a, [0, 1].
    pub grp_a: f64,
    /// GRP parameter f, > 0 (f = 2(a + 1) makes |δp| ≈ rotation angle).
    pub grp_f: f64,
    /// Unscented transform α, (0, 1].
    pub ut_alpha: f64,
    /// Unscented transform β (2 is optimal for Gaussians).
    pub ut_beta: f64,
    /// Unscented transform κ; λ = α²(n + κ) − n must keep n + λ > 0.
    pub ut_kappa: f64,
    /// Initial errors.
    pub initial_sigma: InitialSigma,
    /// Process noise.
    pub process_noise: ProcessNoise,
    /// χ²₂ gate on each feature's innovation (9.21 = 99 %, 13.82 = 99.9 %); 0 disables.
    pub feature_gate_chi2: f64,
    /// The arm's calibration in the filter (`"none"`: the paper's filter).
    #[serde(default)]
    pub calibration: CalibrationMode,
    /// The calibrated filter's base process noise (`calibration` = consider | estimate; `None`:
    /// `process_noise`'s).
    #[serde(default)]
    pub calibrated_process_noise: Option<CalibratedProcessNoise>,
    /// With a calibrated filter (`calibration` = consider | estimate): each camera's mount
    /// error (rotation vector, then translation, camera axes; prior σ from
    /// `[sensors.cameras.*] mount_*_sigma`) as six more calibration parameters.
    #[serde(default)]
    pub camera_mount_states: bool,
}

/// The base's process noise of a calibrated filter: what is left of its model mismatch once
/// the base reacts as the calibrated robot (its EE is kinematic and has none), sized on a
/// tuning scenario, never on the judged one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibratedProcessNoise {
    /// The scenario the values were sized on (path relative to this file).
    pub tuned_on: String,
    /// Base linear acceleration PSD, m²/s³ (per LVLH axis).
    pub base_linear_accel_psd_m2_s3: f64,
    /// Base angular acceleration PSD, rad²/s³ (per body axis).
    pub base_angular_accel_psd_rad2_s3: f64,
    /// What the joint rates fitted to the encoder readings miss of the links' rates, 1σ per
    /// joint in a quiet stretch, rad/s (over the readings' quantization; empty: none).
    #[serde(default)]
    pub joint_rate_floor_rad_s: Vec<f64>,
    /// And where the reference turns: 1σ per rad/s² the drives' reference acceleration moved
    /// over the fit's window, s (0: none).
    #[serde(default)]
    pub joint_rate_per_accel_change_s: f64,
    /// And while the joint accelerates: 1σ per rad/s² of the drives' reference acceleration at
    /// the fit's end, per joint, s (empty: none).
    #[serde(default)]
    pub joint_rate_per_accel_s: Vec<f64>,
}

/// Which camera a fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraId {
    /// Base camera (index 0).
    Base,
    /// End-effector camera (index 1).
    Ee,
}

/// Which process a crash fault kills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessId {
    /// Truth dynamics.
    Truth,
    /// Camera.
    Camera,
    /// Encoders.
    Encoders,
    /// Estimator.
    Estimator,
    /// Logger.
    Logger,
    /// Controller (flight software).
    Controller,
    /// Image renderer (`sensors.pipeline = "images"`).
    Render,
    /// Marker extractor (`sensors.pipeline = "images"`).
    Features,
}

/// A scenario fault: when it acts, on what, and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "FaultSpec", into = "FaultSpec")]
pub struct Fault {
    /// When: `[start_s, end_s)` (a crash: at `start_s = end_s`).
    pub window: FaultWindow,
    /// On what.
    pub target: FaultTarget,
    /// How.
    pub effect: FaultEffect,
}

/// When a fault acts, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultWindow {
    /// Start, s.
    pub start_s: f64,
    /// End, s (equal to the start for an instant: a crash).
    pub end_s: f64,
}

/// What a fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultTarget {
    /// A camera.
    Camera(CameraId),
    /// A joint's encoder (0-based, URDF order).
    Joint(u32),
    /// A process.
    Process(ProcessId),
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultEffect {
    /// The camera delivers no image.
    Outage,
    /// Some features are displaced by a large error.
    PixelOutliers {
        /// Probability that a feature is an outlier, [0, 1].
        probability: f64,
        /// Size of the displacement, px.
        size_px: f64,
    },
    /// Some features carry NaN coordinates.
    NanPixels {
        /// Probability per feature, [0, 1].
        probability: f64,
    },
    /// Some features are reported with a wrong marker id.
    WrongMarkerIds {
        /// Probability per feature, [0, 1].
        probability: f64,
    },
    /// The encoder repeats its last reading.
    EncoderStuck,
    /// The encoder reading is offset.
    EncoderBias {
        /// Bias on the link angle, deg.
        bias_deg: f64,
    },
    /// The process exits abnormally (the supervisor must restart it).
    Crash,
    /// The image chain's camera sees something its images should not hold
    /// (`sensors.pipeline = "images"`).
    Image(ImageFault),
}

/// What goes wrong in a rendered image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImageFault {
    /// The Sun in the field of view: a saturated disk and its glare over the target's side of
    /// the frame.
    SunInView,
    /// The sensor reads out nothing: black level only.
    BlackFrame,
    /// The optics out of focus: the point-spread function `blur_px` (1σ) instead of the nominal.
    Blur {
        /// 1σ of the defocused PSF, px.
        blur_px: f64,
    },
    /// A spurious bright blob (a specular glint, debris) next to the target.
    BrightBlob {
        /// Its radius, px.
        radius_px: f64,
    },
    /// The frame's header is corrupted in transport (a flipped high bit in the camera's image
    /// width): the whole frame must be rejected, its pixels never read.
    CorruptHeader,
}

impl From<FaultSpec> for Fault {
    fn from(f: FaultSpec) -> Fault {
        use FaultEffect as E;
        use FaultTarget as T;
        let w = |start_s, end_s| FaultWindow { start_s, end_s };
        let (window, target, effect) = match f {
            FaultSpec::CameraOutage {
                camera,
                start_s,
                end_s,
            } => (w(start_s, end_s), T::Camera(camera), E::Outage),
            FaultSpec::PixelOutliers {
                camera,
                start_s,
                end_s,
                probability,
                size_px,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::PixelOutliers {
                    probability,
                    size_px,
                },
            ),
            FaultSpec::NanPixels {
                camera,
                start_s,
                end_s,
                probability,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::NanPixels { probability },
            ),
            FaultSpec::WrongMarkerIds {
                camera,
                start_s,
                end_s,
                probability,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::WrongMarkerIds { probability },
            ),
            FaultSpec::EncoderStuck {
                joint,
                start_s,
                end_s,
            } => (w(start_s, end_s), T::Joint(joint), E::EncoderStuck),
            FaultSpec::EncoderBias {
                joint,
                start_s,
                end_s,
                bias_deg,
            } => (
                w(start_s, end_s),
                T::Joint(joint),
                E::EncoderBias { bias_deg },
            ),
            FaultSpec::ProcessCrash { process, at_s } => {
                (w(at_s, at_s), T::Process(process), E::Crash)
            }
            FaultSpec::SunInView {
                camera,
                start_s,
                end_s,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::Image(ImageFault::SunInView),
            ),
            FaultSpec::BlackFrame {
                camera,
                start_s,
                end_s,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::Image(ImageFault::BlackFrame),
            ),
            FaultSpec::BlurredFrame {
                camera,
                start_s,
                end_s,
                blur_px,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::Image(ImageFault::Blur { blur_px }),
            ),
            FaultSpec::BrightBlob {
                camera,
                start_s,
                end_s,
                radius_px,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::Image(ImageFault::BrightBlob { radius_px }),
            ),
            FaultSpec::CorruptImageHeader {
                camera,
                start_s,
                end_s,
            } => (
                w(start_s, end_s),
                T::Camera(camera),
                E::Image(ImageFault::CorruptHeader),
            ),
        };
        Fault {
            window,
            target,
            effect,
        }
    }
}

impl From<Fault> for FaultSpec {
    /// The file's form. A target that does not fit the effect (only code can build one; a file
    /// cannot) keeps the effect and takes the first camera, joint or process.
    fn from(f: Fault) -> FaultSpec {
        use FaultEffect as E;
        let (start_s, end_s) = (f.window.start_s, f.window.end_s);
        let camera = match f.target {
            FaultTarget::Camera(c) => c,
            _ => CameraId::Base,
        };
        let joint = match f.target {
            FaultTarget::Joint(j) => j,
            _ => 0,
        };
        match f.effect {
            E::Outage => FaultSpec::CameraOutage {
                camera,
                start_s,
                end_s,
            },
            E::PixelOutliers {
                probability,
                size_px,
            } => FaultSpec::PixelOutliers {
                camera,
                start_s,
                end_s,
                probability,
                size_px,
            },
            E::NanPixels { probability } => FaultSpec::NanPixels {
                camera,
                start_s,
                end_s,
                probability,
            },
            E::WrongMarkerIds { probability } => FaultSpec::WrongMarkerIds {
                camera,
                start_s,
                end_s,
                probability,
            },
            E::EncoderStuck => FaultSpec::EncoderStuck {
                joint,
                start_s,
                end_s,
            },
            E::EncoderBias { bias_deg } => FaultSpec::EncoderBias {
                joint,
                start_s,
                end_s,
                bias_deg,
            },
            E::Crash => FaultSpec::ProcessCrash {
                process: match f.target {
                    FaultTarget::Process(p) => p,
                    _ => ProcessId::Truth,
                },
                at_s: start_s,
            },
            E::Image(ImageFault::SunInView) => FaultSpec::SunInView {
                camera,
                start_s,
                end_s,
            },
            E::Image(ImageFault::BlackFrame) => FaultSpec::BlackFrame {
                camera,
                start_s,
                end_s,
            },
            E::Image(ImageFault::Blur { blur_px }) => FaultSpec::BlurredFrame {
                camera,
                start_s,
                end_s,
                blur_px,
            },
            E::Image(ImageFault::BrightBlob { radius_px }) => FaultSpec::BrightBlob {
                camera,
                start_s,
                end_s,
                radius_px,
            },
            E::Image(ImageFault::CorruptHeader) => FaultSpec::CorruptImageHeader {
                camera,
                start_s,
                end_s,
            },
        }
    }
}

impl Fault {
    /// When the fault acts, s: `[start, end)` (a crash: `[at, at]`).
    pub fn window_s(&self) -> (f64, f64) {
        (self.window.start_s, self.window.end_s)
    }

    /// The camera it acts on (0 base, 1 EE), if a camera.
    pub fn camera_index(&self) -> Option<usize> {
        match self.target {
            FaultTarget::Camera(CameraId::Base) => Some(0),
            FaultTarget::Camera(CameraId::Ee) => Some(1),
            _ => None,
        }
    }

    /// One line for people: the kind and its parameters (TOML names).
    pub fn describe(&self) -> String {
        let v = serde_json::to_value(self).unwrap_or_default();
        let kind = v.get("kind").and_then(|k| k.as_str()).unwrap_or("fault");
        let params: Vec<String> = v
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(k, _)| *k != "kind")
            .map(|(k, x)| format!("{k} = {x}"))
            .collect();
        format!("{kind} ({})", params.join(", "))
    }
}

/// A fault as the scenario file writes it: one flat table with a `kind` (`[[faults]]`),
/// read into a [`Fault`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultSpec {
    /// The camera delivers no image.
    CameraOutage {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// Some features are displaced by a large error.
    PixelOutliers {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Probability that a feature is an outlier, [0, 1].
        probability: f64,
        /// Size of the displacement, px.
        size_px: f64,
    },
    /// Some features carry NaN coordinates.
    NanPixels {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Probability per feature, [0, 1].
        probability: f64,
    },
    /// Some features are reported with a wrong marker id.
    WrongMarkerIds {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Probability per feature, [0, 1].
        probability: f64,
    },
    /// An encoder repeats its last reading.
    EncoderStuck {
        /// Joint index (0-based, URDF order).
        joint: u32,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// An encoder reading is offset.
    EncoderBias {
        /// Joint index.
        joint: u32,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Bias on the link angle, deg.
        bias_deg: f64,
    },
    /// A process exits abnormally at a simulation time (the supervisor must restart it).
    ProcessCrash {
        /// Process.
        process: ProcessId,
        /// Time, s.
        at_s: f64,
    },
    /// Image chain: the Sun in the camera's field of view.
    SunInView {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// Image chain: black frames (nothing read out).
    BlackFrame {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// Image chain: defocused frames.
    BlurredFrame {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// 1σ of the defocused PSF, px.
        blur_px: f64,
    },
    /// Image chain: a spurious bright blob next to the target.
    BrightBlob {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Its radius, px.
        radius_px: f64,
    },
    /// Image chain: the frames' headers corrupted between renderer and extractor.
    CorruptImageHeader {
        /// Camera.
        camera: CameraId,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
}
