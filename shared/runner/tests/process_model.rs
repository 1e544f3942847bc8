//! The filter's process model along the truth: propagate the true initial state with the
//! commands and the encoders, without measurements, and compare with the truth.

use smsnav_msgs::FLAG_END_OF_RUN;
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::estimator::Output;
use smsnav_nav::usque::{FilterConfig, Mat24};
use smsnav_nav::{Estimator, Filter};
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
fn one_second_errors(s: &smsnav_config::Scenario, seconds: u64) -> [f64; 6] {
    let cfg = FilterConfig::from_scenario(s).unwrap();
    let model = Arc::new(NavModel::new(s, cfg.step_ns / 2).unwrap());
    let mut truth = TruthRun::new(s, smsnav_plant::Options::default()).unwrap();
    let mut enc = EncoderStep::new(s);
    let mut states = Vec::new();
    let mut cmds = Vec::new();
    let mut joints = Vec::new();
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
    let mut worst = [0.0f64; 6];
    let mut sq = [0.0f64; 6];
    for k in 0..seconds as usize {
        let t0 = k as u64 * 1_000_000_000;
        let x0 = states[k * 100];
        let p0 = Mat24::identity() * 1e-12;
        let filter = Filter::new(cfg.clone(), model.clone(), t0, x0, &p0);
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
        let tr = states[(k + 1) * 100];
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
    assert!(w[0] < 1e-3 && w[2] < 1e-3, "{w:?}");
}
