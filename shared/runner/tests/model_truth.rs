//! The model truth (`runner::model_truth`): without noise it is the plant seen through the
//! filter's rigid nominal model, its noise has the filter's process-noise statistics, and
//! against it the filter is consistent (its average NEES in its χ² band), while a filter told a
//! process noise 16 times smaller than the truth's is not.

use smsnav_config::Scenario;
use smsnav_runner::campaign::{Ensemble, SharedTruth};
use smsnav_runner::model_truth::{MODEL_TRUTH_STEP_NS, replace, trajectory};
use smsnav_runner::run::{RunOptions, run_on};

fn scenario(duration_s: f64) -> Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "duration_s = 600.0",
        &format!("duration_s = {duration_s:.1}"),
        1,
    );
    Scenario::from_toml(&text, &path).unwrap()
}

fn scaled_psd(s: &Scenario, k: f64) -> Scenario {
    let mut s = s.clone();
    let q = &mut s.file.filter.process_noise;
    q.base_linear_accel_psd_m2_s3 *= k;
    q.base_angular_accel_psd_rad2_s3 *= k;
    q.ee_linear_accel_psd_m2_s3 *= k;
    q.ee_angular_accel_psd_rad2_s3 *= k;
    s
}

/// Without process noise the model truth is the filter's rigid model driven by the plant's
/// commands and encoders from the plan: it stays with the plant (which adds the joints'
/// flexibility and the calibration errors, ≈ 6 mm at the EE; measured 0.2 mm / 0.045° at the
/// base, 5.9 mm / 0.11° at the EE) to millimetres and hundredths of a degree over 60 s. A
/// transposed rotation or a wrong frame anywhere would put it metres away.
#[test]
fn without_noise_the_model_truth_follows_the_plant() {
    let s = scenario(60.0);
    let plant = SharedTruth::simulate(&s).unwrap();
    let traj = trajectory(&scaled_psd(&s, 0.0), plant.samples()).unwrap();
    let steps_per_sample = (MODEL_TRUTH_STEP_NS / s.truth_period_ns) as usize;
    let (mut worst_base, mut worst_ee) = ([0.0f64; 2], [0.0f64; 2]);
    for (k, x) in traj.iter().enumerate() {
        let (ts, _) = &plant.samples()[k * steps_per_sample];
        assert_eq!(ts.header.t_sim_ns, k as u64 * MODEL_TRUTH_STEP_NS);
        let b = smsnav_nav::body_from_msg(&ts.base).unwrap();
        let e = smsnav_nav::body_from_msg(&ts.ee).unwrap();
        let d = |a: &smsnav_nav::BodyMotion, p: &smsnav_nav::BodyMotion| {
            [
                (a.r_lvlh - p.r_lvlh).norm(),
                a.q_lvlh_from_body
                    .angle_to(&p.q_lvlh_from_body)
                    .to_degrees(),
            ]
        };
        for (w, v) in [
            (&mut worst_base, d(&x.base, &b)),
            (&mut worst_ee, d(&x.ee, &e)),
        ] {
            w[0] = w[0].max(v[0]);
            w[1] = w[1].max(v[1]);
        }
    }
    println!("model truth vs plant over 60 s: base {worst_base:?}, EE {worst_ee:?} (m, deg)");
    assert!(
        worst_base[0] < 2e-3 && worst_base[1] < 0.1,
        "{worst_base:?}"
    );
    assert!(worst_ee[0] < 15e-3 && worst_ee[1] < 0.2, "{worst_ee:?}");
}

/// The noise of the model truth is the filter's: over 20 s, the spread of 200 trajectories
/// about the noise-free one has, per axis, the variances of white accelerations of the
/// scenario's PSDs (`q T³/3` for attitude and position, `q T` for rate and velocity), within
/// the sampling error of 200 draws.
#[test]
fn the_model_truth_noise_has_the_filters_statistics() {
    let s = scenario(20.0);
    let plant = SharedTruth::simulate(&s).unwrap();
    let free = *trajectory(&scaled_psd(&s, 0.0), plant.samples())
        .unwrap()
        .last()
        .unwrap();
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    let n = 200;
    let mut sum2 = [0.0f64; 24];
    for seed in 0..n {
        let mut sk = s.clone();
        sk.file.run.seed = 1000 + seed;
        let end = *trajectory(&sk, plant.samples()).unwrap().last().unwrap();
        let e = end.error_from(&free, &grp);
        for i in 0..24 {
            sum2[i] += e[i] * e[i];
        }
    }
    let q = &s.file.filter.process_noise;
    let t = 20.0f64;
    let per_block = |psd: f64| {
        [
            psd * t.powi(3) / 3.0,
            psd * t.powi(3) / 3.0,
            psd * t,
            psd * t,
        ]
    };
    let [ba, _, br, _] = per_block(q.base_angular_accel_psd_rad2_s3);
    let [bp, _, bv, _] = per_block(q.base_linear_accel_psd_m2_s3);
    let [ea, _, er, _] = per_block(q.ee_angular_accel_psd_rad2_s3);
    let [ep, _, ev, _] = per_block(q.ee_linear_accel_psd_m2_s3);
    let expected: Vec<f64> = [ba, bp, br, bv, ea, ep, er, ev]
        .iter()
        .flat_map(|v| [*v; 3])
        .collect();
    for i in 0..24 {
        let ratio = sum2[i] / n as f64 / expected[i];
        println!("state {i}: variance / expected = {ratio:.3}");
        // 200 draws: the ratio's sampling σ is 0.1
        assert!((0.65..1.35).contains(&ratio), "state {i}: {ratio}");
    }
}

/// The share of estimate times after 30 s at which the average NEES of `runs` runs against the
/// model truth (its PSDs the filter's × `truth_psd_scale`) is inside its 95 % band.
fn share_in_band(runs: u64, truth_psd_scale: f64) -> (f64, f64) {
    let s = scenario(120.0);
    let plant = SharedTruth::simulate(&s).unwrap();
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    let mut ens = Ensemble::default();
    for k in 0..runs {
        let mut sk = s.clone();
        sk.file.run.seed = 500 + k;
        let truth = replace(&scaled_psd(&sk, truth_psd_scale), plant.samples()).unwrap();
        let opts = RunOptions {
            run_index: k,
            ..RunOptions::default()
        };
        let items = truth.iter().map(|(t, c)| Ok((*t, *c, None)));
        let out = run_on(&sk, &opts, items, std::time::Instant::now()).unwrap();
        let mut one = Ensemble::default();
        one.add(&out, &grp).unwrap();
        ens.merge(&one).unwrap();
    }
    let steps: Vec<_> = ens
        .steps()
        .into_iter()
        .filter(|st| st.t_ns >= 30_000_000_000)
        .collect();
    let inside = steps
        .iter()
        .filter(|st| (st.nees_band[0]..=st.nees_band[1]).contains(&st.nees))
        .count();
    let mean = steps.iter().map(|st| st.nees).sum::<f64>() / steps.len() as f64;
    (inside as f64 / steps.len() as f64, mean)
}

/// Against its own model the filter is consistent: 12 runs of 120 s, the average NEES inside
/// its χ² 95 % band at most times (a consistent filter: ≈ 95 %). The same check fails for a
/// filter whose process noise is 16 times smaller than the truth's (over-confident): the test
/// can tell.
#[test]
fn against_its_own_model_the_filter_is_consistent() {
    let (share, mean) = share_in_band(12, 1.0);
    println!("design model: NEES inside its band {share:.3}, mean {mean:.2}");
    assert!(share > 0.8, "{share}");
    assert!((21.0..27.0).contains(&mean), "{mean}");
    let (share16, mean16) = share_in_band(12, 16.0);
    println!("truth noise 16× the filter's: NEES inside its band {share16:.3}, mean {mean16:.2}");
    assert!(share16 < 0.3 && mean16 > 30.0, "{share16} {mean16}");
}
