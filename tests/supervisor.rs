//! The supervisor: one command runs the pipeline; crashes are survived with nothing lost; bad
//! input starts nothing and leaves nothing.

mod common;

use common::{
    TestRun, assert_recording_matches_in_process, bin, check_recording,
    in_process_estimate as in_process, scenario_with, segments_of,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(300);

/// Runs the supervisor on `cfg` for `run` (its run id, output under the artefacts), bounded.
fn supervise(run: &TestRun, cfg: &Path, extra: &[&str]) -> (Output, PathBuf) {
    let out_root = run.artefacts.join("runs");
    let mut child = Command::new(bin("smsnav-supervisor"))
        .arg(cfg)
        .args([
            "--run-id",
            &run.run_id,
            "--progress",
            "plain",
            "--output-dir",
        ])
        .arg(&out_root)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("supervisor");
    let deadline = Instant::now() + LIMIT;
    while child.try_wait().expect("try_wait").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "supervisor did not finish within {LIMIT:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    std::fs::write(run.artefacts.join("supervisor.out"), &out.stdout).unwrap();
    std::fs::write(run.artefacts.join("supervisor.err"), &out.stderr).unwrap();
    (out, out_root.join(&run.run_id))
}

/// The run's segments, and which of them were written by a killed logger (every one but
/// the last: no footer).
fn segments_and_killed(dir: &Path) -> (Vec<PathBuf>, Vec<usize>) {
    let segments = segments_of(dir);
    let killed = (0..segments.len().saturating_sub(1)).collect();
    (segments, killed)
}

/// Setup: a scenario with a value out of range, and one whose URDF is missing. Expected: the
/// supervisor exits 2 naming the field (the file), starts no process, and leaves nothing in
/// shared memory. Invariant: bad input never starts a run.
#[test]
fn a_bad_scenario_exits_2_starts_nothing_and_leaves_nothing() {
    let run = TestRun::new("sup-bad");
    let scn = scenario_with("sup-bad", 10.0, "");
    let text = std::fs::read_to_string(&scn)
        .unwrap()
        .replace("pixel_sigma_px = 1.0", "pixel_sigma_px = -1.0");
    std::fs::write(&scn, text).unwrap();
    let (out, dir) = supervise(&run, &scn, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("pixel_sigma_px = -1.0"), "{err}");
    assert!(!dir.join("logs").exists(), "processes were started");
    let scn2 = scenario_with("sup-bad-urdf", 10.0, "");
    std::fs::remove_file(scn2.parent().unwrap().join("robots/chaser.urdf")).unwrap();
    let (out, _) = supervise(&run, &scn2, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("chaser.urdf"), "{err}");
    run.assert_clean();
}

/// Setup: a 30 s scenario through the supervisor, as fast as possible. Expected: the run
/// completes (exit 0) and says where the recording is; the recording holds exactly one row per
/// estimate of the in-process run with identical values, and its summary equals the
/// in-process summary. Invariant: multi-process = in-process (DESIGN invariant 3); nothing of
/// the run is left in shared memory.
#[test]
fn a_supervised_run_completes_and_equals_the_in_process_run() {
    let run = TestRun::new("sup-nominal");
    let scn = scenario_with("sup-nominal", 30.0, "");
    let (out, dir) = supervise(&run, &scn, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("run.rrd") && stdout.contains("rerun "),
        "{stdout}"
    );
    let (segments, killed) = segments_and_killed(&dir);
    assert_recording_matches_in_process(&run, &scn, &dir, &segments, &killed, "in-process summary");
    run.assert_clean();
}

/// Setup: a 45 s scenario whose faults SIGKILL, in turn, the estimator (8 s), the logger
/// (15 s), the camera (21 s), the encoders (27 s) and truth (33 s). Expected recovery: the
/// supervisor restarts each (truth with `--resume`, the estimator from its checkpoint, the
/// logger into a new segment) and the run completes. Invariant: nothing is lost or
/// duplicated: the segments hold every estimate of the uninterrupted in-process run exactly
/// once with identical values, and the summary's figures are the in-process ones.
#[test]
fn every_process_killed_mid_run_is_restarted_and_nothing_is_lost() {
    let run = TestRun::new("sup-kill");
    let faults = [
        ("estimator", 8.0),
        ("logger", 15.0),
        ("camera", 21.0),
        ("encoders", 27.0),
        ("truth", 33.0),
    ]
    .iter()
    .map(|(p, t)| {
        format!("\n[[faults]]\nkind = \"process_crash\"\nprocess = \"{p}\"\nat_s = {t:.1}\n")
    })
    .collect::<String>();
    let scn = scenario_with("sup-kill", 45.0, &faults);
    // paced, so the crashes land mid-run on any machine, each after the previous restart
    // (two crashes within one commit interval of the logger can lose what only the dead
    // logger had seen of a dead producer: ARCHITECTURE.md, "The supervisor")
    let (out, dir) = supervise(&run, &scn, &["--real-time-factor", "4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for p in ["estimator", "logger", "camera", "encoders", "truth"] {
        assert!(
            err.contains(&format!("process_crash of {p}")),
            "no crash of {p}: {err}"
        );
    }
    assert!(dir.join("run.1.rrd").exists(), "the logger did not restart");
    let (segments, killed) = segments_and_killed(&dir);
    assert_recording_matches_in_process(&run, &scn, &dir, &segments, &killed, "in-process summary");
    run.assert_clean();
}

/// Setup: a 30 s scenario at 5× real time with a 2 s health deadline. Fault: the estimator is
/// frozen (SIGSTOP) a second into the run and never continued. Expected recovery: nothing
/// deadlocks: truth waits (the estimator is within its grace), the supervisor declares the
/// silent estimator hung after its deadline, kills and restarts it, it resumes from its
/// checkpoint, and the run completes. Invariant: every estimate of the uninterrupted
/// in-process run is in the recording once, with identical values.
#[test]
fn a_frozen_process_is_killed_after_its_deadline_and_restarted() {
    let run = TestRun::new("sup-stop");
    let scn = scenario_with("sup-stop", 30.0, "");
    let text = std::fs::read_to_string(&scn).unwrap();
    assert!(
        text.contains("health_deadline_s = 10.0"),
        "default.toml changed"
    );
    std::fs::write(
        &scn,
        text.replace("health_deadline_s = 10.0", "health_deadline_s = 2.0"),
    )
    .unwrap();
    let handle = {
        let id = run.run_id.clone();
        std::thread::spawn(move || {
            // freeze the estimator of this run once it runs (bounded wait)
            let deadline = Instant::now() + Duration::from_secs(60);
            while Instant::now() < deadline {
                let out = Command::new("pgrep")
                    .args(["-f", &format!("smsnav-estimator --config .*--run-id {id}")])
                    .output()
                    .unwrap();
                let pids = String::from_utf8_lossy(&out.stdout).to_string();
                if let Some(pid) = pids.split_whitespace().next() {
                    std::thread::sleep(Duration::from_secs(1));
                    let _ = Command::new("kill").args(["-STOP", pid]).status();
                    return Some(pid.to_string());
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            None
        })
    };
    let (out, dir) = supervise(&run, &scn, &["--real-time-factor", "5"]);
    let stopped = handle.join().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(stopped.is_some(), "the estimator never ran");
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("estimator missed its health deadline"),
        "{err}"
    );
    let reference = run.artefacts.join("in-process");
    let inproc = in_process(&scn, &reference);
    let (segments, killed) = segments_and_killed(&dir);
    let report = check_recording(&segments, &killed, &reference.join("estimates.csv"));
    assert_eq!(
        report["rows"].as_u64(),
        inproc["estimates"].as_u64(),
        "{report}"
    );
    run.assert_clean();
}
