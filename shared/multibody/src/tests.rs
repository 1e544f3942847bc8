//! Physics tests of the multibody algorithms on random trees and on the chaser.

use super::*;
use crate::dynamics::conventions;
use approx::assert_relative_eq;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector3,
    Vector6,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn unit(rng: &mut ChaCha8Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm() > 0.2 {
            return Unit::new_normalize(v);
        }
    }
}

fn rot(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&unit(rng), rng.random_range(-3.0..3.0))
}

fn inertia(rng: &mut ChaCha8Rng, mass: f64) -> SpatialInertia {
    // principal moments satisfying the triangle inequality, random principal axes and CoM
    let (a, b): (f64, f64) = (rng.random_range(0.2..1.0), rng.random_range(0.2..1.0));
    let c = rng.random_range((a - b).abs() + 0.05..a + b);
    let r = rot(rng).to_rotation_matrix().into_inner();
    let i_c = r * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * r.transpose() * (mass * 0.1);
    let com = Vector3::new(
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
    );
    SpatialInertia::from_com(mass, &com, &i_c)
}

/// A random tree of `n` joints; `branch_at_root` forces several subtrees on the root.
fn random_model(seed: u64, n: usize, base: BaseKind, branch_at_root: bool) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut bodies = vec![Body {
        name: "root".into(),
        parent: None,
        joint: None,
        parent_from_joint: Isometry3::identity(),
        x_tree: Transform::identity(),
        inertia: inertia(&mut rng, 50.0),
    }];
    for i in 1..=n {
        let parent = if branch_at_root && i <= 3 {
            0
        } else {
            rng.random_range(0..i)
        };
        let placement = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
            ),
            rot(&mut rng),
        );
        let kind = if rng.random_bool(0.2) {
            JointKind::Prismatic
        } else {
            JointKind::Revolute
        };
        bodies.push(Body {
            name: format!("b{i}"),
            parent: Some(parent),
            joint: Some(Joint {
                name: format!("j{i}"),
                kind,
                axis: unit(&mut rng),
                limits: (-1.0, 1.0),
                offset: 0.0,
            }),
            parent_from_joint: placement,
            x_tree: Transform::from_placement(&placement),
            inertia: {
                let mass = rng.random_range(0.5..5.0);
                inertia(&mut rng, mass)
            },
        });
    }
    Model::from_bodies(bodies, base).unwrap()
}

struct Sample {
    pose: Isometry3<f64>,
    twist: Vector6<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
}

impl Sample {
    /// Generalized velocity `u = [base twist (floating only); q̇]`.
    fn u(&self, m: &Model) -> DVector<f64> {
        let base = if m.base_dof() == 6 {
            self.twist.as_slice()
        } else {
            &[]
        };
        DVector::from_iterator(m.nv(), base.iter().chain(self.qd.iter()).copied())
    }

    fn state(&self) -> State<'_> {
        State {
            base_pose: &self.pose,
            base_twist: &self.twist,
            q: &self.q,
            qd: &self.qd,
        }
    }
}

/// A random state; a fixed base keeps its pose still (zero twist), as the algorithms assume.
fn random_sample_for(rng: &mut ChaCha8Rng, m: &Model) -> Sample {
    let mut s = random_sample(rng, m.n_joints());
    if m.base == BaseKind::Fixed {
        s.twist = Vector6::zeros();
    }
    s
}

fn random_sample(rng: &mut ChaCha8Rng, n: usize) -> Sample {
    let mut r = |s: f64| rng.random_range(-s..s);
    Sample {
        pose: Isometry3::from_parts(
            Translation3::new(r(2.0), r(2.0), r(2.0)),
            UnitQuaternion::from_euler_angles(r(3.0), r(1.5), r(3.0)),
        ),
        twist: Vector6::new(r(0.5), r(0.5), r(0.5), r(0.5), r(0.5), r(0.5)),
        q: (0..n).map(|_| r(1.5)).collect(),
        qd: (0..n).map(|_| r(1.0)).collect(),
    }
}

fn models() -> Vec<Model> {
    let mut m = vec![
        random_model(1, 7, BaseKind::Floating, false),
        random_model(2, 9, BaseKind::Floating, true),
        random_model(3, 6, BaseKind::Fixed, true),
        chaser(),
    ];
    let mut g = random_model(4, 5, BaseKind::Fixed, false);
    g.gravity_world = Vector3::new(0.0, 0.0, -9.81);
    m.push(g);
    let mut gf = random_model(5, 5, BaseKind::Floating, true);
    gf.gravity_world = Vector3::new(0.3, 0.0, -9.81);
    m.push(gf);
    // geared joints: reflected rotor inertias (J_m N²) on the chaser and a fixed-base tree
    let mut ca = chaser();
    ca.armature = vec![2.0, 2.0, 1.5, 1.5, 0.8, 0.8, 0.4];
    m.push(ca);
    let mut fa = random_model(6, 6, BaseKind::Fixed, true);
    fa.armature = vec![0.3; 6];
    m.push(fa);
    m
}

fn chaser() -> Model {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/robots/chaser.urdf");
    Model::from_urdf_file(&path, BaseKind::Floating).unwrap()
}

fn random_fext(rng: &mut ChaCha8Rng, model: &Model) -> Vec<Force> {
    (0..model.bodies.len())
        .map(|_| Force::from_fn(|_, _| rng.random_range(-2.0..2.0)))
        .collect()
}

#[test]
fn chaser_urdf_loads_as_documented() {
    let m = chaser();
    assert_eq!(m.n_joints(), 7);
    assert_eq!(m.nv(), 13);
    assert_relative_eq!(
        m.total_mass(),
        1500.0 + 40.0 + 25.0 + 25.0 + 20.0 + 20.0 + 10.0 + 5.0 + 4.0 + 0.5,
        epsilon = 1e-9
    );
    for f in [
        "tool0",
        "ee_camera_optical",
        "base_camera_optical",
        "base",
        "link7",
    ] {
        assert!(m.frame_index(f).is_some(), "{f}");
    }
    assert_eq!(
        m.joint_names(),
        [
            "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"
        ]
    );
    // reach: tool frame 3.35 m from the shoulder with the arm straight
    let mut ws = Workspace::new(&m);
    let s = Sample {
        pose: Isometry3::identity(),
        twist: Vector6::zeros(),
        q: vec![0.0; 7],
        qd: vec![0.0; 7],
    };
    ws.kinematics(&m, &s.state()).unwrap();
    let tool = &m.frames[m.frame_index("tool0").unwrap()];
    let p = ws.world_from_body(tool.body) * tool.body_from_frame * nalgebra::Point3::origin();
    assert_relative_eq!(
        p.coords,
        Vector3::new(1.05 + 3.35, 0.0, 0.0),
        epsilon = 1e-9
    );
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for m in models() {
        let mut ws = Workspace::new(&m);
        for _ in 0..20 {
            let s = random_sample_for(&mut rng, &m);
            let fext = random_fext(&mut rng, &m);
            let a0 = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let qdd: Vec<f64> = (0..m.n_joints())
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let mut tau = vec![0.0; m.nv()];
            ws.rnea(&m, &s.state(), &a0, &qdd, &fext, &mut tau).unwrap();
            let (mut a0_fd, mut qdd_fd) = (Vector6::zeros(), vec![0.0; m.n_joints()]);
            ws.aba(&m, &s.state(), &tau, &fext, &mut a0_fd, &mut qdd_fd)
                .unwrap();
            let scale = 1.0 + qdd.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for (x, y) in qdd.iter().zip(&qdd_fd) {
                assert!((x - y).abs() < 1e-9 * scale, "{x} vs {y}");
            }
            if m.base == BaseKind::Floating {
                assert_relative_eq!(a0, a0_fd, epsilon = 1e-9);
            }
        }
    }
}

/// Stacks Σ J_kᵀ w_k for body wrenches (body Jacobians map body-coordinate wrenches).
fn generalized_external(ws: &Workspace, m: &Model, fext: &[Force]) -> DVector<f64> {
    let mut out = DVector::zeros(m.nv());
    let mut j = Matrix6xX::zeros(m.nv());
    for (k, w) in fext.iter().enumerate() {
        ws.body_jacobian(m, k, &mut j);
        out += j.transpose() * w;
    }
    out
}

#[test]
fn forward_dynamics_equals_h_inverse_of_tau_plus_jt_w_minus_c() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for m in models() {
        let mut ws = Workspace::new(&m);
        let nv = m.nv();
        for _ in 0..20 {
            let s = random_sample_for(&mut rng, &m);
            let fext = random_fext(&mut rng, &m);
            let tau: Vec<f64> = (0..nv).map(|_| rng.random_range(-5.0..5.0)).collect();
            let mut h = DMatrix::zeros(nv, nv);
            ws.crba(&m, &s.state(), &mut h).unwrap();
            let mut c = vec![0.0; nv];
            ws.bias_forces(&m, &s.state(), &mut c).unwrap();
            ws.kinematics(&m, &s.state()).unwrap();
            let rhs = DVector::from_column_slice(&tau) + generalized_external(&ws, &m, &fext)
                - DVector::from_column_slice(&c);
            let udot = h
                .clone()
                .cholesky()
                .expect("H is positive definite")
                .solve(&rhs);
            let (mut a0, mut qdd) = (Vector6::zeros(), vec![0.0; m.n_joints()]);
            ws.aba(&m, &s.state(), &tau, &fext, &mut a0, &mut qdd)
                .unwrap();
            let off = m.base_dof();
            if off == 6 {
                for k in 0..6 {
                    assert!(
                        (udot[k] - a0[k]).abs() < 1e-9 * (1.0 + udot.amax()),
                        "base {k}"
                    );
                }
            }
            for k in 0..m.n_joints() {
                assert!(
                    (udot[off + k] - qdd[k]).abs() < 1e-9 * (1.0 + udot.amax()),
                    "joint {k}"
                );
            }
            assert_relative_eq!(h.clone(), h.transpose(), epsilon = 1e-12);
        }
    }
}

/// Advances a sample by `h` along its own velocity (base twist held constant in body axes).
fn advance(s: &Sample, h: f64) -> Sample {
    let w = Vector3::new(s.twist[0], s.twist[1], s.twist[2]);
    let v = Vector3::new(s.twist[3], s.twist[4], s.twist[5]);
    // exact motion of a rigid body with constant body twist: exp of the twist
    let dq = UnitQuaternion::from_scaled_axis(w * h);
    let th = w.norm() * h;
    let lin = if th < 1e-12 {
        v * h
    } else {
        let wx = crate::spatial::skew(&(w * h));
        (Matrix3::identity()
            + wx * ((1.0 - th.cos()) / (th * th))
            + wx * wx * ((th - th.sin()) / (th * th * th)))
            * v
            * h
    };
    Sample {
        pose: s.pose * Isometry3::from_parts(Translation3::from(lin), dq),
        twist: s.twist,
        q: s.q.iter().zip(&s.qd).map(|(q, qd)| q + qd * h).collect(),
        qd: s.qd.clone(),
    }
}

#[test]
fn point_jacobian_and_its_bias_acceleration_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for m in models() {
        let mut ws = Workspace::new(&m);
        let nv = m.nv();
        for _ in 0..10 {
            let s = random_sample_for(&mut rng, &m);
            let u = s.u(&m);
            let body = rng.random_range(1..m.bodies.len());
            let p = Vector3::new(0.2, -0.1, 0.3);
            let h = 1e-6;
            let point_and_rot = |ws: &mut Workspace, s: &Sample| {
                ws.kinematics(&m, &s.state()).unwrap();
                let iso = *ws.world_from_body(body);
                ((iso * nalgebra::Point3::from(p)).coords, iso.rotation)
            };
            let (pp, rp) = point_and_rot(&mut ws, &advance(&s, h));
            let (pm, rm) = point_and_rot(&mut ws, &advance(&s, -h));
            let v_fd = (pp - pm) / (2.0 * h);
            let w_fd = (rp * rm.inverse()).scaled_axis() / (2.0 * h);
            ws.kinematics(&m, &s.state()).unwrap();
            let mut j = Matrix6xX::zeros(nv);
            ws.point_jacobian(&m, body, &p, &mut j);
            let ju = &j * &u;
            assert_relative_eq!(Vector3::new(ju[0], ju[1], ju[2]), w_fd, epsilon = 1e-7);
            assert_relative_eq!(Vector3::new(ju[3], ju[4], ju[5]), v_fd, epsilon = 1e-7);
            // J̇u from the derivative of J along the motion (u constant in its own coordinates)
            let bias = ws.point_bias_acceleration(&m, body, &p);
            let jac_at = |ws: &mut Workspace, s: &Sample| {
                ws.kinematics(&m, &s.state()).unwrap();
                let mut j = Matrix6xX::zeros(nv);
                ws.point_jacobian(&m, body, &p, &mut j);
                j
            };
            let hj = 1e-5;
            let jdot_u = (jac_at(&mut ws, &advance(&s, hj)) - jac_at(&mut ws, &advance(&s, -hj)))
                / (2.0 * hj)
                * &u;
            for k in 0..6 {
                assert!(
                    (jdot_u[k] - bias[k]).abs() < 1e-6 * (1.0 + bias.amax()),
                    "component {k}: {} vs {}",
                    jdot_u[k],
                    bias[k]
                );
            }
        }
    }
}

#[test]
fn recursive_h_and_c_equal_their_closed_forms() {
    // H = Σ J_kᵀ M_k J_k and C u = Σ J_kᵀ (M_k J̇_k u + v_k ×* M_k v_k), body Jacobians in body
    // coordinates, J̇_k u by central differences along the motion.
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for m in models()
        .into_iter()
        .filter(|m| m.gravity_world == Vector3::zeros())
    {
        let mut ws = Workspace::new(&m);
        let nv = m.nv();
        for _ in 0..5 {
            let s = random_sample_for(&mut rng, &m);
            let u = s.u(&m);
            let mut h = DMatrix::zeros(nv, nv);
            ws.crba(&m, &s.state(), &mut h).unwrap();
            let mut c = vec![0.0; nv];
            ws.bias_forces(&m, &s.state(), &mut c).unwrap();
            let (mut h_closed, mut c_closed) = (DMatrix::zeros(nv, nv), DVector::zeros(nv));
            let hh = 1e-5;
            for k in 0..m.bodies.len() {
                let body_jac = |ws: &mut Workspace, s: &Sample| {
                    ws.kinematics(&m, &s.state()).unwrap();
                    let mut j = Matrix6xX::zeros(nv);
                    ws.body_jacobian(&m, k, &mut j);
                    j
                };
                let jk = body_jac(&mut ws, &s);
                let jdot_u = (body_jac(&mut ws, &advance(&s, hh))
                    - body_jac(&mut ws, &advance(&s, -hh)))
                    / (2.0 * hh)
                    * &u;
                let mk = m.bodies[k].inertia.to_matrix();
                let vk = &jk * &u;
                let vk6 = Vector6::from_column_slice(vk.as_slice());
                h_closed += jk.transpose() * mk * &jk;
                let jd6 = Vector6::from_column_slice(jdot_u.as_slice());
                c_closed +=
                    jk.transpose() * (mk * jd6 + crate::spatial::cross_force(&vk6, &(mk * vk6)));
            }
            // the joints' armatures (reflected rotor inertias) sit on the diagonal
            for j in 0..m.n_joints() {
                h_closed[(m.base_dof() + j, m.base_dof() + j)] += m.armature_of(j);
            }
            assert_relative_eq!(h, h_closed, epsilon = 1e-10, max_relative = 1e-10);
            for i in 0..nv {
                assert!(
                    (c[i] - c_closed[i]).abs() < 1e-6 * (1.0 + c_closed.amax()),
                    "C u [{i}]: {} vs {}",
                    c[i],
                    c_closed[i]
                );
            }
        }
    }
}

#[test]
fn massless_fixed_links_change_nothing_and_massive_ones_merge_exactly() {
    let base = r#"<robot name="r">
      <link name="a"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="10"/><inertia ixx="1" ixy="0" ixz="0" iyy="2" iyz="0" izz="3"/></inertial></link>
      <link name="b"><inertial><origin xyz="0 0.2 0.1" rpy="0.3 0.2 0.1"/><mass value="2"/><inertia ixx="0.1" ixy="0.01" ixz="0" iyy="0.2" iyz="0" izz="0.15"/></inertial></link>
      <link name="c"><inertial><origin xyz="0 0 0.3" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.02"/></inertial></link>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0" rpy="0 0.4 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0 0.4 0" rpy="0.2 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      EXTRA
    </robot>"#;
    let plain = base.replace("EXTRA", "");
    let with_massless = base.replace("EXTRA", r#"<link name="cam"/><joint name="f1" type="fixed"><parent link="b"/><child link="cam"/><origin xyz="0.1 0.2 0.3" rpy="1 0 0"/></joint>
        <link name="tip"/><joint name="f2" type="fixed"><parent link="c"/><child link="tip"/><origin xyz="0 0 0.5" rpy="0 0 0"/></joint>"#);
    let m0 = Model::from_urdf_str(&plain, BaseKind::Floating).unwrap();
    let m1 = Model::from_urdf_str(&with_massless, BaseKind::Floating).unwrap();
    assert_eq!(m1.n_joints(), 2);
    assert_eq!(m1.frames.len(), m0.frames.len() + 2);
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let (mut w0, mut w1) = (Workspace::new(&m0), Workspace::new(&m1));
    for _ in 0..10 {
        let s = random_sample(&mut rng, 2);
        let tau: Vec<f64> = (0..8).map(|_| rng.random_range(-3.0..3.0)).collect();
        let (mut a, mut b) = (
            (Vector6::zeros(), vec![0.0; 2]),
            (Vector6::zeros(), vec![0.0; 2]),
        );
        w0.aba(&m0, &s.state(), &tau, &[], &mut a.0, &mut a.1)
            .unwrap();
        w1.aba(&m1, &s.state(), &tau, &[], &mut b.0, &mut b.1)
            .unwrap();
        assert_eq!(a, b, "massless fixed links must not change FD at all");
    }
    // a massive link on a fixed joint is the same as its inertia added to the parent
    let with_massive = base.replace("EXTRA", r#"<link name="box"><inertial><origin xyz="0.05 0 0" rpy="0 0.5 0"/><mass value="3"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.1"/></inertial></link>
        <joint name="f3" type="fixed"><parent link="b"/><child link="box"/><origin xyz="0.2 0.1 0" rpy="0 0 0.7"/></joint>"#);
    let m2 = Model::from_urdf_str(&with_massive, BaseKind::Floating).unwrap();
    let b_body = m2.bodies.iter().position(|b| b.name == "b").unwrap();
    assert_relative_eq!(m2.bodies[b_body].inertia.mass, 5.0, epsilon = 1e-12);
    assert_relative_eq!(m2.total_mass(), 16.0, epsilon = 1e-12);
    // CoM and inertia about it, composed by hand in b's link frame (parallel-axis theorem)
    use nalgebra::{Matrix3, Rotation3};
    let part = |m: f64, c: Vector3<f64>, r: Rotation3<f64>, d: [f64; 3]| {
        (
            m,
            c,
            r * Matrix3::from_diagonal(&Vector3::from(d)) * r.transpose(),
        )
    };
    let mut i_b = Matrix3::new(0.1, 0.01, 0.0, 0.01, 0.2, 0.0, 0.0, 0.0, 0.15);
    let r_b = Rotation3::from_euler_angles(0.3, 0.2, 0.1);
    i_b = r_b * i_b * r_b.transpose();
    let r_box = Rotation3::from_euler_angles(0.0, 0.0, 0.7);
    let parts = [
        (2.0, Vector3::new(0.0, 0.2, 0.1), i_b),
        part(
            3.0,
            Vector3::new(0.2, 0.1, 0.0) + r_box * Vector3::new(0.05, 0.0, 0.0),
            r_box * Rotation3::from_euler_angles(0.0, 0.5, 0.0),
            [0.3, 0.2, 0.1],
        ),
    ];
    let com = parts.iter().map(|(m, c, _)| c * *m).sum::<Vector3<f64>>() / 5.0;
    let i_com: Matrix3<f64> = parts
        .iter()
        .map(|(m, c, i)| {
            let d = c - com;
            i + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * *m
        })
        .sum();
    let merged = &m2.bodies[b_body].inertia;
    assert_relative_eq!(merged.com(), com, epsilon = 1e-12);
    assert_relative_eq!(merged.i_com(), i_com, epsilon = 1e-12);
}

/// RK4 on x = (p0, quaternion components, q, u0, q̇) with `q̇uat = ½ quat ⊗ (0, ω_b)`, the
/// quaternion renormalized only when a pose is built and after each step.
fn integrate_free_floating(
    m: &Model,
    s0: &Sample,
    tau_of_t: impl Fn(f64) -> Vec<f64>,
    dt: f64,
    steps: usize,
) -> Vec<Sample> {
    let n = m.n_joints();
    let dim = 3 + 4 + n + 6 + n;
    let pack = |s: &Sample| {
        let mut x = DVector::zeros(dim);
        x.rows_mut(0, 3).copy_from(&s.pose.translation.vector);
        x.rows_mut(3, 4).copy_from(&s.pose.rotation.as_ref().coords);
        x.rows_mut(7, n).copy_from_slice(&s.q);
        x.rows_mut(7 + n, 6).copy_from(&s.twist);
        x.rows_mut(13 + n, n).copy_from_slice(&s.qd);
        x
    };
    let unpack = |x: &DVector<f64>| {
        let quat = nalgebra::Quaternion::new(x[6], x[3], x[4], x[5]);
        Sample {
            pose: Isometry3::from_parts(
                Translation3::new(x[0], x[1], x[2]),
                UnitQuaternion::new_normalize(quat),
            ),
            q: x.rows(7, n).iter().copied().collect(),
            twist: Vector6::from_column_slice(x.rows(7 + n, 6).as_slice()),
            qd: x.rows(13 + n, n).iter().copied().collect(),
        }
    };
    let mut ws = Workspace::new(m);
    let mut deriv = |x: &DVector<f64>, t: f64| {
        let s = unpack(x);
        let tau = tau_of_t(t);
        let (mut a0, mut qdd) = (Vector6::zeros(), vec![0.0; n]);
        ws.aba(m, &s.state(), &tau, &[], &mut a0, &mut qdd).unwrap();
        let w = Vector3::new(s.twist[0], s.twist[1], s.twist[2]);
        let v = Vector3::new(s.twist[3], s.twist[4], s.twist[5]);
        let quat = nalgebra::Quaternion::new(x[6], x[3], x[4], x[5]);
        let qdot = quat * nalgebra::Quaternion::from_imag(w) * 0.5;
        let mut d = DVector::zeros(dim);
        d.rows_mut(0, 3).copy_from(&(s.pose.rotation * v));
        d.rows_mut(3, 4).copy_from(&qdot.coords);
        d.rows_mut(7, n).copy_from_slice(&s.qd);
        d.rows_mut(7 + n, 6).copy_from(&a0);
        d.rows_mut(13 + n, n).copy_from_slice(&qdd);
        d
    };
    let mut x = pack(s0);
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let t = k as f64 * dt;
        let k1 = deriv(&x, t);
        let k2 = deriv(&(&x + &k1 * (dt / 2.0)), t + dt / 2.0);
        let k3 = deriv(&(&x + &k2 * (dt / 2.0)), t + dt / 2.0);
        let k4 = deriv(&(&x + &k3 * dt), t + dt);
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        let norm = x.rows(3, 4).norm();
        x.rows_mut(3, 4).unscale_mut(norm);
        out.push(unpack(&x));
    }
    out
}

#[test]
fn free_floating_momentum_is_conserved_with_joint_torques_and_energy_without() {
    let m = chaser();
    let s0 = Sample {
        pose: Isometry3::from_parts(
            Translation3::new(-15.0, 2.0, 4.0),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        ),
        twist: Vector6::new(0.01, -0.02, 0.015, 0.05, 0.0, -0.02),
        q: vec![0.1, 0.4, -0.2, 1.0, 0.3, -0.5, 0.2],
        qd: vec![0.05, -0.1, 0.08, 0.0, 0.1, -0.05, 0.2],
    };
    let momentum = |s: &Sample| {
        let mut ws = Workspace::new(&m);
        ws.kinematics(&m, &s.state()).unwrap();
        let (p, l) = ws.momentum(&m);
        (p, l, ws.kinetic_energy(&m))
    };
    let (p0, l0, _) = momentum(&s0);
    let torques = |t: f64| {
        let mut tau = vec![0.0; 13];
        // realistic joint torques: a few N·m at the shoulder, less towards the wrist
        let amplitude = [5.0, 5.0, 2.0, 2.0, 0.5, 0.2, 0.05];
        for j in 0..7 {
            tau[6 + j] = amplitude[j] * (0.3 * t + j as f64).sin();
        }
        tau
    };
    let traj = integrate_free_floating(&m, &s0, torques, 1e-3, 20_000);
    let (mut dp, mut dl) = (0.0f64, 0.0f64);
    for s in traj.iter().step_by(500) {
        let (p, l, _) = momentum(s);
        dp = dp.max((p - p0).norm() / p0.norm());
        dl = dl.max((l - l0).norm() / l0.norm());
    }
    eprintln!(
        "20 s with joint torques: max relative drift of linear momentum {dp:.1e}, angular momentum {dl:.1e}"
    );
    // measured: 8e-11 (README)
    assert!(dp <= 3e-10 && dl <= 3e-10, "momentum drift {dp:e} {dl:e}");
    // joints really moved
    assert!((traj.last().unwrap().q[3] - s0.q[3]).abs() > 0.1);
    let (_, _, e0) = momentum(&s0);
    let traj = integrate_free_floating(&m, &s0, |_| vec![0.0; 13], 1e-3, 20_000);
    let mut de = 0.0f64;
    for s in traj.iter().step_by(500) {
        de = de.max((momentum(s).2 - e0).abs() / e0);
    }
    eprintln!("20 s with zero torque: max relative drift of kinetic energy {de:.1e}");
    // measured: 3e-14 (README)
    assert!(de <= 1e-13, "energy drift {de:e}");
}

#[test]
fn free_base_inverse_dynamics_reproduces_forward_dynamics() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    for m in models()
        .into_iter()
        .filter(|m| m.base == BaseKind::Floating)
    {
        let mut ws = Workspace::new(&m);
        for _ in 0..10 {
            let s = random_sample_for(&mut rng, &m);
            let fext = random_fext(&mut rng, &m);
            let wrench = Vector6::from_fn(|_, _| rng.random_range(-3.0..3.0));
            let qdd: Vec<f64> = (0..m.n_joints())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let mut tau = vec![0.0; m.nv()];
            let a0 = ws
                .rnea_free_base(&m, &s.state(), &wrench, &qdd, &fext, &mut tau)
                .unwrap();
            assert_relative_eq!(
                Vector6::from_column_slice(&tau[..6]),
                wrench,
                epsilon = 1e-9
            );
            let (mut a0_fd, mut qdd_fd) = (Vector6::zeros(), vec![0.0; m.n_joints()]);
            ws.aba(&m, &s.state(), &tau, &fext, &mut a0_fd, &mut qdd_fd)
                .unwrap();
            assert_relative_eq!(a0_fd, a0, epsilon = 1e-9);
            for (x, y) in qdd.iter().zip(&qdd_fd) {
                assert!((x - y).abs() < 1e-9, "{x} vs {y}");
            }
        }
    }
}

#[test]
fn convention_converters_round_trip_and_preserve_physics() {
    let m = chaser();
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let s = random_sample(&mut rng, 7);
    let com = m.bodies[0].inertia.com();
    let spart = conventions::to_spart_velocity(&s.pose, &com, &s.twist);
    assert_relative_eq!(
        conventions::from_spart_velocity(&s.pose, &com, &spart),
        s.twist,
        epsilon = 1e-14
    );
    assert_relative_eq!(
        conventions::from_pinocchio(&conventions::to_pinocchio(&s.twist)),
        s.twist
    );
    // SPART's ṙ is the velocity of the base CoM in the world: compare with the point Jacobian
    let mut ws = Workspace::new(&m);
    ws.kinematics(&m, &s.state()).unwrap();
    let mut j = Matrix6xX::zeros(m.nv());
    ws.point_jacobian(&m, 0, &com, &mut j);
    let u = DVector::from_iterator(13, s.twist.iter().chain(s.qd.iter()).copied());
    let v = &j * u;
    assert_relative_eq!(
        Vector3::new(v[3], v[4], v[5]),
        Vector3::new(spart[3], spart[4], spart[5]),
        epsilon = 1e-12
    );
    // a world force at a point: same power on any motion
    let (t, f, p) = (
        Vector3::new(0.1, 0.2, 0.3),
        Vector3::new(1.0, -2.0, 0.5),
        Vector3::new(0.3, 1.0, -2.0),
    );
    let wb = conventions::world_wrench_on_body(&s.pose, &t, &f, &p);
    let vb = ws.body_twist(0);
    let w_world = s.pose.rotation * Vector3::new(vb[0], vb[1], vb[2]);
    let v_at_p = s.pose.rotation * Vector3::new(vb[3], vb[4], vb[5])
        + w_world.cross(&(p - s.pose.translation.vector));
    assert_relative_eq!(
        wb.dot(vb),
        t.dot(&w_world) + f.dot(&v_at_p),
        epsilon = 1e-12
    );
}

/// Setup: random trees and the chaser at random states, kinematics in full and poses only
/// (from a workspace left with another state's kinematics). Expected: every world pose and
/// the point Jacobian bit for bit the same (inverse kinematics relies on it), whatever the
/// rates.
#[test]
fn a_poses_only_pass_gives_the_full_pass_s_poses_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for m in models() {
        let (mut full, mut poses) = (Workspace::new(&m), Workspace::new(&m));
        for _ in 0..10 {
            let s = random_sample_for(&mut rng, &m);
            let other = random_sample_for(&mut rng, &m);
            poses.kinematics(&m, &other.state()).unwrap();
            full.kinematics(&m, &s.state()).unwrap();
            poses.kinematics_poses(&m, &s.state()).unwrap();
            for i in 0..m.bodies.len() {
                assert_eq!(
                    full.world_from_body(i),
                    poses.world_from_body(i),
                    "body {i}"
                );
            }
            let k = m.bodies.len() - 1;
            let (mut ja, mut jb) = (Matrix6xX::zeros(m.nv()), Matrix6xX::zeros(m.nv()));
            let p = Vector3::new(0.1, -0.2, 0.3);
            full.point_jacobian(&m, k, &p, &mut ja);
            poses.point_jacobian(&m, k, &p, &mut jb);
            assert_eq!(ja, jb);
        }
    }
}
