//! The logger process behind the real pipeline: the recording read back by the Python SDK
//! (`tests/oracle/check_recording.py`, rerun-sdk 0.36.3), its summary against the in-process
//! run's, and a SIGKILL mid-run.

mod common;

use common::{Proc, TestRun, assert_recording_matches_in_process, bin, json_u64, scenario_with};
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(240);

/// Starts truth, camera, encoders and the estimator of `run` on `cfg` (truth waits for
/// `consumers` to report ready).
fn pipeline(run: &TestRun, cfg: &str, consumers: usize, rtf: &str) -> Vec<Proc> {
    // the controller counts among truth's consumers
    let n = (consumers + 1).to_string();
    vec![
        run.spawn("estimator", &bin("smsnav-estimator"), &["--config", cfg]),
        run.spawn_controller(cfg),
        run.spawn("camera", &bin("smsnav-camera"), &["--config", cfg]),
        run.spawn("encoders", &bin("smsnav-encoders"), &["--config", cfg]),
        run.spawn(
            "truth",
            &bin("smsnav-truth"),
            &[
                "--config",
                cfg,
                "--consumers",
                &n,
                "--real-time-factor",
                rtf,
            ],
        ),
    ]
}

/// Setup: a 40 s run of the whole pipeline with the logger. Expected: the logger finishes
/// with the run; `run.rrd` passes `rerun rrd verify`, carries the blueprint, and holds exactly
/// one error/3σ row per published estimate with the published values (read back by the
/// Python SDK); `summary.json` has the in-process run's figures exactly (one shared function
/// on bit-identical rows) and `summary.txt` is written. Invariant: nothing of the run is left
/// in shared memory.
#[test]
fn the_logger_records_every_estimate_once_with_the_published_values() {
    let run = TestRun::new("log-rec");
    let scn = scenario_with("log-rec", 40.0, "");
    let cfg = scn.to_str().unwrap();
    let runs = run.artefacts.join("runs");
    let mut logger = run.spawn(
        "logger",
        &bin("smsnav-logger"),
        &["--config", cfg, "--output-dir", runs.to_str().unwrap()],
    );
    let mut procs = pipeline(&run, cfg, 4, "0");
    for p in procs.iter_mut().chain(std::iter::once(&mut logger)) {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    let line = logger.stdout();
    eprintln!("logger: {line}");
    let dir = runs.join(&run.run_id);
    assert_eq!(json_u64(&line, "segments"), Some(1), "{line}");
    assert_recording_matches_in_process(
        &run,
        &scn,
        &dir,
        &[dir.join("run.rrd")],
        &[],
        "logger vs in-process summary",
    );
    let table = std::fs::read_to_string(dir.join("summary.txt")).unwrap();
    assert!(
        table.contains("RMS over the last") && table.contains("logger started"),
        "{table}"
    );
    drop((procs, logger));
    run.assert_clean();
}

/// Setup: a 60 s run at 15× real time with the logger. Fault: SIGKILL of the logger once it
/// has committed 15 s, restart of the same command a moment later. Expected recovery: the new
/// logger continues the recording in `run.1.rrd` (same recording id) from the publishers'
/// history, and the run completes. Invariant: the two segments together hold every published
/// estimate exactly once with its values (the killed segment verifies without its footer),
/// and the restart is an event in the summary.
#[test]
fn a_killed_logger_continues_the_recording_without_loss_or_duplicates() {
    let run = TestRun::new("log-kill");
    let scn = scenario_with("log-kill", 60.0, "");
    let cfg = scn.to_str().unwrap();
    let runs = run.artefacts.join("runs");
    let args = ["--config", cfg, "--output-dir", runs.to_str().unwrap()];
    let mut logger = run.spawn("logger", &bin("smsnav-logger"), &args);
    let mut procs = pipeline(&run, cfg, 4, "15");
    let dir = runs.join(&run.run_id);
    let commit = dir.join("logger.commit");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let t = std::fs::read_to_string(&commit)
            .ok()
            .and_then(|s| json_u64(&s.replace(' ', ""), "t_ns"));
        if t.is_some_and(|t| t >= 15_000_000_000) {
            break;
        }
        assert!(Instant::now() < deadline, "the logger never committed 15 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    logger.signal("KILL");
    let _ = logger.wait(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    let mut restarted = run.spawn("logger-2", &bin("smsnav-logger"), &args);
    for p in procs.iter_mut().chain(std::iter::once(&mut restarted)) {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    let line = restarted.stdout();
    eprintln!("restarted logger: {line}");
    assert_eq!(json_u64(&line, "segments"), Some(2), "{line}");
    let logged = assert_recording_matches_in_process(
        &run,
        &scn,
        &dir,
        &[dir.join("run.rrd"), dir.join("run.1.rrd")],
        &[0],
        "summary across the restart",
    );
    let events = logged["events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .any(|e| e.as_str().unwrap().contains("logger restarted")),
        "{events:?}"
    );
    drop((procs, logger, restarted));
    run.assert_clean();
}
