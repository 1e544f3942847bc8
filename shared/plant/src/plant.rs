//! The high-fidelity truth plant.
//!
//! # Model
//!
//! * The chaser is integrated in a **target-centred frame with inertial axes** (domain-notes §3,
//!   first exact route): every link feels the differential gravity `m Δg(ρ)` (Kepler + J2,
//!   cancellation-free) at its CoM and the gravity-gradient torque, and nothing else from the
//!   orbit; the target's own orbit is integrated alongside (same RK4 steps). Outputs are rotated
//!   into LVLH.
//! * The truth robot is the nominal URDF with seeded calibration errors: joint zero offsets `δ`
//!   (the joint frame turned by `δ` about its axis) and joint-origin offsets (link lengths).
//! * Each joint is a geared drive: motor angle θ (motor side), gear ratio N, rotor inertia J_m,
//!   and a torsional spring-damper between the gear output θ/N and the link angle q:
//!   `τ_s = K (θ/N − q) + D (θ̇/N − q̇)`, `J_m θ̈ = τ_m − τ_s/N`, and `τ_s` drives the link.
//! * Commands come from outside (flight software, `gnc::Controller`), one per truth period,
//!   zero-order hold: the base wrench in base axes, and per joint the feed-forward τ_ff and the
//!   reference `q_ref, q̇_ref, q̈_ref` the drive's motor position loop tracks,
//!   `τ_m = τ_ff/N + J_m N q̈_ref + Kp (θ_ref − θ) + Kd (θ̇_ref − θ̇)` with
//!   `θ_ref = N (q_ref + τ_ff/K)` (deflection pre-compensated) ramped with `q̇_ref` inside the
//!   period. The motor loops run inside the drives on the motor angles and rates.
//! * Integration: classical RK4 at the scenario's step with Kahan-compensated accumulation (the
//!   target orbit lives in the same state vector); the base quaternion is renormalized each step.

use crate::guidance::{Guidance, GuidanceError, Reference};

use nalgebra::{
    DVector, Isometry3, Matrix6xX, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rand_distr::{Distribution, Normal};
use smsnav_config::Scenario;
use smsnav_config::random::{Stream, stream};
use smsnav_geometry::BodyMotion;
pub use smsnav_gnc::DriveCommand;
use smsnav_multibody::{BaseKind, Force, Model, ModelError, State, Workspace};
use smsnav_orbit::{Environment, Gravity, LvlhFrame};

/// Errors building or running the plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The URDF could not be turned into a model.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Guidance failed.
    #[error(transparent)]
    Guidance(#[from] GuidanceError),
    /// The scenario and the robot disagree.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The dynamics failed (a singular articulated inertia).
    #[error("dynamics: {0}")]
    Dynamics(String),
}

/// Geared drive parameters (one entry per joint).
#[derive(Debug, Clone, PartialEq)]
pub struct Drives {
    /// Gear ratio N.
    pub gear: Vec<f64>,
    /// Rotor inertia J_m, kg·m² (motor side).
    pub rotor_inertia: Vec<f64>,
    /// Stiffness K, N·m/rad (link side).
    pub stiffness: Vec<f64>,
    /// Damping D, N·m·s/rad (link side).
    pub damping: Vec<f64>,
    /// Motor loop Kp, N·m/rad (motor side).
    pub kp: Vec<f64>,
    /// Motor loop Kd, N·m·s/rad (motor side).
    pub kd: Vec<f64>,
}

/// The seeded calibration errors of the truth robot, as applied.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Joint zero offsets δ, rad.
    pub zero_offsets_rad: Vec<f64>,
    /// Joint origin offsets, m, parent frame axes.
    pub origin_offsets_m: Vec<Vector3<f64>>,
}

/// The truth at one sample time, everything relative to the target in LVLH.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthOut {
    /// Time, ns since scenario start.
    pub t_ns: u64,
    /// Base frame (base CoM for the chaser).
    pub base: BodyMotion,
    /// Tool frame.
    pub ee: BodyMotion,
    /// Camera frames: 0 base, 1 EE.
    pub cameras: [Isometry3<f64>; 2],
    /// Link angles in the nominal convention (truth joint variable + zero offset), rad.
    pub q_link: Vec<f64>,
    /// Link rates, rad/s.
    pub qd_link: Vec<f64>,
    /// Motor angles, rad.
    pub q_motor: Vec<f64>,
    /// Motor rates, rad/s.
    pub qd_motor: Vec<f64>,
    /// Target attitude `q_lvlh_from_target`.
    pub q_lvlh_from_target: UnitQuaternion<f64>,
    /// Target angular velocity relative to LVLH, rad/s, target axes.
    pub omega_target_body: Vector3<f64>,
    /// Unit vector towards the Sun, LVLH.
    pub sun_dir_lvlh: Vector3<f64>,
    /// Whether the target is in the Earth's shadow.
    pub in_shadow: bool,
}

/// Plant options beyond the scenario (tests switch effects off).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Apply orbital gravity (differential gravity and gravity gradient).
    pub gravity: bool,
    /// Apply the commands (false: zero base wrench and motor torques).
    pub control: bool,
    /// Apply the calibration errors to the truth robot.
    pub calibration: bool,
    /// Perturbation of the true initial base pose away from the reference (translation in
    /// LVLH, m; rotation applied in base body axes). Identity in every run; tests use it to show
    /// that open-loop commands do not depend on the true state.
    pub initial_base_perturbation: Isometry3<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            gravity: true,
            control: true,
            calibration: true,
            initial_base_perturbation: Isometry3::identity(),
        }
    }
}

// State layout: [p (3), quat xyzw (4), q (n), θ (n), twist (6), q̇ (n), θ̇ (n), r_t (3), v_t (3), W (1)]
// W is bookkeeping only: the work the rotating stators do on the rotors, which the reduced
// (Spong) rotor model leaves out of the rotors' kinetic energy (see `momentum_and_energy`).
struct Layout {
    n: usize,
}

impl Layout {
    fn dim(&self) -> usize {
        23 + 4 * self.n
    }
    fn work(&self) -> usize {
        19 + 4 * self.n
    }
    fn q(&self) -> usize {
        7
    }
    fn th(&self) -> usize {
        7 + self.n
    }
    fn tw(&self) -> usize {
        7 + 2 * self.n
    }
    fn qd(&self) -> usize {
        13 + 2 * self.n
    }
    fn thd(&self) -> usize {
        13 + 3 * self.n
    }
    fn target(&self) -> usize {
        13 + 4 * self.n
    }
}

/// Scratch buffers of the derivative (no allocation per call).
struct Scratch {
    ws: Workspace,
    gravity: Vec<Force>,
    fext: Vec<Force>,
    tau: Vec<f64>,
    qdd: Vec<f64>,
    k: [DVector<f64>; 4],
    tmp: DVector<f64>,
    x0: DVector<f64>,
}

/// The plant's integrated state at a truth sample ([`Plant::snapshot`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSnapshot {
    /// Time, ns.
    pub t_ns: u64,
    /// The state vector.
    pub x: Vec<f64>,
    /// Its Kahan compensation.
    pub comp: Vec<f64>,
}

/// The truth plant of one scenario.
pub struct Plant {
    truth: Model,
    nominal: Model,
    drives: Drives,
    calibration: Calibration,
    gravity: Gravity,
    env: Environment,
    options: Options,
    layout: Layout,
    x: DVector<f64>,
    comp: DVector<f64>,
    t_ns: u64,
    step_ns: u64,
    control_period_ns: u64,
    /// The commands in force (`None` before the first, and once the period they held for is
    /// over).
    commands: Option<DriveCommand>,
    scratch: Scratch,
    tool: (usize, Isometry3<f64>),
    cam_frames: [(usize, Isometry3<f64>); 2],
    /// Per joint: the rotor's stator (the parent body) and the rotor axis in its axes.
    stators: Vec<(usize, Vector3<f64>)>,
}

fn joint_fields(scenario: &Scenario, n: usize) -> Result<Drives, PlantError> {
    let j = &scenario.file.joints;
    let d = Drives {
        gear: j.gear_ratio.clone(),
        rotor_inertia: j.motor_inertia_kgm2.clone(),
        stiffness: j.stiffness_nm_rad.clone(),
        damping: j.damping_nms_rad.clone(),
        kp: j.motor_kp_nm_rad.clone(),
        kd: j.motor_kd_nms_rad.clone(),
    };
    if d.gear.len() != n {
        return Err(PlantError::Scenario(format!(
            "{} joint drives for {n} joints",
            d.gear.len()
        )));
    }
    Ok(d)
}

/// The seeded calibration errors of `scenario`'s truth robot (`n` joints), all zero when `on`
/// is false: joint zero offsets and joint-origin offsets drawn from the `[joints]` σ, stream
/// `Calibration` of the run seed (the draws are made either way, in the same order).
pub fn calibration_draw(scenario: &Scenario, n: usize, on: bool) -> Calibration {
    let j = &scenario.file.joints;
    let mut rng = stream(scenario.file.run.seed, Stream::Calibration, 0);
    let zero = Normal::new(0.0, j.zero_offset_sigma_deg.to_radians()).expect("σ ≥ 0 (validated)");
    let len = Normal::new(0.0, j.link_length_sigma_m).expect("σ ≥ 0 (validated)");
    let mut cal = Calibration {
        zero_offsets_rad: vec![0.0; n],
        origin_offsets_m: vec![Vector3::zeros(); n],
    };
    for i in 0..n {
        let (dz, dp) = (
            zero.sample(&mut rng),
            Vector3::new(
                len.sample(&mut rng),
                len.sample(&mut rng),
                len.sample(&mut rng),
            ),
        );
        if on {
            cal.zero_offsets_rad[i] = dz;
            cal.origin_offsets_m[i] = dp;
        }
    }
    cal
}

/// The truth's camera mount errors (base camera, EE camera): per camera a rotation of
/// N(0, σ²) per axis (a rotation vector) and a translation of N(0, σ²) per axis, in the camera
/// frame, from `[sensors.cameras.*] mount_*_sigma` (stream `CameraMount`, index: camera). The
/// true camera frame is the nominal one composed with it; identity where both σ are 0.
pub fn camera_mount_errors(scenario: &Scenario) -> [Isometry3<f64>; 2] {
    let cams = &scenario.file.sensors.cameras;
    [&cams.base, &cams.ee]
        .into_iter()
        .enumerate()
        .map(|(c, cam)| {
            if cam.mount_attitude_sigma_deg == 0.0 && cam.mount_position_sigma_m == 0.0 {
                return Isometry3::identity();
            }
            let mut rng = stream(scenario.file.run.seed, Stream::CameraMount, c as u64);
            let att = Normal::new(0.0, cam.mount_attitude_sigma_deg.to_radians())
                .expect("σ ≥ 0 (validated)");
            let pos = Normal::new(0.0, cam.mount_position_sigma_m).expect("σ ≥ 0 (validated)");
            let mut draw = |d: &Normal<f64>| {
                Vector3::new(d.sample(&mut rng), d.sample(&mut rng), d.sample(&mut rng))
            };
            let rot = draw(&att);
            let t = draw(&pos);
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(rot))
        })
        .collect::<Vec<_>>()
        .try_into()
        .expect("two cameras")
}

/// Applies seeded calibration errors to a copy of the nominal model.
fn perturbed(nominal: &Model, scenario: &Scenario, on: bool) -> (Model, Calibration) {
    let cal = calibration_draw(scenario, nominal.n_joints(), on);
    let truth = if on {
        nominal.with_joint_offsets(&cal.zero_offsets_rad, &cal.origin_offsets_m)
    } else {
        nominal.clone()
    };
    (truth, cal)
}

impl Plant {
    /// Builds the plant of `scenario` (URDF from the scenario, calibration errors seeded).
    pub fn new(scenario: &Scenario, options: Options) -> Result<Plant, PlantError> {
        let nominal = Model::from_urdf_file(&scenario.urdf_path, BaseKind::Floating)?;
        let n = nominal.n_joints();
        let drives = joint_fields(scenario, n)?;
        let (truth, calibration) = perturbed(&nominal, scenario, options.calibration);
        let env = Environment::from_scenario(scenario);
        let gravity = env.gravity;
        let reference = Guidance::new(scenario, &nominal)?.initial_reference()?;
        let frame = |name: &str| {
            let k = nominal
                .frame_index(name)
                .ok_or_else(|| PlantError::Scenario(format!("no frame {name}")))?;
            Ok::<_, PlantError>((nominal.frames[k].body, nominal.frames[k].body_from_frame))
        };
        let tool = frame(&scenario.file.chaser.ee_link)?;
        let mut cam_frames = [
            frame(&scenario.file.chaser.base_camera_link)?,
            frame(&scenario.file.chaser.ee_camera_link)?,
        ];
        let mount_errors = camera_mount_errors(scenario);
        for ((_, f), e) in cam_frames.iter_mut().zip(&mount_errors) {
            if *e != Isometry3::identity() {
                *f *= e;
            }
        }
        let layout = Layout { n };
        let dim = layout.dim();
        let scratch = Scratch {
            ws: Workspace::new(&truth),
            gravity: vec![Force::zeros(); truth.bodies.len()],
            fext: vec![Force::zeros(); truth.bodies.len()],
            tau: vec![0.0; truth.nv()],
            qdd: vec![0.0; n],
            k: [
                DVector::zeros(dim),
                DVector::zeros(dim),
                DVector::zeros(dim),
                DVector::zeros(dim),
            ],
            tmp: DVector::zeros(dim),
            x0: DVector::zeros(dim),
        };
        let stators = truth.joint_axes_in_parents();
        let mut plant = Plant {
            truth,
            nominal,
            drives,
            calibration,
            gravity,
            env,
            options,
            layout,
            x: DVector::zeros(dim),
            comp: DVector::zeros(dim),
            t_ns: 0,
            step_ns: scenario.integration_step_ns,
            control_period_ns: scenario.truth_period_ns,
            commands: None,
            scratch,
            tool,
            cam_frames,
            stators,
        };
        plant.initialize(&reference);
        Ok(plant)
    }

    /// Initial state: on the reference, at rest relative to LVLH, joints undeflected.
    fn initialize(&mut self, r: &Reference) {
        let l = &self.layout;
        let frame = self.frame_at(&self.env.r0_inertial_m, &self.env.v0_inertial_m_s);
        let c = frame.inertial_from_lvlh;
        let base = &r.base;
        let dp = &self.options.initial_base_perturbation;
        let p_i = c * (base.motion.r_lvlh + dp.translation.vector);
        let rot_i =
            UnitQuaternion::from_rotation_matrix(&c) * base.motion.q_lvlh_from_body * dp.rotation;
        let w_b = base.motion.omega_body + rot_i.inverse() * (c * frame.omega_lvlh);
        let v_i = c * (base.motion.v_lvlh + frame.omega_lvlh.cross(&base.motion.r_lvlh));
        let v_b = rot_i.inverse() * v_i;
        let x = &mut self.x;
        x.rows_mut(0, 3).copy_from(&p_i);
        x.rows_mut(3, 4).copy_from(&rot_i.as_ref().coords);
        for i in 0..l.n {
            // unloaded drives: the link sits at θ/N in the truth joint variable, i.e. off by the
            // zero offset δ from where the nominal model (and the encoder) put it
            x[l.q() + i] = r.q[i];
            x[l.th() + i] = self.drives.gear[i] * r.q[i];
            x[l.qd() + i] = r.qd[i];
            x[l.thd() + i] = self.drives.gear[i] * r.qd[i];
        }
        x.rows_mut(l.tw(), 6)
            .copy_from(&Vector6::new(w_b.x, w_b.y, w_b.z, v_b.x, v_b.y, v_b.z));
        x.rows_mut(l.target(), 3).copy_from(&self.env.r0_inertial_m);
        x.rows_mut(l.target() + 3, 3)
            .copy_from(&self.env.v0_inertial_m_s);
    }

    fn frame_at(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> LvlhFrame {
        LvlhFrame::from_gravity(&self.gravity, r, v)
            .expect("the target orbit is non-degenerate (validated)")
    }

    fn target_state(x: &DVector<f64>, l: &Layout) -> (Vector3<f64>, Vector3<f64>) {
        (
            x.fixed_rows::<3>(l.target()).into(),
            x.fixed_rows::<3>(l.target() + 3).into(),
        )
    }

    fn base_pose_of(x: &DVector<f64>) -> Isometry3<f64> {
        let quat = Quaternion::new(x[6], x[3], x[4], x[5]);
        Isometry3::from_parts(
            Translation3::new(x[0], x[1], x[2]),
            UnitQuaternion::new_normalize(quat),
        )
    }

    /// The integrated state at a truth sample, before that sample's commands: what
    /// [`Plant::restore`] continues from bit for bit (the gravity wrenches are recomputed at
    /// each control period's start, so nothing else carries over).
    pub fn snapshot(&self) -> PlantSnapshot {
        PlantSnapshot {
            t_ns: self.t_ns,
            x: self.x.as_slice().to_vec(),
            comp: self.comp.as_slice().to_vec(),
        }
    }

    /// Continues from `s` (a snapshot of this scenario's plant); the commands of its sample
    /// must be applied next.
    pub fn restore(&mut self, s: &PlantSnapshot) -> Result<(), PlantError> {
        if s.x.len() != self.x.len()
            || s.comp.len() != self.comp.len()
            || !s.t_ns.is_multiple_of(self.control_period_ns)
        {
            return Err(PlantError::Scenario(format!(
                "a snapshot of {} states at {} ns for a plant of {} states and a {} ns period",
                s.x.len(),
                s.t_ns,
                self.x.len(),
                self.control_period_ns
            )));
        }
        self.x.copy_from_slice(&s.x);
        self.comp.copy_from_slice(&s.comp);
        self.t_ns = s.t_ns;
        self.commands = None;
        Ok(())
    }

    /// Time of the current state, ns.
    pub fn t_ns(&self) -> u64 {
        self.t_ns
    }

    /// The calibration errors of the truth robot.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The nominal (URDF) model.
    pub fn nominal_model(&self) -> &Model {
        &self.nominal
    }

    /// The truth model (with calibration errors).
    pub fn truth_model(&self) -> &Model {
        &self.truth
    }

    /// The drives.
    pub fn drives(&self) -> &Drives {
        &self.drives
    }

    /// The commands for the control period starting now (`cmd.t_ns` must be the plant's
    /// time, a truth sample time).
    pub fn apply(&mut self, cmd: DriveCommand) -> Result<(), PlantError> {
        let n = self.layout.n;
        if cmd.t_ns != self.t_ns || !self.t_ns.is_multiple_of(self.control_period_ns) {
            return Err(PlantError::Scenario(format!(
                "commands for {} ns applied at {} ns (one per truth period, at its start)",
                cmd.t_ns, self.t_ns
            )));
        }
        let lens = [
            cmd.tau_joint.len(),
            cmd.tau_ff.len(),
            cmd.q_ref.len(),
            cmd.qd_ref.len(),
            cmd.qdd_ref.len(),
        ];
        if lens.iter().any(|l| *l != n) {
            return Err(PlantError::Scenario(format!(
                "commands for {lens:?} joints, the robot has {n}"
            )));
        }
        self.commands = Some(cmd);
        Ok(())
    }

    /// Applies `cmd` and advances to the next truth sample.
    pub fn advance_with(&mut self, cmd: DriveCommand) -> Result<(), PlantError> {
        self.apply(cmd)?;
        self.advance_sample()
    }

    /// Motor torque of joint `i` at state `x`, `dt_s` into the control period.
    fn motor_torque(&self, i: usize, x: &DVector<f64>, dt_s: f64) -> f64 {
        if !self.options.control {
            return 0.0;
        }
        let l = &self.layout;
        let d = &self.drives;
        let c = self
            .commands
            .as_ref()
            .expect("commands in force (checked by step)");
        let ff = c.tau_ff[i];
        let (n, k) = (d.gear[i], d.stiffness[i]);
        let q_ref = c.q_ref[i] + c.qd_ref[i] * dt_s;
        let th_ref = n * (q_ref + ff / k);
        let thd_ref = n * c.qd_ref[i];
        ff / n
            + d.rotor_inertia[i] * n * c.qdd_ref[i]
            + d.kp[i] * (th_ref - x[l.th() + i])
            + d.kd[i] * (thd_ref - x[l.thd() + i])
    }

    /// Orbital gravity wrenches on every truth body at state `x` (into `scratch.gravity`).
    fn update_gravity(&mut self, x: &DVector<f64>) -> Result<(), PlantError> {
        let l = &self.layout;
        let s = &mut self.scratch;
        if !self.options.gravity {
            s.gravity.iter_mut().for_each(|f| *f = Force::zeros());
            return Ok(());
        }
        let pose = Plant::base_pose_of(x);
        let twist = Vector6::zeros();
        let n = l.n;
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &x.as_slice()[l.q()..l.q() + n],
            qd: &x.as_slice()[l.qd()..l.qd() + n],
        };
        s.ws.kinematics(&self.truth, &st)
            .map_err(|e| PlantError::Dynamics(e.to_string()))?;
        let (r_t, _) = Plant::target_state(x, l);
        smsnav_gnc::gravity::link_gravity_wrenches(
            &self.truth,
            &s.ws,
            &self.gravity,
            &r_t,
            &mut s.gravity,
        );
        Ok(())
    }

    /// `dx = f(x)` at `dt_s` into the control period. The orbital gravity wrenches are those of
    /// the step's start (see [`Plant::step`]).
    fn derivative(
        &mut self,
        x: &DVector<f64>,
        dt_s: f64,
        dx: &mut DVector<f64>,
    ) -> Result<(), PlantError> {
        let l = &self.layout;
        let n = l.n;
        let pose = Plant::base_pose_of(x);
        let twist = Vector6::from_column_slice(x.rows(l.tw(), 6).as_slice());
        let (r_t, v_t) = Plant::target_state(x, l);
        let q = x.rows(l.q(), n);
        let qd = x.rows(l.qd(), n);
        // State borrows slices of x
        let q_slice: &[f64] = &x.as_slice()[l.q()..l.q() + n];
        let qd_slice: &[f64] = &x.as_slice()[l.qd()..l.qd() + n];
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: q_slice,
            qd: qd_slice,
        };
        let mut tm = [0.0f64; 16];
        for (i, t) in tm.iter_mut().enumerate().take(n) {
            *t = self.motor_torque(i, x, dt_s);
        }
        let s = &mut self.scratch;
        // twists and ^iX_parent only: the derivative reads no world pose (the gravity wrenches
        // are the step's, built from a full pass in `update_gravity`)
        s.ws.kinematics_local(&self.truth, &st)
            .map_err(|e| PlantError::Dynamics(e.to_string()))?;
        match (&self.commands, self.options.control) {
            (Some(c), true) => {
                s.tau[0..3].copy_from_slice(c.torque_base_body.as_slice());
                s.tau[3..6].copy_from_slice(c.force_base_body.as_slice());
            }
            _ => s.tau[0..6].fill(0.0),
        }
        let mut motor = [0.0f64; 16];
        let mut rotor_acc = [0.0f64; 16];
        let mut stator_power = 0.0;
        s.fext.copy_from_slice(&s.gravity);
        for i in 0..n {
            let d = &self.drives;
            let gear = d.gear[i];
            let spring = d.stiffness[i] * (x[l.th() + i] / gear - q[i])
                + d.damping[i] * (x[l.thd() + i] / gear - qd[i]);
            s.tau[6 + i] = spring;
            motor[i] = spring;
        }
        for i in 0..n {
            // the rotor spins on its stator (the parent link): J_m θ̈ = τ_m − τ_s/N, and the
            // stator feels the reaction −(J_m θ̈ a + J_m θ̇ ω_p × a) (axis a, parent rate ω_p)
            let jm = self.drives.rotor_inertia[i];
            let thdd = (tm[i] - motor[i] / self.drives.gear[i]) / jm;
            rotor_acc[i] = thdd;
            let (p, axis_p) = self.stators[i];
            let wp = s.ws.body_twist(p);
            let wp = Vector3::new(wp[0], wp[1], wp[2]);
            let reaction = -(axis_p * (jm * thdd) + wp.cross(&axis_p) * (jm * x[l.thd() + i]));
            stator_power += jm * thdd * axis_p.dot(&wp);
            s.fext[p][0] += reaction.x;
            s.fext[p][1] += reaction.y;
            s.fext[p][2] += reaction.z;
        }
        let mut a0 = Vector6::zeros();
        s.ws.aba_after_kinematics(&self.truth, &s.tau, &s.fext, &mut a0, &mut s.qdd)
            .map_err(|e| PlantError::Dynamics(e.to_string()))?;
        let w = Vector3::new(twist[0], twist[1], twist[2]);
        let v = Vector3::new(twist[3], twist[4], twist[5]);
        let quat = Quaternion::new(x[6], x[3], x[4], x[5]);
        let qdot = quat * Quaternion::from_imag(w) * 0.5;
        dx.rows_mut(0, 3).copy_from(&(pose.rotation * v));
        dx.rows_mut(3, 4).copy_from(&qdot.coords);
        dx.rows_mut(l.q(), n).copy_from(&qd);
        dx.rows_mut(l.th(), n).copy_from(&x.rows(l.thd(), n));
        dx.rows_mut(l.tw(), 6).copy_from(&a0);
        for i in 0..n {
            dx[l.qd() + i] = s.qdd[i];
        }
        dx.rows_mut(l.thd(), n).copy_from_slice(&rotor_acc[..n]);
        dx.rows_mut(l.target(), 3).copy_from(&v_t);
        dx.rows_mut(l.target() + 3, 3)
            .copy_from(&self.gravity.accel(&r_t));
        dx[l.work()] = stator_power;
        Ok(())
    }

    /// Advances by one integration step under the commands in force (applied with
    /// [`Plant::apply`] at each control period's start).
    ///
    /// The orbital gravity wrenches are evaluated once per truth sample (at the control update)
    /// and held over its integration steps: over 10 ms a link's differential-gravity force
    /// (≈ 6e-4 N for 25 kg at 20 m) changes by ≈ 1e-7 N from the orbit and < 3e-8 N from the
    /// link's own motion, far below anything observable, for a cost of a full kinematics pass.
    pub fn step(&mut self) -> Result<(), PlantError> {
        let dt = self.step_ns as f64 * 1e-9;
        let cmd_t = match &self.commands {
            _ if !self.options.control => self.t_ns - self.t_ns % self.control_period_ns,
            Some(c) if self.t_ns - c.t_ns < self.control_period_ns => c.t_ns,
            _ => {
                return Err(PlantError::Scenario(format!(
                    "no commands for the control period at {} ns",
                    self.t_ns
                )));
            }
        };
        let t0 = (self.t_ns - cmd_t) as f64 * 1e-9;
        let x0 = std::mem::replace(&mut self.scratch.x0, DVector::zeros(0));
        let mut x0 = x0;
        x0.copy_from(&self.x);
        if self.t_ns == cmd_t {
            self.update_gravity(&x0)?;
        }
        let mut k = std::mem::take(&mut self.scratch.k);
        let mut tmp = std::mem::replace(&mut self.scratch.tmp, DVector::zeros(0));
        self.derivative(&x0, t0, &mut k[0])?;
        tmp.copy_from(&x0);
        tmp.axpy(dt / 2.0, &k[0], 1.0);
        self.derivative(&tmp, t0 + dt / 2.0, &mut k[1])?;
        tmp.copy_from(&x0);
        tmp.axpy(dt / 2.0, &k[1], 1.0);
        self.derivative(&tmp, t0 + dt / 2.0, &mut k[2])?;
        tmp.copy_from(&x0);
        tmp.axpy(dt, &k[2], 1.0);
        self.derivative(&tmp, t0 + dt, &mut k[3])?;
        // Kahan-compensated x += dt/6 (k1 + 2k2 + 2k3 + k4)
        let [k1, k2, k3, k4] = &k;
        for (i, (x, c)) in self.x.iter_mut().zip(self.comp.iter_mut()).enumerate() {
            let inc = dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            let y = inc - *c;
            let t = *x + y;
            *c = (t - *x) - y;
            *x = t;
        }
        let norm = self.x.rows(3, 4).norm();
        self.x.rows_mut(3, 4).unscale_mut(norm);
        self.comp.rows_mut(3, 4).fill(0.0);
        self.scratch.k = k;
        self.scratch.tmp = tmp;
        self.scratch.x0 = x0;
        self.t_ns += self.step_ns;
        Ok(())
    }

    /// Advances to the next truth sample time.
    pub fn advance_sample(&mut self) -> Result<(), PlantError> {
        let target = (self.t_ns / self.control_period_ns + 1) * self.control_period_ns;
        while self.t_ns < target {
            self.step()?;
        }
        Ok(())
    }

    fn base_out(&self, frame: &LvlhFrame) -> BodyMotion {
        let pose = Plant::base_pose_of(&self.x);
        let tw = self.x.rows(self.layout.tw(), 6);
        let (w_b, v_b) = (
            Vector3::new(tw[0], tw[1], tw[2]),
            Vector3::new(tw[3], tw[4], tw[5]),
        );
        let c = frame.inertial_from_lvlh;
        let r_lvlh = c.inverse() * pose.translation.vector;
        BodyMotion {
            r_lvlh,
            v_lvlh: c.inverse() * (pose.rotation * v_b) - frame.omega_lvlh.cross(&r_lvlh),
            q_lvlh_from_body: UnitQuaternion::from_rotation_matrix(&c.inverse()) * pose.rotation,
            omega_body: w_b - pose.rotation.inverse() * (c * frame.omega_lvlh),
        }
    }

    /// The truth now, in LVLH.
    pub fn output(&mut self) -> TruthOut {
        let l = &self.layout;
        let n = l.n;
        let (r_t, v_t) = Plant::target_state(&self.x, l);
        let frame = self.frame_at(&r_t, &v_t);
        let c = frame.inertial_from_lvlh;
        let c_inv = c.inverse();
        let c_inv_q = UnitQuaternion::from_rotation_matrix(&c_inv);
        let base = self.base_out(&frame);
        let pose = Plant::base_pose_of(&self.x);
        let twist = Vector6::from_column_slice(self.x.rows(l.tw(), 6).as_slice());
        let q: Vec<f64> = self.x.rows(l.q(), n).iter().copied().collect();
        let qd: Vec<f64> = self.x.rows(l.qd(), n).iter().copied().collect();
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &q,
            qd: &qd,
        };
        let ws = &mut self.scratch.ws;
        ws.kinematics(&self.truth, &st)
            .expect("state lengths match the model (invariant)");
        let (tb, tf) = self.tool;
        let tool_pose = ws.world_from_body(tb) * tf;
        let mut j = Matrix6xX::zeros(self.truth.nv());
        ws.point_jacobian(&self.truth, tb, &tf.translation.vector, &mut j);
        let u = DVector::from_iterator(
            self.truth.nv(),
            twist.iter().copied().chain(qd.iter().copied()),
        );
        let vel = &j * u;
        let (w_world, v_world) = (
            Vector3::new(vel[0], vel[1], vel[2]),
            Vector3::new(vel[3], vel[4], vel[5]),
        );
        let r_ee = c_inv * tool_pose.translation.vector;
        let ee = BodyMotion {
            r_lvlh: r_ee,
            v_lvlh: c_inv * v_world - frame.omega_lvlh.cross(&r_ee),
            q_lvlh_from_body: c_inv_q * tool_pose.rotation,
            omega_body: tool_pose.rotation.inverse() * (w_world - c * frame.omega_lvlh),
        };
        let cams = self.cam_frames.map(|(b, f)| {
            let p = ws.world_from_body(b) * f;
            Isometry3::from_parts(
                Translation3::from(c_inv * p.translation.vector),
                c_inv_q * p.rotation,
            )
        });
        let t_s = self.t_ns as f64 * 1e-9;
        TruthOut {
            t_ns: self.t_ns,
            base,
            ee,
            cameras: cams,
            q_link: q
                .iter()
                .zip(&self.calibration.zero_offsets_rad)
                .map(|(a, b)| a + b)
                .collect(),
            qd_link: qd,
            q_motor: self.x.rows(l.th(), n).iter().copied().collect(),
            qd_motor: self.x.rows(l.thd(), n).iter().copied().collect(),
            q_lvlh_from_target: self.env.target.q_lvlh_from_target(t_s),
            omega_target_body: self.env.target.omega_body_rad_s(t_s),
            sun_dir_lvlh: smsnav_orbit::sun_dir_lvlh(&self.env.sun, &frame),
            in_shadow: self.env.sun.in_shadow(&r_t),
        }
    }

    /// Linear and angular momentum (about the origin) of the chaser, rotors' spin included, in the
    /// target-centred inertial frame; its mechanical energy (links, rotors' spin relative to their
    /// stators, springs); and `W`, the work the rotating stators exchanged with the rotors since
    /// the start. The reduced rotor model (rotor kinetic energy from its own spin only, the
    /// standard flexible-joint assumption) conserves `E + W`, not `E` alone. For bookkeeping
    /// tests with gravity and control off.
    pub fn momentum_and_energy(&mut self) -> (Vector3<f64>, Vector3<f64>, f64, f64) {
        let l = &self.layout;
        let n = l.n;
        let pose = Plant::base_pose_of(&self.x);
        let twist = Vector6::from_column_slice(self.x.rows(l.tw(), 6).as_slice());
        let q: Vec<f64> = self.x.rows(l.q(), n).iter().copied().collect();
        let qd: Vec<f64> = self.x.rows(l.qd(), n).iter().copied().collect();
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &q,
            qd: &qd,
        };
        let ws = &mut self.scratch.ws;
        ws.kinematics(&self.truth, &st).expect("invariant");
        let (p, mut h) = ws.momentum(&self.truth);
        let mut e = ws.kinetic_energy(&self.truth);
        for (i, qi) in q.iter().enumerate() {
            let d = &self.drives;
            let thd = self.x[l.thd() + i];
            e += 0.5 * d.rotor_inertia[i] * thd * thd;
            let defl = self.x[l.th() + i] / d.gear[i] - qi;
            e += 0.5 * d.stiffness[i] * defl * defl;
            // rotor spin angular momentum J_m θ̇ a (world axes); a pure couple, origin-free
            let (p_idx, axis_p) = self.stators[i];
            let axis_w = ws.world_from_body(p_idx).rotation * axis_p;
            h += axis_w * (d.rotor_inertia[i] * thd);
        }
        (p, h, e, self.x[l.work()])
    }

    /// The target-centred inertial state vector `[p, quat, q, θ, twist, q̇, θ̇, r_t, v_t]`.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// Sets the joint and motor rates (rad/s), e.g. to start a free-motion test.
    pub fn set_rates(&mut self, qd: &[f64], thd: &[f64]) {
        let l = &self.layout;
        self.x.rows_mut(l.qd(), l.n).copy_from_slice(qd);
        self.x.rows_mut(l.thd(), l.n).copy_from_slice(thd);
    }
}
