//! The estimator process behind real truth, camera and encoder processes.

mod common;

use common::{TestRun, bin, json_u64, scenario_with};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(180);

fn digest_of(line: &str) -> String {
    line.split("\"digest\":\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap()
        .to_string()
}

/// The same scenario in-process: the estimates the estimator process must publish, digested.
fn in_process(scenario: &std::path::Path) -> (u64, String) {
    use smsnav_nav::estimator::Output;
    use smsnav_pipeline::{CameraStep, EncoderStep, EstimateDigest, truth::TruthRun};
    let s = smsnav_config::Scenario::load(scenario).unwrap();
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let (mut cam, mut enc) = (CameraStep::new(&s).unwrap(), EncoderStep::new(&s));
    let mut est = smsnav_nav::Estimator::new(smsnav_runner::initial_filter(&s, 0).unwrap());
    let (mut digest, mut n, mut out) = (EstimateDigest::default(), 0u64, Vec::new());
    let mut end_t = None;
    while let Some(x) = truth.next_sample() {
        let (_, ts, c, _) = x.unwrap();
        let last = ts.header.flags & smsnav_msgs::FLAG_END_OF_RUN != 0;
        let _ = est.on_commands(&c);
        if let Some(j) = enc.on_truth(&ts, last).unwrap() {
            let _ = est.on_joints(&j);
        }
        if let Some((h, f)) = cam.on_truth(&ts, last).unwrap() {
            if last {
                end_t = Some(h.header.t_sim_ns);
            }
            est.on_frame(&h, f);
        }
        est.poll(&mut out);
        for o in out.drain(..) {
            if let Output::Estimate(mut m, _) = o {
                if end_t == Some(m.header.t_sim_ns) {
                    m.header.flags |= smsnav_msgs::FLAG_END_OF_RUN;
                }
                digest.add(&m);
                n += 1;
            }
        }
    }
    (n, format!("{:016x}", digest.value()))
}

/// Setup: a 20 s run of truth, camera, encoders and the estimator as processes, and a probe
/// on the estimates. Expected: the estimator publishes every estimate (updates at 1 Hz and the
/// propagated ones at 10 Hz) until the end of the run, and they are bit-identical to the
/// in-process run of the same scenario (same inputs, same order, same arithmetic).
/// Invariant: DESIGN invariant 3; nothing of the run is left in shared memory.
#[test]
fn the_estimator_process_publishes_the_in_process_estimates_bit_for_bit() {
    let run = TestRun::new("est-proc");
    let scn = scenario_with("est-proc", 20.0, "");
    let cfg = scn.to_str().unwrap();
    let mut probe = run.spawn(
        "probe",
        &bin("smsnav"),
        &["ipc-probe", "estimates", "--config", cfg],
    );
    let mut estimator = run.spawn("estimator", &bin("smsnav-estimator"), &["--config", cfg]);
    let mut camera = run.spawn("camera", &bin("smsnav-camera"), &["--config", cfg]);
    let mut encoders = run.spawn("encoders", &bin("smsnav-encoders"), &["--config", cfg]);
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "5"],
    );
    for p in [
        &mut truth,
        &mut camera,
        &mut encoders,
        &mut estimator,
        &mut probe,
    ] {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    let out = probe.stdout();
    let line = out
        .lines()
        .find(|l| l.contains("\"role\":\"estimates\""))
        .unwrap_or_else(|| panic!("{out}"))
        .to_string();
    let (n, local) = in_process(&scn);
    eprintln!("estimator process: {line}; in-process: {n} estimates, digest {local}");
    assert_eq!(json_u64(&line, "updates"), Some(21), "{line}");
    assert_eq!(json_u64(&line, "estimates"), Some(n), "{line}");
    assert_eq!(digest_of(&line), local, "IPC vs in-process estimates");
    drop((truth, camera, encoders, estimator, probe));
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}
