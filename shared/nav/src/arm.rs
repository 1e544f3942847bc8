//! The arm's kinematics as the filter knows it: the tool's pose and motion relative to the base
//! from the encoder readings and the arm's calibration (joint zero offsets and joint-origin
//! offsets, `multibody::Model::with_joint_offsets`' convention), and from them the EE state of
//! a base state. A calibrated filter (`filter.calibration = "consider" | "estimate"`) carries
//! the calibration as parameters and the EE as this kinematic output of base + joints +
//! calibration instead of as states of its own.
//!
//! Why the EE is an output and not a state with a kinematic pseudo-measurement: what separates
//! the EE from `base ∘ FK(encoders, calibration)` is the joints' deflection and the encoders'
//! quantization (runner test `arm_kinematics`: 1.3 µm and 5e-5° RMS on the default run, with
//! the truth's calibration), orders of magnitude below what the cameras resolve; a
//! pseudo-measurement of that σ carries the same information through a stiff update and twelve
//! more states, and would keep the EE's own dynamics (the 1 s model mismatch of issue 22
//! point 3) in the filter.
//!
//! Parameter layout (`ArmKinematics::n_params` = 4 × joints): the joints' zero offsets (rad,
//! about each joint's axis), then the joint-origin offsets (m, parent body axes, joint-major,
//! x y z) — the order the truth draws them in (`plant::calibration_draw`).

use crate::NavError;
use crate::state::BodyMotion;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use smsnav_msgs::MAX_JOINTS;
use smsnav_multibody::{JointKind, Model};

/// Calibration parameters (this module's layout, `n_joints` joints) as the zero offsets and
/// joint-origin offsets `Model::with_joint_offsets` takes.
pub fn split_params(params: &[f64], n_joints: usize) -> (Vec<f64>, Vec<Vector3<f64>>) {
    let n = n_joints;
    let origin = (0..n)
        .map(|i| {
            Vector3::new(
                params[n + 3 * i],
                params[n + 3 * i + 1],
                params[n + 3 * i + 2],
            )
        })
        .collect();
    (params[..n].to_vec(), origin)
}

/// Zero offsets and joint-origin offsets as calibration parameters (this module's layout).
pub fn join_params(zero_offsets_rad: &[f64], origin_offsets_m: &[Vector3<f64>]) -> Vec<f64> {
    let mut v = zero_offsets_rad.to_vec();
    for o in origin_offsets_m {
        v.extend(o.iter());
    }
    v
}

/// One joint of the chain as the nominal robot has it.
#[derive(Debug, Clone, PartialEq)]
struct ChainJoint {
    /// Index in joint order.
    index: usize,
    parent_from_joint: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    /// `Joint::offset` (zero for a URDF robot).
    offset: f64,
}

/// The serial chain from the base to the tool, read once from the nominal robot.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmKinematics {
    /// The joints on the chain, base to tool.
    chain: Vec<ChainJoint>,
    /// `body_from_tool` of the tool's body.
    body_from_tool: Isometry3<f64>,
    n_joints: usize,
}

/// The tool relative to the base: pose and twist, base axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolMotion {
    /// `base_from_tool`.
    pub pose: Isometry3<f64>,
    /// Angular velocity of the tool relative to the base, base axes, rad/s.
    pub w: Vector3<f64>,
    /// Velocity of the tool origin relative to the base, base axes, m/s.
    pub v: Vector3<f64>,
}

impl ArmKinematics {
    /// The chain of `robot` (revolute joints) from its root to body `tool.0`.
    pub fn new(robot: &Model, tool: &(usize, Isometry3<f64>)) -> Result<ArmKinematics, NavError> {
        let mut chain = Vec::new();
        let mut b = tool.0;
        while let Some(p) = robot.bodies[b].parent {
            let body = &robot.bodies[b];
            let j = body
                .joint
                .as_ref()
                .ok_or_else(|| NavError::Model(format!("body {} has no joint", body.name)))?;
            if j.kind != JointKind::Revolute {
                return Err(NavError::Model(format!(
                    "joint {}: a calibrated filter needs revolute joints",
                    j.name
                )));
            }
            chain.push(ChainJoint {
                index: b - 1,
                parent_from_joint: body.parent_from_joint,
                axis: j.axis,
                offset: j.offset,
            });
            b = p;
        }
        chain.reverse();
        if chain.len() > MAX_JOINTS {
            return Err(NavError::Model(format!(
                "{} joints from the base to the tool; at most {MAX_JOINTS}",
                chain.len()
            )));
        }
        Ok(ArmKinematics {
            chain,
            body_from_tool: tool.1,
            n_joints: robot.n_joints(),
        })
    }

    /// Number of calibration parameters (4 per joint).
    pub fn n_params(&self) -> usize {
        4 * self.n_joints
    }

    /// The tool relative to the base for link angles `q`, rates `qd` (joint order) and the
    /// calibration `params` (layout in the module docs; missing entries count as zero).
    pub fn tool(&self, params: &[f64], q: &[f64], qd: &[f64]) -> ToolMotion {
        let n = self.n_joints;
        let par = |k: usize| params.get(k).copied().unwrap_or(0.0);
        let mut t = Isometry3::identity();
        // joint axes and origins in base axes, for the twist
        let mut w = Vector3::zeros();
        let mut axes = [(Vector3::zeros(), Vector3::zeros(), 0.0); MAX_JOINTS];
        for (k, joint) in self.chain.iter().enumerate() {
            let (i, pj, axis, offset) = (
                &joint.index,
                &joint.parent_from_joint,
                &joint.axis,
                joint.offset,
            );
            let dp = Vector3::new(par(n + 3 * i), par(n + 3 * i + 1), par(n + 3 * i + 2));
            let joint = Isometry3::from_parts(
                Translation3::from(pj.translation.vector + dp),
                pj.rotation * UnitQuaternion::from_axis_angle(axis, offset + par(*i) + q[*i]),
            );
            t *= joint;
            let a = t.rotation * axis.into_inner();
            w += a * qd[*i];
            axes[k] = (a, t.translation.vector, qd[*i]);
        }
        let pose = t * self.body_from_tool;
        let p = pose.translation.vector;
        let v = axes[..self.chain.len()]
            .iter()
            .map(|(a, o, rate)| a.cross(&(p - o)) * *rate)
            .sum();
        ToolMotion { pose, w, v }
    }

    /// The EE (tool) state relative to LVLH of base state `base` with the tool at `m` relative
    /// to the base: `q = q_b q_bt`, `r = r_b + R_b p`, `ω = R_btᵀ (ω_b + ω_rel)` (tool axes),
    /// `v = v_b + R_b (ω_b × p + v_rel)`.
    pub fn ee_of(base: &BodyMotion, m: &ToolMotion) -> BodyMotion {
        let p = m.pose.translation.vector;
        BodyMotion {
            q_lvlh_from_body: base.q_lvlh_from_body * m.pose.rotation,
            r_lvlh: base.r_lvlh + base.q_lvlh_from_body * p,
            omega_body: m.pose.rotation.inverse() * (base.omega_body + m.w),
            v_lvlh: base.v_lvlh + base.q_lvlh_from_body * (base.omega_body.cross(&p) + m.v),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use smsnav_multibody::{BaseKind, State, Workspace};

    fn robot() -> Model {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/robots/chaser.urdf");
        Model::from_urdf_file(&path, BaseKind::Floating).unwrap()
    }

    /// Setup: the scenario's arm, a tool frame on the last link, arbitrary joint angles, rates
    /// and calibration (0.5° zero offsets, 5 mm origin offsets). Expected: the tool's pose and
    /// its twist relative to the base from `ArmKinematics` equal those of
    /// `Model::with_joint_offsets` (the truth's calibrated robot) through the multibody
    /// kinematics with the base at rest at the origin (1e-12); the nominal parameters give the
    /// nominal model's, and the offsets move the tool by millimetres (the test can tell).
    #[test]
    fn the_chain_matches_the_multibody_model_with_joint_offsets() {
        let m = robot();
        let n = m.n_joints();
        let last = m.bodies.len() - 1;
        let tool = (
            last,
            Isometry3::from_parts(
                Translation3::new(0.02, -0.01, 0.15),
                UnitQuaternion::from_euler_angles(0.1, 0.2, -0.3),
            ),
        );
        let arm = ArmKinematics::new(&m, &tool).unwrap();
        assert_eq!(arm.n_params(), 4 * n);
        let q: Vec<f64> = (0..n).map(|i| 0.4 * (1.3 * i as f64 + 0.2).sin()).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.02 * (0.7 * i as f64).cos()).collect();
        let zero: Vec<f64> = (0..n)
            .map(|i| (0.5f64).to_radians() * (i as f64 - 3.0) / 3.0)
            .collect();
        let origin: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(0.005, -0.003, 0.004) * ((i as f64 + 1.0) * 0.9).sin())
            .collect();
        let params = join_params(&zero, &origin);
        let reference = |model: &Model| {
            let mut ws = Workspace::new(model);
            let pose = Isometry3::identity();
            let twist = nalgebra::Vector6::zeros();
            ws.kinematics(
                model,
                &State {
                    base_pose: &pose,
                    base_twist: &twist,
                    q: &q,
                    qd: &qd,
                },
            )
            .unwrap();
            let body = *ws.world_from_body(tool.0);
            let v_body = *ws.body_twist(tool.0);
            let p = body * tool.1;
            // body twist [ω; v of the body origin] in body axes → base axes, tool origin
            let w = body.rotation * Vector3::new(v_body[0], v_body[1], v_body[2]);
            let v_o = body.rotation * Vector3::new(v_body[3], v_body[4], v_body[5]);
            let v = v_o + w.cross(&(p.translation.vector - body.translation.vector));
            (p, w, v)
        };
        for (model, par) in [
            (m.with_joint_offsets(&zero, &origin), params.clone()),
            (m.clone(), vec![0.0; 4 * n]),
        ] {
            let (p, w, v) = reference(&model);
            let t = arm.tool(&par, &q, &qd);
            assert_relative_eq!(t.pose, p, epsilon = 1e-12);
            assert_relative_eq!(t.w, w, epsilon = 1e-12);
            assert_relative_eq!(t.v, v, epsilon = 1e-12);
        }
        let moved = arm.tool(&params, &q, &qd).pose.translation.vector
            - arm.tool(&[], &q, &qd).pose.translation.vector;
        assert!(moved.norm() > 5e-3, "{moved}");
    }

    /// The EE state of a base state: a base at rest with the arm still gives the tool's pose;
    /// the base's rotation about its origin moves the EE at ω × p (LVLH axes) and turns it at
    /// the same rate (tool axes).
    #[test]
    fn the_ee_of_a_base_adds_the_base_motion() {
        let tool = ToolMotion {
            pose: Isometry3::from_parts(
                Translation3::new(1.0, 0.5, -0.2),
                UnitQuaternion::from_euler_angles(0.3, 0.0, 0.5),
            ),
            w: Vector3::zeros(),
            v: Vector3::zeros(),
        };
        let base = BodyMotion {
            q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.1, -0.4, 0.2),
            r_lvlh: Vector3::new(-10.0, 1.0, 2.0),
            omega_body: Vector3::new(0.0, 0.0, 1e-3),
            v_lvlh: Vector3::zeros(),
        };
        let ee = ArmKinematics::ee_of(&base, &tool);
        let p = tool.pose.translation.vector;
        assert_relative_eq!(
            ee.r_lvlh,
            base.r_lvlh + base.q_lvlh_from_body * p,
            epsilon = 1e-14
        );
        assert_relative_eq!(
            ee.v_lvlh,
            base.q_lvlh_from_body * base.omega_body.cross(&p),
            epsilon = 1e-14
        );
        assert_relative_eq!(
            ee.q_lvlh_from_body * ee.omega_body,
            base.q_lvlh_from_body * base.omega_body,
            epsilon = 1e-14
        );
    }
}
