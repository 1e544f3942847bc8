//! `Filter::step` on a synthetic problem whose model is exact: both bodies move as the
//! constant-velocity process model says (the truth is the filter's own propagation, no process
//! noise), the cameras see every marker in front of them with 1 px of noise, and the initial
//! attitude errors are degrees. What is left are the filter's own approximations: the
//! unscented transform, the GRP chart, the errors about propagated point 0 and the
//! multiplicative reset. A Monte-Carlo average NEES in its χ² band checks them together.

use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use smsnav_config::{ProcessModel, Scenario};
use smsnav_msgs::Feature;
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::inputs::Inputs;
use smsnav_nav::state::ErrorVec;
use smsnav_nav::usque::{FilterConfig, Mat24, Psd, Z_975, chi2_quantile, process_noise24};
use smsnav_nav::{BodyMotion, Filter, NavState};
use std::sync::Arc;

fn scenario() -> Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let mut s = Scenario::load(&path).unwrap();
    s.file.filter.process_model = ProcessModel::ConstantVelocity;
    s
}

/// A body at `r` (LVLH) whose camera `c` looks at the target (the LVLH origin).
fn pointed(model: &NavModel, c: usize, r: Vector3<f64>, w: Vector3<f64>) -> BodyMotion {
    let z = -r.normalize();
    let up = Vector3::z().cross(&z).normalize();
    let y = z.cross(&up);
    let q_cam = UnitQuaternion::from_basis_unchecked(&[y.cross(&z), y, z]);
    BodyMotion {
        q_lvlh_from_body: q_cam * model.cam_mounts[c].rotation.inverse(),
        r_lvlh: r,
        omega_body: w,
        v_lvlh: Vector3::new(1e-3, -5e-4, 2e-4),
    }
}

/// The features of `x` at `t_s`: every marker in front of a camera and inside its image, its
/// predicted pixel plus N(0, σ²).
fn features(model: &NavModel, x: &NavState, t_s: f64, rng: &mut impl rand::Rng) -> Vec<Feature> {
    let mut out = Vec::new();
    for c in 0..2 {
        let cam = model.camera_pose(x, c).inverse();
        let noise = Normal::new(0.0, model.pixel_sigma_px[c]).unwrap();
        for id in 0..model.markers.len() as u32 {
            let Some(m) = model.marker_lvlh(id, t_s) else {
                continue;
            };
            let p = cam * Point3::from(m);
            let Some(uv) = model.intrinsics[c].project(&p.coords) else {
                continue;
            };
            if p.z < 1.0 || !model.intrinsics[c].inside(&uv, 10.0) {
                continue;
            }
            let uv = uv + Vector2::new(noise.sample(rng), noise.sample(rng));
            out.push(Feature {
                camera: c as u32,
                marker_id: id,
                u_px: uv.x,
                v_px: uv.y,
                cov_px2: [0.0; 3],
            });
        }
    }
    out
}

/// Per update time, the NEES averaged over `runs` runs whose initial error is drawn with
/// `truth_scale` × the filter's prior σ (1: the filter's prior is right).
/// `truth_psd`: white accelerations driving the truth (`None`: none), drawn per second from
/// their exact discretization and added with `⊞`; `filter_psd`: what the filter assumes.
fn average_nees(
    runs: usize,
    seconds: u64,
    truth_scale: f64,
    truth_psd: Option<Psd>,
    filter_psd: Psd,
) -> (Vec<f64>, usize) {
    let s = scenario();
    let mut cfg = FilterConfig::from_scenario(&s).unwrap();
    cfg.psd = filter_psd;
    cfg.gate_chi2 = 0.0;
    let grp = cfg.grp;
    let model = Arc::new(NavModel::new(&s, cfg.step_ns / 2).unwrap());
    let centre = NavState {
        base: pointed(
            &model,
            0,
            Vector3::new(-15.0, 1.0, 2.0),
            Vector3::new(1e-3, -2e-3, 5e-4),
        ),
        ee: pointed(
            &model,
            1,
            Vector3::new(-4.0, -0.5, 0.8),
            Vector3::new(-2e-3, 1e-3, 1e-3),
        ),
    };
    // degrees of attitude error, centimetres, 0.05°/s, mm/s
    let sigma: [f64; 12] = std::array::from_fn(|i| match i {
        0..3 => 5f64.to_radians(),
        3..6 => 0.02,
        6..9 => 0.05f64.to_radians(),
        _ => 2e-3,
    });
    let p0 = Mat24::from_diagonal(&nalgebra::SVector::<f64, 24>::from_fn(|i, _| {
        sigma[i % 12].powi(2)
    }));
    let mut sums = vec![0.0; seconds as usize];
    let mut repairs = 0;
    for run in 0..runs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run as u64);
        let n01 = Normal::new(0.0, 1.0).unwrap();
        let e0 = ErrorVec::from_fn(|i, _| truth_scale * sigma[i % 12] * n01.sample(&mut rng));
        // the estimate starts at the centre; the truth is the centre moved by the error
        let mut truth = [centre.perturbed(&grp, &e0)];
        let mut filter = Filter::new(cfg.clone(), model.clone(), 0, centre, &p0);
        let mut propagator = Filter::new(cfg.clone(), model.clone(), 0, centre, &p0);
        let inputs = Inputs::new(s.n_joints);
        let mut out = Vec::new();
        for k in 0..seconds {
            let (t0, t1) = (k * 1_000_000_000, (k + 1) * 1_000_000_000);
            propagator
                .propagate_states(&mut truth, t0, t1, &inputs)
                .unwrap();
            if let Some(q) = &truth_psd {
                let l = process_noise24(q, 1.0, &grp).cholesky().unwrap().l();
                let w = l * ErrorVec::from_fn(|_, _| n01.sample(&mut rng));
                truth[0] = truth[0].perturbed(&grp, &w);
            }
            let f = features(&model, &truth[0], t1 as f64 * 1e-9, &mut rng);
            out.clear();
            let report = filter.step(t1, &inputs, &f, &mut out).unwrap();
            repairs += usize::from(report.repaired);
            let e = truth[0].error_from(filter.state(), &grp);
            let p = filter.covariance24();
            sums[k as usize] += e.dot(&p.cholesky().expect("P positive").solve(&e));
        }
    }
    (sums.iter().map(|x| x / runs as f64).collect(), repairs)
}

/// The 95 % band of the NEES of 24 states averaged over `runs` runs: χ²(24·runs)/runs.
fn nees_band(runs: usize) -> [f64; 2] {
    let dof = 24.0 * runs as f64;
    [-Z_975, Z_975].map(|z| chi2_quantile(dof, z) / runs as f64)
}

/// Process noise small enough to change nothing (the truth has none).
const TINY: Psd = Psd {
    base_lin: 1e-14,
    base_ang: 1e-16,
    ee_lin: 1e-14,
    ee_ang: 1e-16,
};

/// Setup: 40 runs of 60 s, initial attitude errors of 5° per axis drawn from the filter's own
/// prior, the exact model. Expected: the run-averaged NEES inside its 95 % χ² band
/// (χ²(24·40)/40) on ≥ 85 % of the updates, no covariance repair; with the initial errors drawn
/// 3× wider than the prior says, the first updates lie above the band (the check can fail).
#[test]
fn the_filter_is_consistent_on_an_exact_model_with_degrees_of_attitude_error() {
    let runs = 40;
    let band = nees_band(runs);
    let (nees, repairs) = average_nees(runs, 60, 1.0, None, TINY);
    let inside = nees
        .iter()
        .filter(|x| **x >= band[0] && **x <= band[1])
        .count();
    eprintln!("average NEES per update {nees:.2?}, band {band:.2?}, inside {inside}/60");
    assert_eq!(repairs, 0);
    assert!(
        inside as f64 >= 0.85 * nees.len() as f64,
        "{nees:?} band {band:?}"
    );
    let (wide, _) = average_nees(runs, 5, 3.0, None, TINY);
    eprintln!("initial errors 3× the prior: {wide:.1?}");
    assert!(wide.iter().all(|x| *x > band[1]), "{wide:?} band {band:?}");
}

/// Setup: as above, the truth driven by white accelerations (1e-6 m²/s³, 1e-8 rad²/s³: 1 mm/s
/// and 0.006°/s of velocity and rate noise per second, comparable to the filter's own
/// uncertainty), the filter told the same PSDs. Expected: the run-averaged NEES inside its band
/// on ≥ 85 % of the updates (measured 58 of 60); a filter told a tenth of them lies above the
/// band on most updates (59 of 60). Not a sharp check of where Q enters the update: with the
/// update on the propagated points (no Q in the measurement's moments) 54 of 60 are inside,
/// and 100× more noise walks the cameras off the target before it tells them apart.
#[test]
fn the_filter_is_consistent_when_the_truth_is_driven_by_its_process_noise() {
    let runs = 40;
    let band = nees_band(runs);
    let q = Psd {
        base_lin: 1e-6,
        base_ang: 1e-8,
        ee_lin: 1e-6,
        ee_ang: 1e-8,
    };
    let inside = |v: &[f64]| {
        v.iter()
            .filter(|x| **x >= band[0] && **x <= band[1])
            .count()
    };
    let (nees, repairs) = average_nees(runs, 60, 1.0, Some(q), q);
    eprintln!(
        "driven truth: average NEES {nees:.2?}, band {band:.2?}, inside {}/60",
        inside(&nees)
    );
    assert_eq!(repairs, 0);
    assert!(
        inside(&nees) as f64 >= 0.85 * nees.len() as f64,
        "{nees:?} band {band:?}"
    );
    let tenth = Psd {
        base_lin: q.base_lin / 10.0,
        base_ang: q.base_ang / 10.0,
        ee_lin: q.ee_lin / 10.0,
        ee_ang: q.ee_ang / 10.0,
    };
    let (low, _) = average_nees(runs, 60, 1.0, Some(q), tenth);
    let above = low.iter().filter(|x| **x > band[1]).count();
    eprintln!("filter told a tenth: {low:.1?}, above the band {above}/60");
    assert!(
        above as f64 >= 0.8 * low.len() as f64,
        "{low:?} band {band:?}"
    );
}
