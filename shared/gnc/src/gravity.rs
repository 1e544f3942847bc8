//! Orbital gravity on the robot's links: what the truth plant, the filter's dynamics and the
//! controller's feed-forward apply per body. It knows the robot (a multibody model and its
//! kinematics) and the field (`orbit::Gravity`); the orbit crate knows neither robot.

use nalgebra::{Matrix3, Vector3};
use smsnav_multibody::dynamics::conventions::world_wrench_on_body;
use smsnav_multibody::{Force, Model, Workspace};
use smsnav_orbit::Gravity;

/// Orbital gravity on every body of `model` whose kinematics `ws` was computed in the
/// target-centred frame with inertial axes (the target at `r_target` from the Earth's centre):
/// the differential gravity at each body's CoM (`g(r_target + com) − g(r_target)`,
/// cancellation-free) and its gravity-gradient torque, as wrenches in body coordinates about
/// the body origin (one per body, into `out`).
pub fn link_gravity_wrenches(
    model: &Model,
    ws: &Workspace,
    g: &Gravity,
    r_target: &Vector3<f64>,
    out: &mut [Force],
) {
    for (i, b) in model.bodies.iter().enumerate() {
        let pose = ws.world_from_body(i);
        let com = ws.body_com_world(model, i);
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        let i_world: Matrix3<f64> = rot * b.inertia.i_com() * rot.transpose();
        let force = g.differential(r_target, &com) * b.inertia.mass;
        let torque = g.gravity_gradient_torque(&(r_target + com), &i_world);
        out[i] = world_wrench_on_body(pose, &torque, &force, &com);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector6};
    use smsnav_multibody::{BaseKind, State};

    /// Setup: the chaser with its arm bent, 15 m from the target, in a Kepler field 7000 km
    /// from the Earth. Expected: the links' wrenches, moved to the system's CoM, are the
    /// differential force and gravity-gradient torque of the robot locked into one rigid body
    /// (its mass, CoM and inertia about the CoM) — equal to first order in size / distance
    /// (relative 1e-6 for the force, 1e-4 for the torque).
    #[test]
    fn the_links_wrenches_add_up_to_the_locked_robot_s() {
        let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/robots/chaser.urdf");
        let model = Model::from_urdf_file(&urdf, BaseKind::Floating).unwrap();
        let mut ws = Workspace::new(&model);
        let pose = Isometry3::from_parts(
            Translation3::new(-12.0, 7.0, 5.0),
            UnitQuaternion::from_euler_angles(0.3, -0.8, 1.9),
        );
        let q: Vec<f64> = (0..model.n_joints())
            .map(|k| 0.4 + 0.3 * k as f64)
            .collect();
        let zero = vec![0.0; model.n_joints()];
        let st = State {
            base_pose: &pose,
            base_twist: &Vector6::zeros(),
            q: &q,
            qd: &zero,
        };
        ws.kinematics(&model, &st).unwrap();
        let g = Gravity::kepler(3.986004418e14);
        let r_target = Vector3::new(7.0e6, 0.0, 0.0);
        let mut w = vec![Force::zeros(); model.bodies.len()];
        link_gravity_wrenches(&model, &ws, &g, &r_target, &mut w);
        // the locked robot
        let c = ws.center_of_mass(&model);
        let mass = model.total_mass();
        let mut i_c = Matrix3::zeros();
        let (mut f_sum, mut t_sum) = (Vector3::zeros(), Vector3::zeros());
        for (i, b) in model.bodies.iter().enumerate() {
            let pose = ws.world_from_body(i);
            let rot = pose.rotation.to_rotation_matrix().into_inner();
            let d = ws.body_com_world(&model, i) - c;
            let dx = smsnav_multibody::spatial::skew(&d);
            i_c += rot * b.inertia.i_com() * rot.transpose() + dx * dx.transpose() * b.inertia.mass;
            // the wrench in world axes, its torque taken about the system CoM
            let n = pose.rotation * Vector3::new(w[i][0], w[i][1], w[i][2]);
            let f = pose.rotation * Vector3::new(w[i][3], w[i][4], w[i][5]);
            f_sum += f;
            t_sum += n + (pose.translation.vector - c).cross(&f);
        }
        let f_locked = g.differential(&r_target, &c) * mass;
        let t_locked = g.gravity_gradient_torque(&(r_target + c), &i_c);
        assert!(f_locked.norm() > 1e-3, "a differential force to compare");
        assert!(
            (f_sum - f_locked).norm() <= 1e-6 * f_locked.norm(),
            "{f_sum} vs {f_locked}"
        );
        assert!(t_locked.norm() > 1e-7, "a gradient torque to compare");
        assert!(
            (t_sum - t_locked).norm() <= 1e-4 * t_locked.norm(),
            "{t_sum} vs {t_locked}"
        );
    }
}
