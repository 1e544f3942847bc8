//! The bounds of `nav::bound` on the default scenario and their building blocks against
//! analytic values.

use nalgebra::{DMatrix, Matrix3, Rotation3, UnitQuaternion, Vector3};
use smsnav_config::{ProcessModel, Scenario};
use smsnav_nav::bound::{pixel_jacobian, transition};
use smsnav_nav::inputs::Inputs;
use smsnav_nav::measurement::FeatureId;
use smsnav_nav::{BodyMotion, NavState};
use smsnav_runner::{RunOptions, initial_filter, run, summarize};

fn scenario() -> Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    Scenario::load(&path).unwrap()
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    v.cross_matrix()
}

/// A state with fast rates (0.2–0.3 rad/s), so that a transposed rotation or a rate error in
/// the wrong frame shows in the transition.
fn fast_state() -> NavState {
    let b = BodyMotion {
        q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        r_lvlh: Vector3::new(-15.0, 2.0, 4.0),
        omega_body: Vector3::new(0.2, -0.1, 0.15),
        v_lvlh: Vector3::new(0.01, 0.0, -0.02),
    };
    let e = BodyMotion {
        q_lvlh_from_body: UnitQuaternion::from_euler_angles(-1.0, 0.4, 0.2),
        r_lvlh: Vector3::new(-12.0, 2.5, 3.0),
        omega_body: Vector3::new(-0.1, 0.25, 0.05),
        v_lvlh: Vector3::new(-0.02, 0.01, 0.0),
    };
    NavState { base: b, ee: e }
}

/// Setup: the constant-velocity process model (rates constant in body axes, velocities
/// constant in LVLH), whose transition is known in closed form: per body, position
/// `δr' = δr + t δv` (LVLH), attitude `δθ' = R(ωt)ᵀ δθ + t J_r(ωt) δω` (body-frame error, `J_r`
/// the right Jacobian of SO(3)), rates and velocities unchanged. Expected: the bound's
/// numerical `F` over one 1 s step equals it to 1e-5 (RK4's error at ωh = 0.3); a
/// transposed rotation would miss by ≈ 0.3.
#[test]
fn the_numerical_transition_matches_the_constant_velocity_model_in_closed_form() {
    let mut s = scenario();
    s.file.filter.process_model = ProcessModel::ConstantVelocity;
    let mut f = initial_filter(&s, 0).unwrap();
    let x = fast_state();
    let dt = 1.0;
    let (phi, _) = transition(&mut f, &x, 0, 1_000_000_000, &Inputs::new(s.n_joints)).unwrap();
    let mut want = DMatrix::<f64>::identity(24, 24);
    for (k, b) in [x.base, x.ee].iter().enumerate() {
        let o = 12 * k;
        let phi_v = b.omega_body * dt;
        let a = phi_v.norm();
        let sk = skew(&phi_v);
        let jr = Matrix3::identity() - sk * ((1.0 - a.cos()) / (a * a))
            + sk * sk * ((a - a.sin()) / (a * a * a));
        let rt = Rotation3::new(phi_v).matrix().transpose();
        let jt = jr * dt;
        for i in 0..3 {
            for j in 0..3 {
                want[(o + i, o + j)] = rt[(i, j)];
                want[(o + i, o + 6 + j)] = jt[(i, j)];
            }
            want[(o + 3 + i, o + 9 + i)] = dt;
        }
    }
    let err = (&phi - &want).abs().max();
    assert!(err < 1e-5, "F differs by {err:e}:\n{phi}\nwant\n{want}");
}

/// Setup: the pixel Jacobian of one marker in each camera at the planned initial state.
/// Expected: the bound's numerical `H` equals the analytic chain `∂(u,v)/∂p_cam ·
/// ∂p_cam/∂(δθ, δr)` with `∂p_cam/∂δθ = R_cam←body [p_body×]` (body-frame attitude error) and
/// `∂p_cam/∂δr = −R_cam←lvlh` (LVLH position error), zero for rates, velocities and the other
/// body, to 1e-6 relative.
#[test]
fn the_numerical_pixel_jacobian_matches_the_analytic_chain() {
    let s = scenario();
    let f = initial_filter(&s, 0).unwrap();
    let x = smsnav_runner::planned_initial_state(&s).unwrap();
    let model = f.model();
    let t_s = 10.0;
    // a marker in front of each camera (the one with the largest depth)
    for c in 0..2usize {
        let cam = model.camera_pose(&x, c);
        let id = (0..model.markers.len() as u32)
            .filter(|id| model.markers[*id as usize].is_some())
            .max_by(|a, b| {
                let z = |id: u32| {
                    (cam.inverse() * nalgebra::Point3::from(model.marker_lvlh(id, t_s).unwrap())).z
                };
                z(*a).total_cmp(&z(*b))
            })
            .unwrap();
        let feature = [FeatureId {
            camera: c as u32,
            marker: id,
        }];
        let h = pixel_jacobian(&f, &x, t_s, &feature);
        let body = if c == 0 { &x.base } else { &x.ee };
        let m = model.marker_lvlh(id, t_s).unwrap();
        let p_body = body.q_lvlh_from_body.inverse() * (m - body.r_lvlh);
        let mount = model.cam_mounts[c];
        let r_cb = mount.rotation.inverse().to_rotation_matrix().into_inner();
        let p_cam = mount.inverse() * nalgebra::Point3::from(p_body);
        assert!(p_cam.z > 1.0, "marker {id} in front of camera {c}");
        let r_cl = r_cb
            * body
                .q_lvlh_from_body
                .inverse()
                .to_rotation_matrix()
                .into_inner();
        let jp = model.intrinsics[c].jacobian(&p_cam.coords);
        let d_att = jp * r_cb * skew(&p_body);
        let d_pos = -jp * r_cl;
        let mut want = DMatrix::<f64>::zeros(2, 24);
        let o = 12 * c;
        for i in 0..2 {
            for j in 0..3 {
                want[(i, o + j)] = d_att[(i, j)];
                want[(i, o + 3 + j)] = d_pos[(i, j)];
            }
        }
        let err = (&h - &want).abs().max() / want.abs().max();
        assert!(
            err < 1e-6,
            "camera {c}: H differs by {err:e}:\n{h}\nwant\n{want}"
        );
    }
}

/// Setup: the default scenario with the bounds. Expected:
/// - with each body's error propagated on its own (each body's initial pose and twist
///   unknown, seen by its own camera), the zero-noise limit reproduces the reviewer's
///   independent computation (last-200 s RMS base 6.4 mm / 0.031°, EE 2.1 mm / 0.014°) within
///   10 %;
/// - (a), the same limit with the filter's own coupling of the bodies (the EE's acceleration is
///   computed from the base's state and the joints, so the EE camera informs the base and the
///   base's uncertainty enters the EE's motion), is lower for the base and higher for the EE;
///   computed the batch way (one long propagation, initial-state information) it agrees with
///   the recursion to 5 %;
/// - (b), with the arm's 28 calibration parameters unknown, is no lower than (a), and (c), the
///   bound of the filter's assumed noise, lies above both;
/// - the filter is above (b) (a bound it beat would be none).
#[test]
fn the_information_limit_reproduces_the_independent_figure_two_ways() {
    let s = scenario();
    let out = run(
        &s,
        &RunOptions {
            bound: true,
            ..RunOptions::default()
        },
    )
    .unwrap();
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    let m = summarize(&out, &grp);
    let b = m.bound.clone().expect("bounds");
    eprintln!("{}", serde_json::to_string_pretty(&b).unwrap());
    let near = |x: f64, want: f64| (x / want - 1.0).abs() <= 0.10;
    assert!(
        near(b.independent_base[0], 6.4),
        "base {:?}",
        b.independent_base
    );
    assert!(
        near(b.independent_base[1], 0.031),
        "base {:?}",
        b.independent_base
    );
    assert!(near(b.independent_ee[0], 2.1), "EE {:?}", b.independent_ee);
    assert!(
        near(b.independent_ee[1], 0.014),
        "EE {:?}",
        b.independent_ee
    );
    for k in 0..2 {
        assert!(b.limit_base[k] < 0.9 * b.independent_base[k], "{b:?}");
        assert!(b.limit_ee[k] > 1.1 * b.independent_ee[k], "{b:?}");
    }
    for r in b.limit_batch_over_recursive {
        assert!((r - 1.0).abs() < 0.05, "{:?}", b.limit_batch_over_recursive);
    }
    let pairs = [
        (b.limit_base, b.learn_base, b.filter_noise_base),
        (b.limit_ee, b.learn_ee, b.filter_noise_ee),
    ];
    for (a, l, c) in pairs {
        for k in 0..2 {
            assert!(l[k] >= a[k] * 0.999, "(b) {l:?} below (a) {a:?}");
            assert!(c[k] > l[k], "(c) {c:?} not above (b) {l:?}");
        }
    }
    for e in b.efficiency {
        assert!(e > 1.0, "efficiency against (b) {:?}", b.efficiency);
    }
    // the calibration is learned: zero offsets and joint origins end below their prior σ
    let [zero, origin, _] = b.learn_param_sigma_over_prior;
    assert!(
        zero < 0.5 && origin < 0.5,
        "{:?}",
        b.learn_param_sigma_over_prior
    );
}

/// Setup: the bounds with the constant-velocity process model, in which the arm's calibration
/// moves nothing (its columns of `F` are zero). Expected: the limit with the calibration unknown
/// equals the information limit to 1e-9, and every calibration parameter keeps its prior σ;
/// with the dynamics model (the default run of the test above) they are learned (σ below the
/// prior), so the augmentation is neither dropped nor inert.
#[test]
fn calibration_parameters_that_move_nothing_change_no_bound() {
    let s = scenario();
    let out = run(
        &s,
        &RunOptions {
            bound: true,
            process_model: Some(ProcessModel::ConstantVelocity),
            psd: Some([1e-6, 1e-8, 1e-6, 1e-8]),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let b = out.bounds.as_ref().expect("bounds");
    for (a, l) in b.limit.iter().zip(&b.learn) {
        let d = (a.p - l.p).abs().max() / a.p.abs().max();
        assert!(d < 1e-9, "t {} ns: (b) differs from (a) by {d:e}", a.t_ns);
    }
    let last = b.learn.last().unwrap();
    for ((name, prior), s) in b.learn_params.iter().zip(&last.param_sigma) {
        assert!(
            (s / prior - 1.0).abs() < 1e-9,
            "{name}: {s} vs prior {prior}"
        );
    }
}

/// Setup: the default scenario with the estimating calibrated filter and its bounds.
/// Expected:
/// - its own structure's limits (`nav::bound::KinematicBounds`: EE = base ∘ arm(encoders,
///   calibration)), computed the recursive and the batch way, agree to 2 %;
/// - with the calibration known the limit is below the paper structure's information limit
///   (the encoders carry each camera's information to the other body), and with it unknown
///   (the calibrated filter's (b)) no lower than known and below the paper structure's (b);
/// - the filter lies above its (b) (a bound it beat would be none), and (b) learns the
///   calibration (σ below the prior at the end);
/// - the efficient estimator on the run's own draw (`nav::bound::Realized`: the same pixel
///   noise and initial error through the linearization at the truth) agrees between its
///   recursive and batch computations to 2 %, its errors are of the bound's size (0.3–3×: one
///   draw), and the same estimator with the filter's own process noise makes the filter's
///   errors frame by frame: their difference (the model mismatch's part) is under 0.3 of the
///   filter's RMS for every pose (a wrong sign or frame of the pixel noise would make it ≈ 1.4).
#[test]
fn the_calibrated_structure_s_limit_holds_two_ways_and_lies_below_the_filter() {
    let s = scenario();
    let out = run(
        &s,
        &RunOptions {
            bound: true,
            calibration: Some(smsnav_config::CalibrationMode::Estimate),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    let b = summarize(&out, &grp).bound.expect("bounds");
    let k = b
        .kinematic
        .clone()
        .expect("the calibrated structure's bounds");
    eprintln!("{}", serde_json::to_string_pretty(&k).unwrap());
    for r in k.batch_over_recursive {
        assert!((r - 1.0).abs() < 0.02, "{:?}", k.batch_over_recursive);
    }
    let pairs = [
        (k.known_base, k.learn_base, b.limit_base, b.learn_base),
        (k.known_ee, k.learn_ee, b.limit_ee, b.learn_ee),
    ];
    for (known, learn, paper_limit, paper_learn) in pairs {
        for i in 0..2 {
            assert!(known[i] < paper_limit[i], "{known:?} vs {paper_limit:?}");
            assert!(learn[i] >= known[i] * 0.999, "{learn:?} below {known:?}");
            assert!(learn[i] < paper_learn[i], "{learn:?} vs {paper_learn:?}");
        }
    }
    for e in k.efficiency {
        assert!(e > 1.0, "efficiency against (b) {:?}", k.efficiency);
    }
    let [zero, origin, _] = k.param_sigma_over_prior;
    assert!(zero < 0.5 && origin < 0.9, "{:?}", k.param_sigma_over_prior);
    let r = k
        .realized
        .expect("the measured pixels are known in-process");
    for x in r.batch_over_recursive {
        assert!((x - 1.0).abs() < 0.02, "{:?}", r.batch_over_recursive);
    }
    for x in r.draw_over_bound {
        assert!((0.3..3.0).contains(&x), "{:?}", r.draw_over_bound);
    }
    let filter = summarize(&out, &grp);
    let parts = [
        (
            r.mismatch_base,
            filter.base.rms_position_mm,
            filter.base.rms_attitude_deg,
        ),
        (
            r.mismatch_ee,
            filter.ee.rms_position_mm,
            filter.ee.rms_attitude_deg,
        ),
    ];
    for (m, pos, att) in parts {
        assert!(
            m[0] < 0.3 * pos && m[1] < 0.3 * att,
            "{m:?} against {pos} mm {att}°"
        );
    }
}

/// Setup: the realistic scenario (camera mounts off nominal) with the estimating filter and its
/// camera mount states, and its bounds. Expected: the calibrated structure's (b) has the 40
/// parameters (arm, then mounts) and lies above the same truth's (b) without mount states
/// (the mounts' unknowns can only lose information: the mount rotations' prior dominates the
/// attitudes), the known-calibration limit is the same for both to 2 % (without mount states
/// it is linearized with the nominal mounts), and the paper-structure
/// bounds still run (with the paper filter's settings).
#[test]
fn unknown_camera_mounts_raise_the_calibrated_structure_s_limit() {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/realistic.toml");
    let base = Scenario::load(&path).unwrap();
    let grp = smsnav_geometry::Grp::new(base.file.filter.grp_a, base.file.filter.grp_f).unwrap();
    let figures = |mounts: bool| {
        let mut s = base.clone();
        s.file.filter.camera_mount_states = mounts;
        let out = run(
            &s,
            &RunOptions {
                bound: true,
                calibration: Some(smsnav_config::CalibrationMode::Estimate),
                ..RunOptions::default()
            },
        )
        .unwrap();
        let n = out
            .bounds
            .as_ref()
            .unwrap()
            .kinematic
            .as_ref()
            .unwrap()
            .learn[0]
            .param_sigma
            .len();
        let b = summarize(&out, &grp).bound.expect("bounds");
        (n, b.kinematic.expect("kinematic"), b.limit_base)
    };
    let (n0, without, paper0) = figures(false);
    let (n1, with, paper1) = figures(true);
    eprintln!("without mounts {without:?}\nwith mounts {with:?}");
    assert_eq!((n0, n1), (28, 40));
    assert_eq!(paper0, paper1);
    for k in 0..2 {
        assert!((with.known_base[k] / without.known_base[k] - 1.0).abs() < 0.02);
        assert!(with.learn_base[k] > without.learn_base[k]);
        assert!(with.learn_ee[k] > without.learn_ee[k]);
    }
    assert!(with.learn_base[1] > 2.0 * without.learn_base[1]);
}
