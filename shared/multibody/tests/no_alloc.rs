//! The hot paths allocate nothing: forward and inverse dynamics, kinematics, Jacobians.
//! A counting global allocator sees every allocation of the test's own thread (the harness's
//! other threads may allocate meanwhile, e.g. on a loaded machine: they are not counted).

use nalgebra::{DMatrix, Isometry3, Matrix6xX, Vector3, Vector6};
use smsnav_multibody::{BaseKind, Force, Model, State, Workspace};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (const-initialized: no allocation).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn dynamics_calls_do_not_allocate() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/robots/chaser.urdf");
    let m = Model::from_urdf_file(&path, BaseKind::Floating).unwrap();
    let mut ws = Workspace::new(&m);
    let pose = Isometry3::translation(-15.0, 2.0, 3.0);
    let twist = Vector6::new(0.01, 0.02, -0.01, 0.1, 0.0, 0.05);
    let (q, qd) = (vec![0.3; 7], vec![0.1; 7]);
    let st = State {
        base_pose: &pose,
        base_twist: &twist,
        q: &q,
        qd: &qd,
    };
    let tau = vec![1.0; 13];
    let fext = vec![Force::new(0.1, 0.0, 0.0, 1.0, 0.0, 0.0); m.bodies.len()];
    let (mut a0, mut qdd, mut tau_out) = (Vector6::zeros(), vec![0.0; 7], vec![0.0; 13]);
    let mut h = DMatrix::zeros(13, 13);
    let mut j = Matrix6xX::zeros(13);
    let p = Vector3::new(0.0, 0.0, 0.1);
    COUNTED.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..10 {
        ws.aba(&m, &st, &tau, &fext, &mut a0, &mut qdd).unwrap();
        ws.aba(&m, &st, &tau, &[], &mut a0, &mut qdd).unwrap();
        ws.rnea(&m, &st, &a0, &qdd, &fext, &mut tau_out).unwrap();
        ws.rnea_free_base(&m, &st, &Force::zeros(), &qdd, &[], &mut tau_out)
            .unwrap();
        ws.crba(&m, &st, &mut h).unwrap();
        ws.bias_forces(&m, &st, &mut tau_out).unwrap();
        ws.kinematics(&m, &st).unwrap();
        ws.point_jacobian(&m, 7, &p, &mut j);
        ws.body_jacobian(&m, 7, &mut j);
        let _ = ws.point_bias_acceleration(&m, 7, &p);
        let _ = ws.momentum(&m);
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "{} allocations in the dynamics calls",
        after - before
    );
    // the counter works: an allocation is seen
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > after, "{v:?}");
}
