//! The filter's process model, the paper's eq. (3), and the navigation model it lives in.
//!
//! Per sigma point, with the base state `(q0, r0, ω0, v0)` relative to LVLH, the encoder joints
//! `q, q̇` and the commands `τ = [n_b; f_b; τ_m]` (base wrench in base body axes):
//!
//! 1. the base's inertial twist in body axes `ω_b = ω0 + R0ᵀ ω_L`, `v_b = R0ᵀ (v0 + ω_L × r0)`,
//!    and the base pose in the target-centred frame with inertial axes (`C r0`, `C R0`);
//! 2. the per-link orbital gravity of the filter's own model (the scenario's gravity field,
//!    differential gravity + gravity-gradient torque, as the truth but on the **nominal rigid**
//!    robot: no calibration errors, no joint flexibility); the drives' rotors enter as the
//!    armature `J_m N²` of each joint (the published joint torques `N τ_m` drive rotor and link
//!    together; without it the wrist, whose rotor reflects 0.4 kg·m² against a 0.03 kg·m² link,
//!    accelerated 0.2 rad/s² too fast in the filter);
//! 3. forward dynamics (ABA) → `θ̈0 = [ω̇_b; v̇_b]` and `θ̈m`;
//! 4. the EE's inertial acceleration `J0 θ̈0 + J̇0 θ̇0 + Jm θ̈m + J̇m θ̇m` (`point_jacobian`,
//!    `point_bias_acceleration`);
//! 5. both bodies' accelerations relative to LVLH: `ω̇ = Rᵀ α + ω × (Rᵀ ω_L) − Rᵀ ω̇_L` and
//!    `v̇ = a − 2 ω_L × v − ω̇_L × r − ω_L × (ω_L × r)`, each with the body's **own** state (the EE
//!    states are filter states in their own right: only their accelerations come from the arm).
//!
//! What the accelerations depend on: the base attitude (through `R0ᵀ ω_L` and the gravity
//! directions) and rate, the joints and the commands; the base position only through the
//! differential gravity, which shifts every point's acceleration by the tidal term `Γ δr0`
//! (Galilean invariance removes the base velocity; the EE states do not enter at all). The
//! USQUE propagation uses this to run the forward dynamics for 13 of its 49 sigma points.

use crate::NavError;
use crate::frames::{FrameAt, OrbitTable};
use crate::inputs::CommandSample;
use crate::state::{BodyMotion, NavState};
use nalgebra::{Isometry3, Matrix6xX, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};
use smsnav_config::{ProcessModel, Scenario};
use smsnav_multibody::{BaseKind, Force, Model, State, Workspace};
use smsnav_sensors::Intrinsics;

/// Inertial accelerations relative to the target (target-centred frame), LVLH axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accels {
    /// Base angular acceleration, rad/s².
    pub alpha_base: Vector3<f64>,
    /// Base origin acceleration, m/s².
    pub a_base: Vector3<f64>,
    /// EE angular acceleration, rad/s².
    pub alpha_ee: Vector3<f64>,
    /// EE (tool point) acceleration, m/s².
    pub a_ee: Vector3<f64>,
}

impl Accels {
    /// The same accelerations with every point shifted by `da` (a uniform field).
    pub fn shifted(&self, da: &Vector3<f64>) -> Accels {
        Accels {
            a_base: self.a_base + da,
            a_ee: self.a_ee + da,
            ..*self
        }
    }
}

/// Time derivative of one body's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDot {
    /// `q̇`.
    pub q: Quaternion<f64>,
    /// `ṙ`, m/s.
    pub r: Vector3<f64>,
    /// `ω̇`, rad/s².
    pub w: Vector3<f64>,
    /// `v̇`, m/s².
    pub v: Vector3<f64>,
}

/// Derivative of both bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavDot {
    /// Base.
    pub base: BodyDot,
    /// EE.
    pub ee: BodyDot,
}

/// The kinematics of one body relative to LVLH driven by its inertial accelerations.
pub fn body_derivative(
    b: &BodyMotion,
    alpha_lvlh: &Vector3<f64>,
    a_lvlh: &Vector3<f64>,
    at: &FrameAt,
) -> BodyDot {
    let (wl, wld) = (&at.frame.omega_lvlh, &at.frame.omega_dot_lvlh);
    let rt = b.q_lvlh_from_body.inverse();
    let wl_b = rt * wl;
    BodyDot {
        q: b.q_lvlh_from_body.into_inner() * Quaternion::from_imag(b.omega_body) * 0.5,
        r: b.v_lvlh,
        w: rt * alpha_lvlh + b.omega_body.cross(&wl_b) - rt * wld,
        v: a_lvlh
            - wl.cross(&b.v_lvlh) * 2.0
            - wld.cross(&b.r_lvlh)
            - wl.cross(&wl.cross(&b.r_lvlh)),
    }
}

/// Both bodies' derivative for given accelerations.
pub fn nav_derivative(x: &NavState, acc: &Accels, at: &FrameAt) -> NavDot {
    NavDot {
        base: body_derivative(&x.base, &acc.alpha_base, &acc.a_base, at),
        ee: body_derivative(&x.ee, &acc.alpha_ee, &acc.a_ee, at),
    }
}

/// `x + dt·ẋ` (quaternions renormalized).
pub fn nav_step(x: &NavState, d: &NavDot, dt: f64) -> NavState {
    let body = |b: &BodyMotion, d: &BodyDot| BodyMotion {
        q_lvlh_from_body: UnitQuaternion::new_normalize(b.q_lvlh_from_body.into_inner() + d.q * dt),
        r_lvlh: b.r_lvlh + d.r * dt,
        omega_body: b.omega_body + d.w * dt,
        v_lvlh: b.v_lvlh + d.v * dt,
    };
    NavState {
        base: body(&x.base, &d.base),
        ee: body(&x.ee, &d.ee),
    }
}

/// Weights of the RK4 stages for the state at `θ h` into a step of length `h` (`θ` in
/// `(0, 1]`): the classical `[1, 2, 2, 1] / 6` at `θ = 1`, and inside the step the continuous
/// extension of order 3 (Hairer, Nørsett & Wanner, *Solving ODEs I*, II.6):
/// `b1 = θ − 3θ²/2 + 2θ³/3`, `b2 = b3 = θ² − 2θ³/3`, `b4 = −θ²/2 + 2θ³/3`. It reuses the step's
/// stages, so an output inside a step costs no dynamics evaluation.
pub fn rk4_weights(theta: f64) -> [f64; 4] {
    if theta == 1.0 {
        return [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
    }
    let (t2, t3) = (theta * theta, theta * theta * theta);
    let mid = t2 - 2.0 * t3 / 3.0;
    [
        theta - 1.5 * t2 + 2.0 * t3 / 3.0,
        mid,
        mid,
        -0.5 * t2 + 2.0 * t3 / 3.0,
    ]
}

/// `x + dt Σ bᵢ kᵢ` with the stages `k` of an RK4 step from `x` and weights `b`
/// ([`rk4_weights`]: `θ = 1` for the step itself).
pub fn nav_rk4_combine(x: &NavState, k: &[NavDot; 4], b: [f64; 4], dt: f64) -> NavState {
    let comb = |f: &dyn Fn(&NavDot) -> BodyDot| {
        let s: [BodyDot; 4] = std::array::from_fn(|i| f(&k[i]));
        BodyDot {
            q: s[0].q * b[0] + s[1].q * b[1] + s[2].q * b[2] + s[3].q * b[3],
            r: s[0].r * b[0] + s[1].r * b[1] + s[2].r * b[2] + s[3].r * b[3],
            w: s[0].w * b[0] + s[1].w * b[1] + s[2].w * b[2] + s[3].w * b[3],
            v: s[0].v * b[0] + s[1].v * b[1] + s[2].v * b[2] + s[3].v * b[3],
        }
    };
    let d = NavDot {
        base: comb(&|k| k.base),
        ee: comb(&|k| k.ee),
    };
    nav_step(x, &d, dt)
}

/// Scratch buffers of the dynamics (one per thread of work; no allocation per call).
pub struct DynWorkspace {
    ws: Workspace,
    jac: Matrix6xX<f64>,
    fext: Vec<Force>,
    tau: Vec<f64>,
    qdd: Vec<f64>,
    u_dot: Vec<f64>,
}

impl DynWorkspace {
    /// The joint accelerations of the last [`NavModel::accelerations`], rad/s².
    pub fn joint_accelerations(&self) -> &[f64] {
        &self.qdd
    }
}

/// A drive's rotor as the base's reaction sees it: it spins on its stator (the joint's parent
/// body) about the joint axis, at N times the joint's rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// The stator's body.
    pub stator: usize,
    /// The spin axis, stator axes.
    pub axis: Vector3<f64>,
    /// The rotor's spin momentum per rad/s of its joint, J_m N, kg·m² (nominal design data).
    pub momentum_per_joint_rate: f64,
}

/// Everything the filter knows: the nominal robot, the cameras, the target, the orbit.
#[derive(Clone)]
pub struct NavModel {
    /// The nominal (URDF) robot, floating base, no gravity of its own.
    pub robot: Model,
    /// The EE (tool) frame: body and `body_from_tool`.
    pub tool: (usize, Isometry3<f64>),
    /// Camera mounts: `base_from_cam` (base camera), `tool_from_cam` (EE camera).
    pub cam_mounts: [Isometry3<f64>; 2],
    /// Nominal intrinsics of both cameras.
    pub intrinsics: [Intrinsics; 2],
    /// Assumed pixel noise, 1σ, px (per camera).
    pub pixel_sigma_px: [f64; 2],
    /// Target attitude history and markers.
    pub target: smsnav_orbit::TargetAttitude,
    /// Marker positions by id, target body frame, m (`None`: no such marker).
    pub markers: Vec<Option<Vector3<f64>>>,
    /// The target's orbit.
    pub orbit: OrbitTable,
    /// Which process model.
    pub process: ProcessModel,
    /// One encoder count at the link, rad, per joint (nominal gear and encoder resolution).
    pub encoder_count_rad: Vec<f64>,
    /// Variance of one angle reading at the link, rad², per joint: the quantization's
    /// count²/12 and the encoders' noise.
    pub encoder_angle_var_rad2: Vec<f64>,
    /// The drives' rotors, per joint (in the base's reaction to the arm's motion).
    pub rotors: Vec<Rotor>,
    /// The joints' nominal compliance 1/K, rad/(N·m) (the drives' datasheet stiffness).
    pub joint_compliance_rad_per_nm: Vec<f64>,
}

impl NavModel {
    /// The model of `scenario` with the orbit tabulated every `grid_ns` over the run (plus one
    /// camera period of margin for propagated outputs).
    pub fn new(scenario: &Scenario, grid_ns: u64) -> Result<NavModel, NavError> {
        let f = &scenario.file;
        let mut robot = Model::from_urdf_file(&scenario.urdf_path, BaseKind::Floating)
            .map_err(|e| NavError::Model(e.to_string()))?;
        // the drives' rotors, reflected through their gears (J_m N²): nominal design data. The
        // published joint torques are the motors' N τ_m, which drive rotor and link together
        let j = &f.joints;
        if j.gear_ratio.len() != robot.n_joints() || j.motor_inertia_kgm2.len() != robot.n_joints()
        {
            return Err(NavError::Model(
                "one gear ratio and rotor inertia per joint".into(),
            ));
        }
        robot.armature = j
            .gear_ratio
            .iter()
            .zip(&j.motor_inertia_kgm2)
            .map(|(n, jm)| jm * n * n)
            .collect();
        let frame = |name: &str| -> Result<(usize, Isometry3<f64>), NavError> {
            let k = robot
                .frame_index(name)
                .ok_or_else(|| NavError::Model(format!("no frame {name:?} in the URDF")))?;
            Ok((robot.frames[k].body, robot.frames[k].body_from_frame))
        };
        let tool = frame(&f.chaser.ee_link)?;
        let base_cam = frame(&f.chaser.base_camera_link)?;
        let ee_cam = frame(&f.chaser.ee_camera_link)?;
        if base_cam.0 != 0 || ee_cam.0 != tool.0 {
            return Err(NavError::Model(
                "the base camera must sit on the base and the EE camera on the tool's link".into(),
            ));
        }
        let cams = [&f.sensors.cameras.base, &f.sensors.cameras.ee];
        let max_id = f.target.markers.iter().map(|m| m.id).max().unwrap_or(0) as usize;
        let mut markers = vec![None; max_id + 1];
        for m in &f.target.markers {
            markers[m.id as usize] = Some(Vector3::from(m.position_body_m));
        }
        let horizon =
            scenario.duration_ns + scenario.camera_period_ns[0].max(scenario.camera_period_ns[1]);
        Ok(NavModel {
            tool,
            cam_mounts: [base_cam.1, tool.1.inverse() * ee_cam.1],
            intrinsics: cams.map(Intrinsics::from_config),
            pixel_sigma_px: cams.map(|c| c.pixel_sigma_px),
            target: smsnav_orbit::TargetAttitude::from_config(&f.target),
            markers,
            orbit: OrbitTable::new(scenario, grid_ns, horizon)?,
            process: f.filter.process_model,
            encoder_count_rad: j
                .gear_ratio
                .iter()
                .map(|n| std::f64::consts::TAU / (f.sensors.encoders.counts_per_rev as f64 * n))
                .collect(),
            encoder_angle_var_rad2: j
                .gear_ratio
                .iter()
                .map(|n| {
                    let count =
                        std::f64::consts::TAU / (f.sensors.encoders.counts_per_rev as f64 * n);
                    count * count * (1.0 / 12.0 + f.sensors.encoders.noise_sigma_counts.powi(2))
                })
                .collect(),
            joint_compliance_rad_per_nm: j.stiffness_nm_rad.iter().map(|k| 1.0 / k).collect(),
            rotors: robot
                .joint_axes_in_parents()
                .into_iter()
                .zip(j.gear_ratio.iter().zip(&j.motor_inertia_kgm2))
                .map(|((stator, axis), (n, jm))| Rotor {
                    stator,
                    axis,
                    momentum_per_joint_rate: jm * n,
                })
                .collect(),
            robot,
        })
    }

    /// This model with the arm's joint calibration offsets applied to its robot (see
    /// `multibody::Model::with_joint_offsets`): the truth's robot given its calibration, or a
    /// model moved along a calibration parameter.
    pub fn calibrated(
        &self,
        zero_offsets_rad: &[f64],
        origin_offsets_m: &[Vector3<f64>],
    ) -> NavModel {
        let mut m = self.clone();
        m.robot = self
            .robot
            .with_joint_offsets(zero_offsets_rad, origin_offsets_m);
        m
    }

    /// Scratch buffers for this model.
    pub fn workspace(&self) -> DynWorkspace {
        let nb = self.robot.bodies.len();
        DynWorkspace {
            ws: Workspace::new(&self.robot),
            jac: Matrix6xX::zeros(self.robot.nv()),
            fext: vec![Force::zeros(); nb],
            tau: vec![0.0; self.robot.nv()],
            qdd: vec![0.0; self.robot.n_joints()],
            u_dot: vec![0.0; self.robot.nv()],
        }
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.robot.n_joints()
    }

    /// Inertial accelerations of base and EE for the base state `base`, joints `q, qd` and
    /// command `cmd` at the grid point `at` (eq. 3; steps 1–4 of the module docs).
    pub fn accelerations(
        &self,
        dw: &mut DynWorkspace,
        at: &FrameAt,
        base: &BodyMotion,
        q: &[f64],
        qd: &[f64],
        cmd: &CommandSample,
    ) -> Result<Accels, NavError> {
        let n = self.n_joints();
        let c = at.frame.inertial_from_lvlh;
        let (pose, twist, w_b, v_b) = base_inertial(at, base);
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &q[..n],
            qd: &qd[..n],
        };
        self.kinematics_and_gravity(&self.robot, dw, &st, at)?;
        dw.tau[0..3].copy_from_slice(&cmd.torque_body);
        dw.tau[3..6].copy_from_slice(&cmd.force_body);
        dw.tau[6..6 + n].copy_from_slice(&cmd.tau[..n]);
        let mut a0 = Vector6::zeros();
        dw.ws
            .aba_after_kinematics(&self.robot, &dw.tau, &dw.fext, &mut a0, &mut dw.qdd)
            .map_err(dyn_err)?;
        let (body, p_tool) = (self.tool.0, self.tool.1.translation.vector);
        dw.ws
            .point_jacobian(&self.robot, body, &p_tool, &mut dw.jac);
        let bias = dw.ws.point_bias_acceleration(&self.robot, body, &p_tool);
        dw.u_dot[..6].copy_from_slice(a0.as_slice());
        dw.u_dot[6..6 + n].copy_from_slice(&dw.qdd);
        let mut ee = bias;
        for (k, ud) in dw.u_dot.iter().enumerate() {
            ee += dw.jac.column(k) * *ud;
        }
        let ct = c.transpose();
        let alpha_b = Vector3::new(a0[0], a0[1], a0[2]);
        let a_b = Vector3::new(a0[3], a0[4], a0[5]) + w_b.cross(&v_b);
        Ok(Accels {
            alpha_base: base.q_lvlh_from_body * alpha_b,
            a_base: base.q_lvlh_from_body * a_b,
            alpha_ee: ct * Vector3::new(ee[0], ee[1], ee[2]),
            a_ee: ct * Vector3::new(ee[3], ee[4], ee[5]),
        })
    }
}

impl NavModel {
    /// The base's inertial accelerations (LVLH axes; the EE's left zero) for the base state
    /// `base` with the joints' motion `q, qd, qdd` **measured** rather than computed from the
    /// commanded joint torques: the flying base's inverse dynamics
    /// (`Workspace::rnea_free_base`) under the commanded base wrench and the per-link orbital
    /// gravity. What the drives actually applied (the position loops' torques, which the
    /// commands do not carry) is in the arm's motion, so it is in the base's reaction. Measured,
    /// not used by the filter: with the joints' accelerations fitted to the encoders
    /// (`Inputs::joint_accel_fit`, 3 % RMS error on the default run) the base's 10–30 s
    /// mismatch is 4–17× the commands' (runner test `process_model`).
    #[allow(clippy::too_many_arguments)]
    pub fn base_accelerations_measured(
        &self,
        dw: &mut DynWorkspace,
        at: &FrameAt,
        base: &BodyMotion,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        cmd: &CommandSample,
    ) -> Result<Accels, NavError> {
        self.base_reaction(&self.robot, dw, at, base, q, qd, qdd, cmd)
    }

    /// The base's accelerations of the calibrated robot `robot` (this model's with joint
    /// offsets, `NavModel::calibrated`) when its joints move as the nominal robot's forward
    /// dynamics say they do under the commands, with the reaction of the robot as it is.
    /// Measured, not used by the filter: the forward dynamics run at the read joint angles,
    /// not at the plan's the feed-forward was made for, and the joint accelerations they give
    /// drift from the drives' reference; integrated into the base's rate against read joint
    /// rates, that drift is a momentum the system does not have (on the tuning scenario 2.0e-6
    /// rad/s per axis after 60 s, against 0.92e-6 for
    /// [`NavModel::base_accelerations_referenced`]; runner test `process_model`).
    #[allow(clippy::too_many_arguments)]
    pub fn base_accelerations_calibrated(
        &self,
        robot: &Model,
        dw: &mut DynWorkspace,
        at: &FrameAt,
        base: &BodyMotion,
        q: &[f64],
        qd: &[f64],
        cmd: &CommandSample,
    ) -> Result<Accels, NavError> {
        self.accelerations(dw, at, base, q, qd, cmd)?;
        let n = self.n_joints();
        let mut qdd = [0.0; 16];
        qdd[..n].copy_from_slice(&dw.qdd[..n]);
        self.base_reaction(robot, dw, at, base, q, qd, &qdd[..n], cmd)
    }

    /// The base's accelerations of the calibrated robot `robot` (this model's with joint
    /// offsets, `NavModel::calibrated`; the EE's left zero) when its joints move as the drives'
    /// reference in `cmd` says at `t_ns` (its rate ramped with its acceleration,
    /// `CommandSample::reference_motion_at`), at the read angles `q`: the drives' position
    /// loops hold the joints to that reference, whatever torque it takes on the robot as it is,
    /// and the base reacts to that motion (flying-base inverse dynamics under the commanded
    /// base wrench and the per-link orbital gravity). The rate and the acceleration are the
    /// reference's own pair, so the base's integrated reaction keeps the momentum the joints'
    /// motion has (the encoders' 10 ms differences are quantization-limited at 1e-4 rad/s and
    /// carry the joints' deflection). The calibrated filter runs it with the centre's
    /// calibration and moves every other sigma point by the first-order change of its own
    /// (`∂a/∂c`): with the centre's for all, the base's motion moved with each update of the
    /// calibration without the covariance knowing (tried: inconsistent below the scenario's
    /// PSDs).
    #[allow(clippy::too_many_arguments)]
    pub fn base_accelerations_referenced(
        &self,
        robot: &Model,
        dw: &mut DynWorkspace,
        at: &FrameAt,
        base: &BodyMotion,
        q: &[f64],
        cmd: &CommandSample,
        t_ns: u64,
    ) -> Result<Accels, NavError> {
        let n = self.n_joints();
        let (mut qd, mut qdd) = ([0.0; 16], [0.0; 16]);
        cmd.reference_motion_at(t_ns, &mut qd[..n], &mut qdd[..n]);
        self.base_reaction(robot, dw, at, base, q, &qd[..n], &qdd[..n], cmd)
    }

    /// The flying base's inverse dynamics of `robot` for the joints' motion `q, qd, qdd`.
    #[allow(clippy::too_many_arguments)]
    fn base_reaction(
        &self,
        robot: &Model,
        dw: &mut DynWorkspace,
        at: &FrameAt,
        base: &BodyMotion,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        cmd: &CommandSample,
    ) -> Result<Accels, NavError> {
        let n = self.n_joints();
        let (pose, twist, w_b, v_b) = base_inertial(at, base);
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &q[..n],
            qd: &qd[..n],
        };
        self.kinematics_and_gravity(robot, dw, &st, at)?;
        // each rotor spins on its stator at N q̇ (the deflection's share neglected): the stator
        // feels −(J_m N q̈ a + ω_p × J_m N q̇ a), as in the truth (plant `derivative`)
        for (i, r) in self.rotors.iter().enumerate() {
            let wp = dw.ws.body_twist(r.stator);
            let wp = Vector3::new(wp[0], wp[1], wp[2]);
            let h = r.momentum_per_joint_rate;
            let reaction = -(r.axis * (h * qdd[i]) + wp.cross(&r.axis) * (h * qd[i]));
            for k in 0..3 {
                dw.fext[r.stator][k] += reaction[k];
            }
        }
        let t = &cmd.torque_body;
        let f = &cmd.force_body;
        let wrench = Vector6::new(t[0], t[1], t[2], f[0], f[1], f[2]);
        let a0 = dw
            .ws
            .rnea_free_base(robot, &st, &wrench, &qdd[..n], &dw.fext, &mut dw.tau)
            .map_err(dyn_err)?;
        let alpha_b = Vector3::new(a0[0], a0[1], a0[2]);
        let a_b = Vector3::new(a0[3], a0[4], a0[5]) + w_b.cross(&v_b);
        Ok(Accels {
            alpha_base: base.q_lvlh_from_body * alpha_b,
            a_base: base.q_lvlh_from_body * a_b,
            alpha_ee: Vector3::zeros(),
            a_ee: Vector3::zeros(),
        })
    }
}

impl NavModel {
    /// Kinematics of `robot` at `st` and its per-link orbital gravity wrenches (the scenario's
    /// field, this model's orbit) into `dw`.
    fn kinematics_and_gravity(
        &self,
        robot: &Model,
        dw: &mut DynWorkspace,
        st: &State,
        at: &FrameAt,
    ) -> Result<(), NavError> {
        dw.ws.kinematics(robot, st).map_err(dyn_err)?;
        smsnav_gnc::gravity::link_gravity_wrenches(
            robot,
            &dw.ws,
            self.orbit.gravity(),
            &at.r_target,
            &mut dw.fext,
        );
        Ok(())
    }
}

fn dyn_err(e: smsnav_multibody::DynamicsError) -> NavError {
    NavError::Dynamics(e.to_string())
}

/// The base's pose and twist in the target-centred frame with inertial axes (the multibody
/// state: body-axis inertial twist `ω_b = ω0 + R0ᵀ ω_L`, `v_b = R0ᵀ (v0 + ω_L × r0)`), with
/// `ω_b` and `v_b`.
fn base_inertial(
    at: &FrameAt,
    base: &BodyMotion,
) -> (Isometry3<f64>, Vector6<f64>, Vector3<f64>, Vector3<f64>) {
    let c = at.frame.inertial_from_lvlh;
    let c_q = UnitQuaternion::from_rotation_matrix(&c);
    let wl = at.frame.omega_lvlh;
    let w_b = base.omega_body + base.q_lvlh_from_body.inverse() * wl;
    let v_b = base.q_lvlh_from_body.inverse() * (base.v_lvlh + wl.cross(&base.r_lvlh));
    let pose = Isometry3::from_parts(
        Translation3::from(c * base.r_lvlh),
        c_q * base.q_lvlh_from_body,
    );
    let twist = Vector6::new(w_b.x, w_b.y, w_b.z, v_b.x, v_b.y, v_b.z);
    (pose, twist, w_b, v_b)
}

/// The constant-velocity baseline: rates and velocities constant relative to LVLH (no arm
/// dynamics, no orbital terms), each body on its own.
pub fn cv_derivative(x: &NavState) -> NavDot {
    let body = |b: &BodyMotion| BodyDot {
        q: b.q_lvlh_from_body.into_inner() * Quaternion::from_imag(b.omega_body) * 0.5,
        r: b.v_lvlh,
        w: Vector3::zeros(),
        v: Vector3::zeros(),
    };
    NavDot {
        base: body(&x.base),
        ee: body(&x.ee),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use smsnav_orbit::LvlhFrame;

    /// Setup: both bodies tumbling at 0.1–0.2 rad/s and drifting in a rotating LVLH frame under
    /// constant inertial accelerations; one 1 s RK4 step. Expected: the continuous extension at
    /// θ = ¼, ½, ¾ of the step (the step's own stages, no new evaluation) matches a 1 ms RK4
    /// reference to ≈ 2e-6 (rad, m, rad/s, m/s: an order-3 error at rates 10× the scenario's)
    /// while interpolating the step's start and end linearly misses by over 100× more; at θ = 1 the weights are the classical ones.
    #[test]
    fn rk4_continuous_extension_matches_a_fine_integration_inside_the_step() {
        let at = FrameAt {
            frame: LvlhFrame {
                inertial_from_lvlh: Rotation3::identity(),
                omega_lvlh: Vector3::new(0.0, -1.1e-3, 2e-5),
                omega_dot_lvlh: Vector3::new(0.0, 1e-7, 0.0),
            },
            r_target: Vector3::new(7.0e6, 0.0, 0.0),
        };
        let body = |w: [f64; 3], r: f64| BodyMotion {
            q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
            r_lvlh: Vector3::new(r, -2.0, 0.5),
            omega_body: Vector3::from(w),
            v_lvlh: Vector3::new(0.02, -0.01, 0.005),
        };
        let x0 = NavState {
            base: body([0.1, -0.05, 0.08], 5.0),
            ee: body([-0.2, 0.15, 0.1], 6.0),
        };
        let acc = Accels {
            alpha_base: Vector3::new(1e-3, -2e-3, 5e-4),
            a_base: Vector3::new(1e-4, 2e-4, -1e-4),
            alpha_ee: Vector3::new(-4e-3, 1e-3, 2e-3),
            a_ee: Vector3::new(-3e-4, 1e-4, 2e-4),
        };
        let rk4 = |x: &NavState, h: f64| -> (NavState, [NavDot; 4]) {
            let k1 = nav_derivative(x, &acc, &at);
            let k2 = nav_derivative(&nav_step(x, &k1, h / 2.0), &acc, &at);
            let k3 = nav_derivative(&nav_step(x, &k2, h / 2.0), &acc, &at);
            let k4 = nav_derivative(&nav_step(x, &k3, h), &acc, &at);
            let k = [k1, k2, k3, k4];
            (nav_rk4_combine(x, &k, rk4_weights(1.0), h), k)
        };
        let h = 1.0;
        let (x1, k) = rk4(&x0, h);
        let gap = |a: &NavState, b: &NavState| {
            [&a.base, &a.ee]
                .iter()
                .zip([&b.base, &b.ee])
                .map(|(p, q)| {
                    p.q_lvlh_from_body
                        .angle_to(&q.q_lvlh_from_body)
                        .max((p.r_lvlh - q.r_lvlh).norm())
                        .max((p.omega_body - q.omega_body).norm())
                        .max((p.v_lvlh - q.v_lvlh).norm())
                })
                .fold(0.0, f64::max)
        };
        for theta in [0.25, 0.5, 0.75] {
            let mut reference = x0;
            for _ in 0..(1000.0 * theta) as usize {
                reference = rk4(&reference, 1e-3).0;
            }
            let dense = nav_rk4_combine(&x0, &k, rk4_weights(theta), h);
            let lerp = |a: f64, b: f64| a + (b - a) * theta;
            let lin = |a: &BodyMotion, b: &BodyMotion| BodyMotion {
                q_lvlh_from_body: a.q_lvlh_from_body.slerp(&b.q_lvlh_from_body, theta),
                r_lvlh: a.r_lvlh.zip_map(&b.r_lvlh, lerp),
                omega_body: a.omega_body.zip_map(&b.omega_body, lerp),
                v_lvlh: a.v_lvlh.zip_map(&b.v_lvlh, lerp),
            };
            let linear = NavState {
                base: lin(&x0.base, &x1.base),
                ee: lin(&x0.ee, &x1.ee),
            };
            let (e_dense, e_linear) = (gap(&dense, &reference), gap(&linear, &reference));
            eprintln!("θ = {theta}: continuous extension {e_dense:.2e}, linear {e_linear:.2e}");
            assert!(e_dense < 5e-6, "θ = {theta}: {e_dense:e}");
            assert!(
                e_linear > 100.0 * e_dense,
                "θ = {theta}: {e_linear:e} vs {e_dense:e}"
            );
        }
        let b = rk4_weights(1.0);
        assert_eq!(b, [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0]);
        let b = rk4_weights(1.0 - 1e-12);
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-11 && (b[0] - 1.0 / 6.0).abs() < 1e-11);
    }
}
