//! The closed loop through the pipeline: the controller process flies the capture on the
//! estimator's estimates, bit for bit the in-process loop, and survives its own death and the
//! estimator's.

mod common;

use common::{
    TestRun, assert_recording_matches_in_process, closed_loop_scenario, segments_of, supervise,
};
use std::path::Path;

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn crash(process: &str, at_s: f64) -> String {
    format!("\n[[faults]]\nkind = \"process_crash\"\nprocess = \"{process}\"\nat_s = {at_s:.1}\n")
}

/// The recording and the closed loop's figures against the in-process loop's, bit for bit.
fn assert_equals_in_process(run: &TestRun, scn: &Path, dir: &Path) -> serde_json::Value {
    let segments = segments_of(dir);
    let killed: Vec<usize> = (0..segments.len().saturating_sub(1)).collect();
    let logged =
        assert_recording_matches_in_process(run, scn, dir, &segments, &killed, "in-process");
    let inproc = summary(&run.artefacts.join("in-process"));
    let c = &inproc["control"];
    assert!(
        c["captured_s"].as_f64().is_some(),
        "no capture in-process: {c}"
    );
    for k in [
        "captured_s",
        "truth_at_capture",
        "truth_captured_s",
        "base_impulse",
    ] {
        assert_eq!(logged["control"][k], c[k], "control.{k}");
    }
    logged
}

/// Setup: the closed-loop capture scenario (600 s) through the supervisor, controller process
/// included. Expected: the run completes; every estimate equals the in-process loop's (the
/// estimates steer the commands, so this holds only if the controller used the same estimates
/// at the same ticks), and so do the capture time, the true EE at capture and the base's
/// impulse; the capture is in the logger's events. Invariant: multi-process = in-process
/// (DESIGN invariant 3) in closed loop.
#[test]
fn the_pipeline_s_closed_loop_is_the_in_process_loop_bit_for_bit() {
    let run = TestRun::new("cl-nominal");
    let scn = closed_loop_scenario("cl-nominal", |t| t);
    let (out, dir) = supervise(&run, &scn, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let logged = assert_equals_in_process(&run, &scn, &dir);
    let events = logged["events"].to_string();
    assert!(events.contains("control: capture"), "{events}");
    run.assert_clean();
}

/// Setup: the same run. Fault: the controller is SIGKILLed at 450 s, mid-approach. Expected
/// recovery: truth waits for the commands; the supervisor restarts the controller, which
/// replays its journal of the estimates it had used up to the first tick a consumer still
/// needs and publishes from there. Invariant: the run is the uninterrupted one bit for bit
/// (estimates, capture, true EE at capture).
#[test]
fn a_killed_controller_resumes_from_its_journal_and_the_capture_is_unchanged() {
    let run = TestRun::new("cl-ctl-kill");
    let scn = closed_loop_scenario("cl-ctl-kill", |t| t + &crash("controller", 450.0));
    let (out, dir) = supervise(&run, &scn, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("process_crash of controller"), "{err}");
    let log = std::fs::read_to_string(dir.join("logs/controller.log")).unwrap();
    assert!(log.contains("replayed from the journal"), "{log}");
    assert_equals_in_process(&run, &scn, &dir);
    run.assert_clean();
}

/// Setup: the same run with a restart backoff (6 s) longer than the controller's wait for a
/// silent estimator (3 s of wall time). Fault: the estimator is SIGKILLed at 480 s,
/// mid-approach. Expected recovery: the controller flies on without it, holds once the newest
/// estimate is older than the scenario's silence deadline (2.5 s), resumes after healthy
/// updates of the restarted estimator (from its checkpoint), and captures: the true EE then
/// within 1 cm and 1° of the grasp pose. Each transition is in the logger's events. (Not the
/// uninterrupted run: a dead estimator is a real-time event.)
#[test]
fn a_killed_estimator_holds_the_approach_and_the_capture_follows_its_restart() {
    let run = TestRun::new("cl-est-kill");
    let scn = closed_loop_scenario("cl-est-kill", |t| {
        t.replace("backoff_s = 0.5 ", "backoff_s = 6.0 ") + &crash("estimator", 480.0)
    });
    let (out, dir) = supervise(&run, &scn, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let logged = summary(&dir);
    let events: Vec<String> = logged["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap().to_string())
        .collect();
    eprintln!("{events:#?}\n{}", logged["control"]);
    let at = |what: &str| {
        events
            .iter()
            .find(|e| e.contains(what))
            .unwrap_or_else(|| panic!("no {what:?} in {events:#?}"))
            .split_whitespace()
            .next()
            .unwrap()
            .parse::<f64>()
            .unwrap()
    };
    let (hold, resume, capture) = (
        at("control: hold (estimator silent)"),
        at("control: resume"),
        at("control: capture"),
    );
    assert!((480.0..490.0).contains(&hold), "hold at {hold} s");
    assert!(
        hold < resume && resume < capture,
        "{hold} {resume} {capture}"
    );
    let c = &logged["control"];
    let truth = c["truth_at_capture"].as_array().expect("capture");
    let (mm, deg) = (truth[0].as_f64().unwrap(), truth[1].as_f64().unwrap());
    assert!(
        mm <= 10.0 && deg <= 1.0,
        "true EE at capture {mm} mm {deg}°: {c}"
    );
    assert!(c["hold_s"].as_f64().unwrap() > 1.0, "{c}");
    run.assert_clean();
}
