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
