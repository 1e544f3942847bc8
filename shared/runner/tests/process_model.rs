//! The filter's process model along the truth: propagate the true initial state with the
//! commands and the encoders, without measurements, and compare with the truth.

use smsnav_msgs::FLAG_END_OF_RUN;
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::estimator::Output;
use smsnav_nav::usque::{FilterConfig, Mat24};
use smsnav_nav::{Estimator, Filter, NavState};
use smsnav_pipeline::EncoderStep;
use smsnav_pipeline::truth::TruthRun;
use smsnav_runner::run::truth_state;
use std::sync::Arc;

fn scenario() -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    smsnav_config::Scenario::load(&path).unwrap()
}

/// Propagates the truth's state at `t0` over `seconds` (frames without features every second,
/// restarted from the truth at each) and returns the worst one-second errors
/// (base pos, base att, ee pos, ee att, ee rate, ee vel).
/// Per second k of the first `seconds` of the truth (simulated with `opts`), the filter's
/// model propagated from the true state at k over 1 s (commands and encoders, a frame without
/// features at k + 1), with the truth at k + 1.
fn one_second_propagations(
    s: &smsnav_config::Scenario,
    seconds: u64,
    opts: smsnav_plant::Options,
) -> Vec<(NavState, NavState)> {
    let cfg = FilterConfig::from_scenario(s).unwrap();
    let model = Arc::new(NavModel::new(s, cfg.step_ns / 2).unwrap());
    let mut truth = TruthRun::new(s, opts).unwrap();
    let mut enc = EncoderStep::new(s);
    let (mut states, mut cmds, mut joints) = (Vec::new(), Vec::new(), Vec::new());
    while let Some(x) = truth.next_sample() {
        let (o, ts, c) = x.unwrap();
        if o.t_ns > seconds * 1_000_000_000 {
            break;
        }
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        if let Some(j) = enc.on_truth(&ts, last).unwrap() {
            joints.push(j);
        }
        cmds.push(c);
        states.push(truth_state(&o));
    }
    (0..(states.len() - 1) / 100)
        .map(|k| {
            let t0 = k as u64 * 1_000_000_000;
            let p0 = Mat24::identity() * 1e-12;
            let filter = Filter::new(cfg.clone(), model.clone(), t0, states[k * 100], &p0);
            let mut est = Estimator::new(filter);
            for i in k * 100..=(k + 1) * 100 {
                est.on_commands(&cmds[i]).unwrap();
                est.on_joints(&joints[i]).unwrap();
            }
            let mut h = smsnav_msgs::FeatureFrameHeader::default();
            h.header.t_sim_ns = t0 + 1_000_000_000;
            h.header.seq = k as u64;
            assert!(est.on_frame(&h, &[]));
            let mut out = Vec::new();
            est.poll(&mut out);
            let p = out
                .iter()
                .rev()
                .find_map(|o| match o {
                    Output::Estimate(_, p) => Some(p.state),
                    _ => None,
                })
                .unwrap();
            (p, states[(k + 1) * 100])
        })
        .collect()
}

fn one_second_errors(s: &smsnav_config::Scenario, seconds: u64) -> [f64; 6] {
    let mut worst = [0.0f64; 6];
    let mut sq = [0.0f64; 6];
    for (p, tr) in one_second_propagations(s, seconds, smsnav_plant::Options::default()) {
        let e = [
            (p.base.r - tr.base.r).norm(),
            p.base.q.angle_to(&tr.base.q),
            (p.ee.r - tr.ee.r).norm(),
            p.ee.q.angle_to(&tr.ee.q),
            (p.ee.w - tr.ee.w).norm(),
            (p.ee.v - tr.ee.v).norm(),
        ];
        for i in 0..6 {
            worst[i] = worst[i].max(e[i]);
            sq[i] += e[i] * e[i];
        }
    }
    let rms: Vec<String> = sq
        .iter()
        .map(|x| format!("{:.2e}", (x / seconds as f64).sqrt()))
        .collect();
    eprintln!("RMS 1 s propagation errors (base m, rad; EE m, rad, rad/s, m/s): {rms:?}");
    worst
}

/// Setup: the first 20 s, the filter's model propagated 1 s from the true state each second.
/// Expected: the worst 1 s errors below 3× what was measured (base 1.8e-6 m / 6.0e-6 rad, EE
/// 2.0e-5 m / 1.8e-5 rad, EE rate 1.8e-5 rad/s, EE velocity 9.4e-6 m/s; RMS 4e-7 m / 1.4e-6 rad
/// and 4.6e-6 m / 4.2e-6 rad): a dropped rotor armature (0.2 rad/s² on the wrist) or a wrong
/// frame in the EE's acceleration misses by orders of magnitude.
#[test]
fn the_process_model_follows_the_truth_over_one_second() {
    let mut s = scenario();
    if let Ok(h) = std::env::var("NAV_STEP_NS") {
        s.filter_step_ns = h.parse().unwrap();
    }
    let seconds = std::env::var("NAV_SECONDS").map_or(20, |v| v.parse().unwrap());
    let w = one_second_errors(&s, seconds);
    eprintln!(
        "worst 1 s propagation errors: base {:.2e} m {:.2e} rad, EE {:.2e} m {:.2e} rad, EE rate {:.2e} rad/s, EE vel {:.2e} m/s",
        w[0], w[1], w[2], w[3], w[4], w[5]
    );
    let limit = [5.4e-6, 1.8e-5, 6e-5, 5.4e-5, 5.4e-5, 2.8e-5];
    for (k, (e, l)) in w.iter().zip(limit).enumerate() {
        assert!(*e < l, "quantity {k}: {e:e} ≥ {l:e} ({w:?})");
    }
}

/// Where the campaign's common-mode errors come from, term by term: the 1 s propagation
/// error of the filter's model from the true state (filter coordinates), per second over the
/// whole run, against the process noise's 1 s σ, with the truth's calibration errors on and
/// off, over the windows where the 900-run ensemble has every run outside ±3σ on a rate
/// (135–155 s, 260–290 s, 390–430 s) and between them. Measured: the calibration errors make
/// the base-rate mismatch 4–25× larger away from the EE keypoint at 150 s (1.9× there), and
/// without them only that keypoint (the reference's acceleration turning) stays above 1σ. `NAV_SECONDS` shortens it.
#[test]
fn calibration_errors_dominate_the_model_mismatch() {
    let seconds = std::env::var("NAV_SECONDS").map_or(600, |v| v.parse().unwrap());
    let windows = [
        (0.0, 130.0),
        (135.0, 155.0),
        (160.0, 255.0),
        (260.0, 290.0),
        (295.0, 385.0),
        (390.0, 430.0),
        (435.0, 600.0),
    ];
    let s = scenario();
    let q = &s.file.filter.process_noise;
    // 1 s σ of the rates under the white-acceleration process noise
    let sig = [
        q.base_angular_accel_psd_rad2_s3.sqrt(),
        q.base_linear_accel_psd_m2_s3.sqrt(),
        q.ee_angular_accel_psd_rad2_s3.sqrt(),
        q.ee_linear_accel_psd_m2_s3.sqrt(),
    ];
    let mut table = Vec::new();
    for (name, calibration) in [("truth as is", true), ("no calibration errors", false)] {
        let opts = smsnav_plant::Options {
            calibration,
            ..Default::default()
        };
        let e = per_second_errors(&s, seconds, opts);
        eprintln!(
            "== {name}: RMS 1 s rate errors / process-noise 1 s σ (base ω, base v, EE ω, EE v)"
        );
        let mut rows = Vec::new();
        for (a, b) in windows {
            let sel: Vec<&(f64, [f64; 24])> = e.iter().filter(|(t, _)| *t >= a && *t < b).collect();
            if sel.is_empty() {
                continue;
            }
            let rms = |i0: usize| {
                (sel.iter()
                    .map(|(_, x)| (i0..i0 + 3).map(|i| x[i] * x[i]).sum::<f64>())
                    .sum::<f64>()
                    / sel.len() as f64)
                    .sqrt()
            };
            let r = [
                rms(6) / sig[0],
                rms(9) / sig[1],
                rms(18) / sig[2],
                rms(21) / sig[3],
            ];
            eprintln!(
                "  {a:5.0}–{b:5.0} s: {:6.2} {:6.2} {:6.2} {:6.2}",
                r[0], r[1], r[2], r[3]
            );
            assert!(r.iter().all(|x| x.is_finite()), "{r:?}");
            rows.push(((a, b), r));
        }
        table.push(rows);
    }
    for (with, without) in table[0].iter().zip(&table[1]) {
        let ((a, b), w) = with;
        let (_, wo) = without;
        if *a == 135.0 {
            // the keypoint: a mismatch of its own remains, the calibration adds to it
            assert!(w[0] > wo[0] && wo[0] > 1.0, "{a}–{b} s: {w:?} vs {wo:?} σ");
            continue;
        }
        assert!(
            w[0] > 3.0 * wo[0],
            "{a}–{b} s: base-rate mismatch {:.2} σ with calibration errors, {:.2} σ without",
            w[0],
            wo[0]
        );
        assert!(
            wo.iter().all(|x| *x < 1.0),
            "{a}–{b} s: mismatch without calibration errors {wo:?} σ"
        );
    }
}

/// Per second k, the filter's state propagated from the truth at k over 1 s against the truth
/// at k + 1, as the error state (truth relative to the propagation).
fn per_second_errors(
    s: &smsnav_config::Scenario,
    seconds: u64,
    opts: smsnav_plant::Options,
) -> Vec<(f64, [f64; 24])> {
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    one_second_propagations(s, seconds, opts)
        .into_iter()
        .enumerate()
        .map(|(k, (p, tr))| {
            let e = tr.error_from(&p, &grp);
            (k as f64, std::array::from_fn(|i| e[i]))
        })
        .collect()
}

/// The default scenario's text with `edit` applied, resolved again.
fn scenario_text(edit: impl FnOnce(String) -> String) -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    smsnav_config::Scenario::from_toml(&text, &path).unwrap()
}

/// RMS over `seconds` of the 1 s propagation errors of the EE (position m, attitude rad, rate
/// rad/s, velocity m/s) and the base (position, attitude).
fn one_second_rms(s: &smsnav_config::Scenario, seconds: u64, calibration: bool) -> [f64; 6] {
    let opts = smsnav_plant::Options {
        calibration,
        ..Default::default()
    };
    let mut sq = [0.0f64; 6];
    let pairs = one_second_propagations(s, seconds, opts);
    for (p, tr) in &pairs {
        let e = [
            (p.ee.r - tr.ee.r).norm(),
            p.ee.q.angle_to(&tr.ee.q),
            (p.ee.w - tr.ee.w).norm(),
            (p.ee.v - tr.ee.v).norm(),
            (p.base.r - tr.base.r).norm(),
            p.base.q.angle_to(&tr.base.q),
        ];
        for i in 0..6 {
            sq[i] += e[i] * e[i];
        }
    }
    sq.map(|x| (x / pairs.len() as f64).sqrt())
}

/// Where the EE's 1 s model mismatch comes from, term by term (issue 22 point 3): the filter's
/// model propagated 1 s from the true state over the first 120 s, with the truth as is, without
/// its calibration errors, then also with joints 16× stiffer (the flexibility's deflection ÷16;
/// plant step 0.5 ms for the faster modes), or with encoders 64× finer (the quantization and
/// linear interpolation of the readings). Measured (RMS, EE rate / velocity): as is 2.16e-6
/// rad/s / 2.33e-6 m/s; without calibration errors 1.96e-6 / 1.04e-6; stiffer 2.51e-6 /
/// 3.02e-6; finer encoders 1.83e-6 / 0.99e-6. Expected: the calibration errors are most of the
/// EE velocity mismatch but a tenth of the rate mismatch; neither less deflection nor finer
/// encoders removes what is left of the rate mismatch (stiffer joints make it larger): it is
/// not the flexibility's deflection nor the encoders' interpolation. The candidate that
/// remains is the drives' position-loop torques, which act on the joints and are not in the
/// published commands (stiffer joints pass more of them to the links).
#[test]
fn the_ee_model_mismatch_term_by_term() {
    let seconds = std::env::var("NAV_SECONDS").map_or(120, |v| v.parse().unwrap());
    let base = scenario();
    let stiff = scenario_text(|t| {
        t.replacen(
            "stiffness_nm_rad = [1.2e5, 1.2e5, 8.0e4, 8.0e4, 2.0e4, 4.0e4, 5.0e3]",
            "stiffness_nm_rad = [1.92e6, 1.92e6, 1.28e6, 1.28e6, 3.2e5, 6.4e5, 8.0e4]",
            1,
        )
        .replacen(
            "integration_step_s = 0.002",
            "integration_step_s = 0.0005",
            1,
        )
    });
    let fine =
        scenario_text(|t| t.replacen("counts_per_rev = 65536", "counts_per_rev = 4194304", 1));
    let rows = [
        ("truth as is", one_second_rms(&base, seconds, true)),
        (
            "no calibration errors",
            one_second_rms(&base, seconds, false),
        ),
        (
            "  and joints 16x stiffer",
            one_second_rms(&stiff, seconds, false),
        ),
        (
            "  and encoders 64x finer",
            one_second_rms(&fine, seconds, false),
        ),
    ];
    eprintln!(
        "RMS 1 s mismatch: EE position m, attitude rad, rate rad/s, velocity m/s; base position m, attitude rad"
    );
    for (name, r) in &rows {
        eprintln!("  {name:26} {:?}", r.map(|x| format!("{x:.2e}")));
    }
    let [asis, nocal, stiffer, finer] = rows.map(|r| r.1);
    // EE velocity: the calibration errors are most of it; EE rate: a small part
    assert!(asis[3] > 1.5 * nocal[3], "{asis:?} vs {nocal:?}");
    assert!(asis[2] < 1.3 * nocal[2], "{asis:?} vs {nocal:?}");
    // what is left of the rate mismatch is neither the deflection nor the encoders
    assert!(stiffer[2] > 0.8 * nocal[2], "{stiffer:?} vs {nocal:?}");
    assert!(finer[2] > 0.8 * nocal[2], "{finer:?} vs {nocal:?}");
}
