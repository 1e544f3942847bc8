//! Multibody benchmarks: forward dynamics (ABA), inverse dynamics (RNEA), inertia matrix (CRBA)
//! and a frame Jacobian with its bias acceleration, for the chaser (floating base) and a public
//! 7-DOF arm (panda, fixed base; its URDF path from `SMSNAV_PANDA_URDF`, set by
//! scripts/bench-multibody.sh, which also runs Pinocchio on the same cases).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6};
use smsnav_multibody::{BaseKind, Model, State, Workspace};
use std::hint::black_box;
use std::path::PathBuf;

struct Case {
    pose: Isometry3<f64>,
    twist: Vector6<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    qdd: Vec<f64>,
}

fn cases(m: &Model) -> Vec<Case> {
    // deterministic pseudo-random states (a small LCG keeps the bench free of extra deps)
    let mut s = 0x2545F4914F6CDD1Du64;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..64)
        .map(|_| Case {
            pose: Isometry3::from_parts(
                Translation3::new(r() * 20.0, r() * 20.0, r() * 20.0),
                UnitQuaternion::from_euler_angles(r() * 3.0, r(), r() * 3.0),
            ),
            twist: Vector6::from_fn(|_, _| r() * 0.5),
            q: (0..m.n_joints()).map(|_| r()).collect(),
            qd: (0..m.n_joints()).map(|_| r() * 0.5).collect(),
            tau: (0..m.nv()).map(|_| r() * 5.0).collect(),
            qdd: (0..m.n_joints()).map(|_| r()).collect(),
        })
        .collect()
}

fn st(k: &Case) -> State<'_> {
    State {
        base_pose: &k.pose,
        base_twist: &k.twist,
        q: &k.q,
        qd: &k.qd,
    }
}

fn bench_model(c: &mut Criterion, label: &str, m: &Model, frame: &str) {
    let cs = cases(m);
    let mut ws = Workspace::new(m);
    let (mut a0, mut qdd) = (Vector6::zeros(), vec![0.0; m.n_joints()]);
    let mut tau = vec![0.0; m.nv()];
    let mut h = DMatrix::zeros(m.nv(), m.nv());
    let mut j = Matrix6xX::zeros(m.nv());
    let f = &m.frames[m.frame_index(frame).expect("frame")];
    let (body, point): (usize, Vector3<f64>) = (f.body, f.body_from_frame.translation.vector);
    let mut i = 0usize;
    c.bench_function(&format!("{label} aba"), |b| {
        b.iter(|| {
            let k = &cs[i % cs.len()];
            i += 1;
            ws.aba(m, &st(k), &k.tau, &[], &mut a0, &mut qdd).unwrap();
            black_box(qdd[0])
        })
    });
    c.bench_function(&format!("{label} rnea"), |b| {
        b.iter(|| {
            let k = &cs[i % cs.len()];
            i += 1;
            ws.rnea(m, &st(k), &Vector6::zeros(), &k.qdd, &[], &mut tau)
                .unwrap();
            black_box(tau[0])
        })
    });
    c.bench_function(&format!("{label} crba"), |b| {
        b.iter(|| {
            let k = &cs[i % cs.len()];
            i += 1;
            ws.crba(m, &st(k), &mut h).unwrap();
            black_box(h[(0, 0)])
        })
    });
    c.bench_function(&format!("{label} jacobian+jdot_u"), |b| {
        b.iter(|| {
            let k = &cs[i % cs.len()];
            i += 1;
            ws.kinematics(m, &st(k)).unwrap();
            ws.point_jacobian(m, body, &point, &mut j);
            let a = ws.point_bias_acceleration(m, body, &point);
            black_box(j[(0, 0)] + a[3])
        })
    });
}

fn bench(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let chaser =
        Model::from_urdf_file(&root.join("configs/robots/chaser.urdf"), BaseKind::Floating)
            .unwrap();
    bench_model(c, "chaser-floating", &chaser, "tool0");
    match std::env::var_os("SMSNAV_PANDA_URDF") {
        Some(p) => {
            let panda = Model::from_urdf_file(&PathBuf::from(p), BaseKind::Fixed).unwrap();
            bench_model(c, "panda-fixed", &panda, "panda_hand_tcp");
        }
        None => eprintln!(
            "SMSNAV_PANDA_URDF not set: skipping the panda cases (scripts/bench-multibody.sh sets it)"
        ),
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
