//! Guidance: the nominal trajectories of the base and the end-effector (paper, "Methodology").
//!
//! * Base: its frame origin (the base CoM for the chaser) moves on the straight line
//!   `start → end` in LVLH, with the covered fraction a minimum-jerk profile through the scenario's
//!   progress keypoints (non-uniform speed). Its attitude points the base camera's boresight
//!   (optical z) at the target, with the image "up" (optical −y) closest to `camera_up_lvlh`.
//! * End-effector: the tool frame origin follows keypoints relative to the base CoM (base axes),
//!   minimum-jerk in between; its orientation points the EE camera at the target the same way.
//! * Joints: inverse kinematics of the nominal arm for that tool pose relative to the base
//!   (damped least squares, null-space pull towards a rest posture, warm-started), with rates and
//!   accelerations from central differences of converged solutions.

use crate::minjerk::MinJerk;
use nalgebra::{
    DVector, Isometry3, Matrix3, Matrix6, Matrix6xX, Rotation3, UnitQuaternion, Vector1, Vector3,
    Vector6,
};
use smsnav_geometry::BodyMotion;
use smsnav_multibody::{BaseKind, Model, State, Workspace};
use std::cell::RefCell;

/// Errors of guidance.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GuidanceError {
    /// A frame the guidance needs is missing from the URDF.
    #[error("frame {0:?} not in the robot model")]
    MissingFrame(String),
    /// IK did not converge.
    #[error("inverse kinematics did not converge at t = {t_s} s (residual {residual:e})")]
    IkFailed {
        /// Time, s.
        t_s: f64,
        /// Remaining pose error (rad and m).
        residual: f64,
    },
}

/// Nominal state of one rigid body relative to LVLH: its motion and the motion's derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyRef {
    /// Pose and velocities.
    pub motion: BodyMotion,
    /// Acceleration relative to LVLH, m/s², LVLH axes.
    pub a_lvlh: Vector3<f64>,
    /// Derivative of the angular velocity, rad/s², body axes.
    pub omega_dot_body: Vector3<f64>,
}

/// The nominal trajectory at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Base.
    pub base: BodyRef,
    /// Desired tool pose relative to the base frame.
    pub base_from_tool: Isometry3<f64>,
    /// Joint angles, rad.
    pub q: Vec<f64>,
    /// Joint rates, rad/s.
    pub qd: Vec<f64>,
    /// Joint accelerations, rad/s².
    pub qdd: Vec<f64>,
}

/// The plan at one instant without joint rates: what a tick of the controller's reference
/// sequence needs (its rates are the sequence's central differences, see
/// `control::Controller::command`).
#[derive(Debug, Clone, PartialEq)]
pub struct Posture {
    /// Base.
    pub base: BodyRef,
    /// Desired tool pose relative to the base frame.
    pub base_from_tool: Isometry3<f64>,
    /// Joint angles, rad.
    pub q: Vec<f64>,
}

impl Posture {
    /// The reference with these joint rates and accelerations.
    pub fn with_rates(self, qd: Vec<f64>, qdd: Vec<f64>) -> Reference {
        Reference {
            base: self.base,
            base_from_tool: self.base_from_tool,
            q: self.q,
            qd,
            qdd,
        }
    }
}

impl From<Reference> for Posture {
    fn from(r: Reference) -> Posture {
        Posture {
            base: r.base,
            base_from_tool: r.base_from_tool,
            q: r.q,
        }
    }
}

/// The arm's redundancy at one posture.
struct Redundancy {
    j: Matrix6xX<f64>,
    chol: Option<nalgebra::Cholesky<f64, nalgebra::U6>>,
    self_motion: DVector<f64>,
}

impl Redundancy {
    /// `J⁺J x`: the part of a joint motion that moves the tool.
    fn task_part(&self, x: &[f64]) -> DVector<f64> {
        match &self.chol {
            Some(c) => jt_mul(
                &self.j,
                &c.solve(&(&self.j * DVector::from_column_slice(x))),
            ),
            None => DVector::from_column_slice(x),
        }
    }
}

/// `J Jᵀ` of a 6 × n Jacobian, without allocating.
fn jjt(j: &Matrix6xX<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    for c in 0..6 {
        for r in 0..=c {
            // the same products in the same order either way round: exactly symmetric
            let v = j.row(r).dot(&j.row(c));
            m[(r, c)] = v;
            m[(c, r)] = v;
        }
    }
    m
}

/// `Jᵀ y`.
fn jt_mul(j: &Matrix6xX<f64>, y: &Vector6<f64>) -> DVector<f64> {
    DVector::from_iterator(j.ncols(), j.column_iter().map(|c| c.dot(y)))
}

/// Attitude of a frame at `position` (LVLH) whose boresight (+z) points at the LVLH origin and
/// whose image up (−y) is closest to `up`: `R_lvlh_from_cam`.
pub fn pointing(position: &Vector3<f64>, up: &Vector3<f64>) -> Rotation3<f64> {
    let z = (-position).normalize();
    let mut u = up - z * up.dot(&z);
    if u.norm() < 1e-9 {
        // up hint along the boresight: any perpendicular will do
        u = z.cross(&Vector3::x());
        if u.norm() < 1e-9 {
            u = z.cross(&Vector3::y());
        }
    }
    let y = -u.normalize();
    let x = y.cross(&z);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}

/// Guidance of one scenario.
#[derive(Debug, Clone)]
pub struct Guidance {
    start: Vector3<f64>,
    end: Vector3<f64>,
    progress: MinJerk<1>,
    base_up: Vector3<f64>,
    ee_keypoints: MinJerk<3>,
    ee_up: Vector3<f64>,
    base_from_base_cam: Isometry3<f64>,
    tool_from_ee_cam: Isometry3<f64>,
    arm: Model,
    tool: (usize, Isometry3<f64>),
    q_rest: Vec<f64>,
    limits: Vec<(f64, f64)>,
    period_s: f64,
    ws: RefCell<Workspace>,
    /// The last base poses computed, by the bits of their time.
    base_poses: RefCell<[BasePoseMemo; 4]>,
}

type BasePoseMemo = (Option<u64>, (Vector3<f64>, Rotation3<f64>));

const DIFF_H_S: f64 = 5e-3;
/// Gain of the self-motion towards mid-range, 1/s.
const NULL_SPACE_GAIN_PER_S: f64 = 0.05;

impl Guidance {
    /// Guidance for `scenario` on the nominal `robot` (floating or fixed: the arm is used as a
    /// fixed-base chain relative to the base frame).
    pub fn new(
        scenario: &smsnav_config::Scenario,
        robot: &Model,
    ) -> Result<Guidance, GuidanceError> {
        let f = &scenario.file;
        let t = &f.trajectory;
        let frame = |name: &str| -> Result<(usize, Isometry3<f64>), GuidanceError> {
            let k = robot
                .frame_index(name)
                .ok_or_else(|| GuidanceError::MissingFrame(name.into()))?;
            Ok((robot.frames[k].body, robot.frames[k].body_from_frame))
        };
        let (cam_body, base_from_base_cam) = frame(&f.chaser.base_camera_link)?;
        if cam_body != 0 {
            return Err(GuidanceError::MissingFrame(format!(
                "{} (must be on the base)",
                f.chaser.base_camera_link
            )));
        }
        let tool = frame(&f.chaser.ee_link)?;
        let ee_cam = frame(&f.chaser.ee_camera_link)?;
        if ee_cam.0 != tool.0 {
            return Err(GuidanceError::MissingFrame(format!(
                "{} (must be on the tool's body)",
                f.chaser.ee_camera_link
            )));
        }
        let mut arm = robot.clone();
        arm.base = BaseKind::Fixed;
        arm.gravity_world = Vector3::zeros();
        let n = arm.n_joints();
        // a bent-elbow rest posture keeps the IK away from the straight-arm singularity
        let q_rest = (0..n).map(|i| if i % 2 == 1 { 0.6 } else { 0.0 }).collect();
        let limits = arm
            .bodies
            .iter()
            .skip(1)
            .map(|b| {
                b.joint
                    .as_ref()
                    .map_or((f64::NEG_INFINITY, f64::INFINITY), |j| j.limits)
            })
            .collect();
        Ok(Guidance {
            start: Vector3::from(t.base.start_lvlh_m),
            end: Vector3::from(t.base.end_lvlh_m),
            progress: MinJerk::new(
                t.base
                    .progress
                    .iter()
                    .map(|k| (k.t_s, Vector1::new(k.fraction)))
                    .collect(),
            ),
            base_up: Vector3::from(t.base.camera_up_lvlh),
            ee_keypoints: MinJerk::new(
                t.ee.keypoints
                    .iter()
                    .map(|k| (k.t_s, Vector3::from(k.r_base_m)))
                    .collect(),
            ),
            ee_up: Vector3::from(t.ee.camera_up_lvlh),
            base_from_base_cam,
            tool_from_ee_cam: tool.1.inverse() * ee_cam.1,
            tool,
            q_rest,
            limits,
            period_s: scenario.truth_period_ns as f64 * 1e-9,
            ws: RefCell::new(Workspace::new(&arm)),
            base_poses: RefCell::new([(None, (Vector3::zeros(), Rotation3::identity())); 4]),
            arm,
        })
    }

    /// Base position (LVLH) and attitude at `t_s`, remembered for the last few times asked (a
    /// reference asks for the same three times through the base's rates and the tool poses).
    fn base_pose(&self, t_s: f64) -> (Vector3<f64>, Rotation3<f64>) {
        let key = t_s.to_bits();
        let mut memo = self.base_poses.borrow_mut();
        if let Some((_, pose)) = memo.iter().find(|(k, _)| *k == Some(key)) {
            return *pose;
        }
        let pose = self.base_pose_uncached(t_s);
        memo.rotate_right(1);
        memo[0] = (Some(key), pose);
        pose
    }

    fn base_pose_uncached(&self, t_s: f64) -> (Vector3<f64>, Rotation3<f64>) {
        let s = self.progress.at(t_s);
        let p = self.start + (self.end - self.start) * s.p[0];
        // point the camera (not the CoM) at the target: the camera offset moves with the attitude
        let mut r = pointing(&p, &self.base_up)
            * self
                .base_from_base_cam
                .rotation
                .to_rotation_matrix()
                .inverse();
        for _ in 0..3 {
            let cam = p + r * self.base_from_base_cam.translation.vector;
            r = pointing(&cam, &self.base_up)
                * self
                    .base_from_base_cam
                    .rotation
                    .to_rotation_matrix()
                    .inverse();
        }
        (p, r)
    }

    /// Desired tool pose relative to the base at `t_s`.
    /// The planned base pose at `t_s`, `lvlh_from_base` (the pose of [`Guidance::base`]
    /// without its rates).
    pub fn base_pose_at(&self, t_s: f64) -> Isometry3<f64> {
        let (p, r) = self.base_pose(t_s);
        Isometry3::from_parts(p.into(), UnitQuaternion::from_rotation_matrix(&r))
    }

    pub fn base_from_tool(&self, t_s: f64) -> Isometry3<f64> {
        let (p_base, r_base) = self.base_pose(t_s);
        let r_ee_base = self.ee_keypoints.at(t_s).p;
        let p_tool = p_base + r_base * r_ee_base;
        let cam_from_tool = self.tool_from_ee_cam.inverse();
        let mut r_tool =
            pointing(&p_tool, &self.ee_up) * cam_from_tool.rotation.to_rotation_matrix();
        for _ in 0..3 {
            let cam = p_tool + r_tool * self.tool_from_ee_cam.translation.vector;
            r_tool = pointing(&cam, &self.ee_up) * cam_from_tool.rotation.to_rotation_matrix();
        }
        let rot = UnitQuaternion::from_rotation_matrix(&(r_base.inverse() * r_tool));
        Isometry3::from_parts(r_ee_base.into(), rot)
    }

    /// Nominal base state at `t_s` (rates by central differences of the pointing attitude).
    pub fn base(&self, t_s: f64) -> BodyRef {
        let s = self.progress.at(t_s);
        let d = self.end - self.start;
        let h = DIFF_H_S;
        let (_, r0) = self.base_pose(t_s);
        let (_, rp) = self.base_pose(t_s + h);
        let (_, rm) = self.base_pose(t_s - h);
        // through quaternions: Rotation3::scaled_axis takes acos of a trace that rounding can push
        // past 1 for nearly equal rotations (NaN); the quaternion logarithm has no such edge
        let w = |a: &Rotation3<f64>, b: &Rotation3<f64>, dt: f64| {
            UnitQuaternion::from_rotation_matrix(&(a.inverse() * b)).scaled_axis() / dt
        };
        let omega = w(&rm, &rp, 2.0 * h);
        let omega_dot = (w(&r0, &rp, h) - w(&rm, &r0, h)) / h;
        BodyRef {
            motion: BodyMotion {
                r_lvlh: self.start + d * s.p[0],
                v_lvlh: d * s.v[0],
                q_lvlh_from_body: UnitQuaternion::from_rotation_matrix(&r0),
                omega_body: omega,
            },
            a_lvlh: d * s.a[0],
            omega_dot_body: omega_dot,
        }
    }

    /// Inverse kinematics of the tool pose relative to the base, warm-started at `q0`. With
    /// `pull`, the redundancy is pulled towards the rest posture (the initial solve); without it,
    /// every step is minimum-norm, so solutions at nearby times continue each other smoothly
    /// (what the finite-differenced rates and accelerations need).
    pub fn ik(
        &self,
        target: &Isometry3<f64>,
        q0: &[f64],
        t_s: f64,
        pull: bool,
    ) -> Result<Vec<f64>, GuidanceError> {
        let n = self.arm.n_joints();
        let mut ws = self.ws.borrow_mut();
        let mut q = q0.to_vec();
        let qd = vec![0.0; n];
        let id = Isometry3::identity();
        let zero = Vector6::zeros();
        let mut j = Matrix6xX::zeros(n);
        let mut residual = f64::INFINITY;
        for _ in 0..200 {
            let st = State {
                base_pose: &id,
                base_twist: &zero,
                q: &q,
                qd: &qd,
            };
            ws.kinematics_poses(&self.arm, &st)
                .expect("lengths match the arm (invariant)");
            let pose = ws.world_from_body(self.tool.0) * self.tool.1;
            let e_rot = (target.rotation * pose.rotation.inverse()).scaled_axis();
            let e_pos = target.translation.vector - pose.translation.vector;
            let e = Vector6::new(e_rot.x, e_rot.y, e_rot.z, e_pos.x, e_pos.y, e_pos.z);
            residual = e.norm();
            if residual < 1e-11 {
                return Ok(q);
            }
            ws.point_jacobian(
                &self.arm,
                self.tool.0,
                &self.tool.1.translation.vector,
                &mut j,
            );
            let lambda2 = if residual > 1e-3 {
                1e-4
            } else if residual > 1e-6 {
                1e-10
            } else {
                0.0
            };
            // fixed-size 6×6 algebra: J Jᵀ from row products, Jᵀ y from column products
            let jjt = jjt(&j) + Matrix6::identity() * lambda2;
            // λ = 0 near convergence: at a singular configuration J Jᵀ is not positive
            // definite, and the IK reports failure instead of panicking
            let Some(chol) = jjt.cholesky() else {
                return Err(GuidanceError::IkFailed { t_s, residual });
            };
            let dq_task = jt_mul(&j, &chol.solve(&e));
            // null-space pull towards the rest posture (I − J⁺J) k (q_rest − q), only while far
            // from the solution: the rest posture is not reachable in general, and a pull that
            // never vanishes leaves a second-order task error behind every step
            let mut dq = if pull && residual > 1e-8 {
                let pull = DVector::from_iterator(
                    n,
                    self.q_rest.iter().zip(&q).map(|(r, x)| 0.2 * (r - x)),
                );
                let jp = jt_mul(&j, &chol.solve(&(&j * &pull)));
                dq_task + (pull - jp)
            } else {
                dq_task
            };
            // small steps keep the solver on the branch it starts on; joint limits are hard
            let biggest = dq.amax();
            if biggest > 0.1 {
                dq *= 0.1 / biggest;
            }
            for (i, (qi, d)) in q.iter_mut().zip(dq.iter()).enumerate() {
                let (lo, hi) = self.limits[i];
                *qi = (*qi + d).clamp(lo, hi);
            }
        }
        Err(GuidanceError::IkFailed { t_s, residual })
    }

    /// The full reference at `t_s`, continuing `prev`, the reference one truth period earlier.
    pub fn reference(&self, t_s: f64, prev: &Reference) -> Result<Reference, GuidanceError> {
        self.reference_with(t_s, Some(prev), false)
    }

    /// The reference at the start of the run: the IK starts from the rest posture and its
    /// redundancy is pulled towards it.
    pub fn initial_reference(&self) -> Result<Reference, GuidanceError> {
        self.reference_with(0.0, None, true)
    }

    /// Redundancy resolution at the velocity level at `q`: the self-motion
    /// `k (I − J⁺J)(q_mid − q)`, rad/s, that drifts the arm towards mid-range without moving the
    /// tool (minimum-norm IK continuation alone lets a joint run into its limit over a long
    /// run), and the projector `J⁺J` onto task motions (to predict IK starts).
    fn redundancy(&self, q: &[f64]) -> Redundancy {
        let n = self.arm.n_joints();
        let mut ws = self.ws.borrow_mut();
        let (id, zero, qd) = (Isometry3::identity(), Vector6::zeros(), vec![0.0; n]);
        let st = State {
            base_pose: &id,
            base_twist: &zero,
            q,
            qd: &qd,
        };
        ws.kinematics_poses(&self.arm, &st)
            .expect("lengths match the arm (invariant)");
        let mut j = Matrix6xX::zeros(n);
        ws.point_jacobian(
            &self.arm,
            self.tool.0,
            &self.tool.1.translation.vector,
            &mut j,
        );
        let centre = DVector::from_iterator(
            n,
            self.limits.iter().zip(q).map(|((lo, hi), x)| {
                if lo.is_finite() && hi.is_finite() {
                    NULL_SPACE_GAIN_PER_S * (0.5 * (lo + hi) - x)
                } else {
                    0.0
                }
            }),
        );
        let chol = jjt(&j).cholesky();
        let self_motion = match &chol {
            Some(c) => &centre - jt_mul(&j, &c.solve(&(&j * &centre))),
            None => DVector::zeros(n), // at a singularity: no self-motion this period
        };
        Redundancy {
            j,
            chol,
            self_motion,
        }
    }

    /// The reference at `t_s` continuing `prev` (one truth period earlier) with the tool pose
    /// relative to the base given by `tool` (a function of the plan time) instead of the plan's
    /// keypoints: the closed loop's corrected tool poses. The base keeps its plan.
    pub fn reference_to(
        &self,
        t_s: f64,
        prev: &Reference,
        tool: &dyn Fn(f64) -> Isometry3<f64>,
    ) -> Result<Reference, GuidanceError> {
        self.reference_along(t_s, Some(prev), false, tool)
    }

    fn reference_with(
        &self,
        t_s: f64,
        prev: Option<&Reference>,
        pull: bool,
    ) -> Result<Reference, GuidanceError> {
        self.reference_along(t_s, prev, pull, &|s| self.base_from_tool(s))
    }

    fn reference_along(
        &self,
        t_s: f64,
        prev: Option<&Reference>,
        pull: bool,
        tool: &dyn Fn(f64) -> Isometry3<f64>,
    ) -> Result<Reference, GuidanceError> {
        let h = DIFF_H_S;
        let start = match prev {
            None => self.q_rest.clone(),
            Some(p) => self.continued_start(&p.q, &p.qd),
        };
        let target = tool(t_s);
        let q0 = self.ik(&target, &start, t_s, pull)?;
        // the neighbours continue q0 with the same self-motion, so q̇ and q̈ include it
        let r0 = self.redundancy(&q0);
        let qd_task = prev.map_or_else(|| DVector::zeros(q0.len()), |p| r0.task_part(&p.qd));
        let shifted = |sign: f64| -> Vec<f64> {
            q0.iter()
                .zip(r0.self_motion.iter().zip(qd_task.iter()))
                .map(|(q, (v, t))| q + sign * h * (v + t))
                .collect()
        };
        let qp = self.ik(&tool(t_s + h), &shifted(1.0), t_s, false)?;
        let qm = self.ik(&tool(t_s - h), &shifted(-1.0), t_s, false)?;
        let qd = qp
            .iter()
            .zip(&qm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect();
        let qdd = qp
            .iter()
            .zip(&qm)
            .zip(&q0)
            .map(|((a, b), c)| (a - 2.0 * c + b) / (h * h))
            .collect();
        Ok(Reference {
            base: self.base(t_s),
            base_from_tool: target,
            q: q0,
            qd,
            qdd,
        })
    }

    /// The IK start continuing the solution `q` of one truth period earlier moving at `qd`:
    /// the self-motion the guidance injects plus the task part of `qd` as a predictor.
    /// Minimum-norm IK steps have no self-motion component at the start, but the arm's task
    /// directions turn along the way, so where the start lies along them moves the solution
    /// along the self-motion at second order (the controller's sequence predictor and the
    /// neighbours' rates of [`Guidance::reference`] land ≤ 8.3e-7 rad apart over 600 s).
    fn continued_start(&self, q: &[f64], qd: &[f64]) -> Vec<f64> {
        let r = self.redundancy(q);
        let step = r.self_motion.clone() + r.task_part(qd);
        q.iter()
            .zip(step.iter())
            .map(|(q, v)| q + v * self.period_s)
            .collect()
    }

    /// The plan at `t_s` with the joint solution continuing `q_prev` (one truth period
    /// earlier) moving at `qd_prev` (see [`Guidance::continued_start`]), for the tool pose
    /// relative to the base `tool` (a function of the plan time: the plan's keypoints, or the
    /// closed loop's corrected poses). One IK solve: no neighbours for rates, which the
    /// controller takes from the sequence of its ticks instead.
    pub fn posture_to(
        &self,
        t_s: f64,
        q_prev: &[f64],
        qd_prev: &[f64],
        tool: &dyn Fn(f64) -> Isometry3<f64>,
    ) -> Result<Posture, GuidanceError> {
        let target = tool(t_s);
        let q = self.ik(&target, &self.continued_start(q_prev, qd_prev), t_s, false)?;
        Ok(Posture {
            base: self.base(t_s),
            base_from_tool: target,
            q,
        })
    }

    /// [`Guidance::posture_to`] along the plan's own tool poses.
    pub fn posture(
        &self,
        t_s: f64,
        q_prev: &[f64],
        qd_prev: &[f64],
    ) -> Result<Posture, GuidanceError> {
        self.posture_to(t_s, q_prev, qd_prev, &|s| self.base_from_tool(s))
    }

    /// The rest posture the IK starts from and is pulled towards.
    pub fn rest_posture(&self) -> &[f64] {
        &self.q_rest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Setup: the default scenario's guidance continued tick by tick over 300 s; in three 1 s
    /// stretches, each reference computed by the running guidance (its remembered base poses
    /// warm) and by a fresh one. Expected: bit-identical references (the memo is keyed by the
    /// exact time), and the running one's memo used.
    #[test]
    fn a_reference_does_not_depend_on_what_the_guidance_computed_before() {
        let (s, robot) = crate::test_scenario("default.toml");
        let g = Guidance::new(&s, &robot).unwrap();
        let mut prev = g.initial_reference().unwrap();
        for k in 0..30_000 {
            let t = k as f64 * 0.01;
            let r = g.reference(t, &prev).unwrap();
            if k < 100 || (25_000..25_100).contains(&k) || k >= 29_900 {
                let fresh = Guidance::new(&s, &robot).unwrap();
                assert_eq!(r, fresh.reference(t, &prev).unwrap(), "t = {t} s");
                assert!(
                    g.base_poses
                        .borrow()
                        .iter()
                        .any(|(k, _)| *k == Some(t.to_bits()))
                );
            }
            prev = r;
        }
    }
}
