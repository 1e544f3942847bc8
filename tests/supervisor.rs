//! The supervisor: one command runs the pipeline; crashes are survived with nothing lost; bad
//! input starts nothing and leaves nothing.

mod common;

use common::{
    TestRun, assert_recording_matches_in_process, check_recording,
    in_process_estimate as in_process, scenario_with, segments_of, supervise,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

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
/// (15 s), the camera (21 s), the encoders (27 s), truth (33 s) and the controller (39 s).
/// Expected recovery: the supervisor restarts each (truth with `--resume` from its plant
/// snapshot, the estimator from its checkpoint, the logger into a new segment, the controller
/// from its journal) and the run completes. Invariant: nothing is lost or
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
        ("controller", 39.0),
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
    for p in [
        "estimator",
        "logger",
        "camera",
        "encoders",
        "truth",
        "controller",
    ] {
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
        // freeze the estimator of this run a second after it runs (bounded wait), for good
        std::thread::spawn(move || freeze(&id, "estimator", Duration::from_secs(1), None))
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

/// Freezes (SIGSTOP) the first process of `role` in run `id` once it runs plus `after`, and
/// continues it (SIGCONT) `for_` later when given; returns its pid (bounded wait: 60 s).
fn freeze(id: &str, role: &str, after: Duration, for_: Option<Duration>) -> Option<String> {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        let out = Command::new("pgrep")
            .args(["-f", &format!("smsnav-{role} --config .*--run-id {id}")])
            .output()
            .unwrap();
        let pids = String::from_utf8_lossy(&out.stdout).to_string();
        if let Some(pid) = pids.split_whitespace().next() {
            std::thread::sleep(after);
            let _ = Command::new("kill").args(["-STOP", pid]).status();
            if let Some(d) = for_ {
                std::thread::sleep(d);
                let _ = Command::new("kill").args(["-CONT", pid]).status();
            }
            return Some(pid.to_string());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Setup: a 30 s scenario at 5× real time (health deadline 10 s). Fault: the estimator is
/// frozen (SIGSTOP) a second into the run and continued (SIGCONT) 3 s later, within its
/// deadline. Expected recovery: nothing deadlocks: truth waits for it inside its flow window
/// and grace, the estimator catches up from the history, and the supervisor does not
/// declare it hung or restart it. Invariant: one logger segment, every estimate of the
/// in-process run in it once with identical values, the summary equal to in-process.
#[test]
fn a_process_stopped_and_continued_within_its_deadline_is_caught_up_not_restarted() {
    let run = TestRun::new("sup-cont");
    let scn = scenario_with("sup-cont", 30.0, "");
    let handle = {
        let id = run.run_id.clone();
        std::thread::spawn(move || {
            freeze(
                &id,
                "estimator",
                Duration::from_secs(1),
                Some(Duration::from_secs(3)),
            )
        })
    };
    let (out, dir) = supervise(&run, &scn, &["--real-time-factor", "5"]);
    let stopped = handle.join().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(stopped.is_some(), "the estimator never ran");
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("missed its health deadline"), "{err}");
    assert!(!err.contains("estimator failed"), "{err}");
    let segments = segments_of(&dir);
    assert_eq!(segments.len(), 1, "the logger restarted: {segments:?}");
    assert_recording_matches_in_process(&run, &scn, &dir, &segments, &[], "in-process summary");
    run.assert_clean();
}

/// The in-process estimates.csv of a test as rows of named columns.
fn estimates_csv(path: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            names
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect()
}

/// Position error of `body` in row `r` per axis, and its 3σ (error-state block at `at`), m.
fn position_error(
    r: &std::collections::HashMap<String, f64>,
    body: &str,
    at: usize,
) -> [(f64, f64); 3] {
    ["x", "y", "z"].map(|c| {
        let e = r[&format!("{body}_est_r{c}")] - r[&format!("{body}_true_r{c}")];
        let k = at + "xyz".find(c).unwrap();
        (e, r[&format!("sigma3_{k}")])
    })
}

fn sigma3_norm(r: &std::collections::HashMap<String, f64>, at: usize) -> f64 {
    (0..3)
        .map(|i| r[&format!("sigma3_{}", at + i)].powi(2))
        .sum::<f64>()
        .sqrt()
}

const BASE_POSITION: usize = 3;
const EE_POSITION: usize = 15;
const DEGRADED: u32 = 1 << 4;
const INCONSISTENT: u32 = 1 << 3;

/// Setup: a 180 s scenario through the supervisor, as fast as possible. Fault: the base
/// camera sees nothing from 40 s to 100 s (a 60 s outage from the scenario's faults).
/// Expected recovery: the estimator propagates the base on its model, its base position 3σ
/// grows, every estimate from the third frame without base features to the end of the
/// outage is flagged degraded (and the recording says so), the flag clears once the camera
/// is back, and the base reconverges: after 120 s its position errors are inside 3σ.
/// Invariant: the pipeline's estimates equal the in-process run's; no inconsistency alarm.
#[test]
fn a_60_s_camera_outage_is_flagged_propagated_and_recovered_from() {
    let run = TestRun::new("sup-outage");
    let scn = scenario_with(
        "sup-outage",
        180.0,
        "\n[[faults]]\nkind = \"camera_outage\"\ncamera = \"base\"\nstart_s = 40.0\nend_s = 100.0\n",
    );
    let (out, dir) = supervise(&run, &scn, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let logged = assert_recording_matches_in_process(
        &run,
        &scn,
        &dir,
        &segments_of(&dir),
        &[],
        "in-process summary",
    );
    let rows = estimates_csv(&run.artefacts.join("in-process/estimates.csv"));
    let at = |t: f64| {
        rows.iter()
            .find(|r| (r["t_s"] - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no estimate at {t} s"))
    };
    let flags = |r: &std::collections::HashMap<String, f64>| r["flags"] as u32;
    for r in rows.iter().filter(|r| (43.0..100.0).contains(&r["t_s"])) {
        assert!(flags(r) & DEGRADED != 0, "not degraded at {} s", r["t_s"]);
    }
    assert_eq!(
        flags(at(100.0)) & DEGRADED,
        0,
        "still degraded after the outage"
    );
    let (s40, s99) = (
        sigma3_norm(at(40.0), BASE_POSITION),
        sigma3_norm(at(99.0), BASE_POSITION),
    );
    assert!(s99 > 1.8 * s40, "base 3σ did not grow: {s40} m → {s99} m");
    let after: Vec<_> = rows.iter().filter(|r| r["t_s"] >= 120.0).collect();
    let inside = after
        .iter()
        .filter(|r| {
            position_error(r, "base", BASE_POSITION)
                .iter()
                .all(|(e, s)| e.abs() <= *s)
        })
        .count();
    assert!(
        inside as f64 >= 0.95 * after.len() as f64,
        "base inside 3σ after the outage: {inside} of {}",
        after.len()
    );
    assert!(rows.iter().all(|r| flags(r) & INCONSISTENT == 0));
    let events = logged["events"].to_string();
    assert!(events.contains("degraded"), "{events}");
    run.assert_clean();
}

/// Setup: a 60 s scenario through the supervisor, as fast as possible. Faults: 50 px outliers
/// on 30 % of the EE camera's features (10–20 s), NaN pixels on 30 % of the base camera's
/// (20–30 s), wrong marker ids on 30 % of the EE camera's (30–40 s), and joint 3's encoder
/// stuck (40–45 s). Expected: the bad features are rejected (non-finite, unknown id, or gated)
/// and counted in every window; the stuck readings are recognised, extrapolated and counted
/// (one per reading of the 5 s); no inconsistency alarm, the base and EE positions stay inside
/// 3σ, and the final errors stay close to the fault-free run's. Invariant: the pipeline's
/// estimates equal the in-process run's.
#[test]
fn bad_markers_and_a_stuck_encoder_are_rejected_and_counted_without_divergence() {
    let run = TestRun::new("sup-badin");
    let faults = "\n[[faults]]\nkind = \"pixel_outliers\"\ncamera = \"ee\"\nstart_s = 10.0\nend_s = 20.0\nprobability = 0.3\nsize_px = 50.0\n\
        \n[[faults]]\nkind = \"nan_pixels\"\ncamera = \"base\"\nstart_s = 20.0\nend_s = 30.0\nprobability = 0.3\n\
        \n[[faults]]\nkind = \"wrong_marker_ids\"\ncamera = \"ee\"\nstart_s = 30.0\nend_s = 40.0\nprobability = 0.3\n\
        \n[[faults]]\nkind = \"encoder_stuck\"\njoint = 3\nstart_s = 40.0\nend_s = 45.0\n";
    let scn = scenario_with("sup-badin", 60.0, faults);
    let (out, dir) = supervise(&run, &scn, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_recording_matches_in_process(
        &run,
        &scn,
        &dir,
        &segments_of(&dir),
        &[],
        "in-process summary",
    );
    let est_log = std::fs::read_to_string(dir.join("logs/estimator.log")).unwrap();
    let line = est_log
        .lines()
        .find(|l| l.contains("\"role\":\"estimator\""))
        .expect("estimator summary line");
    assert_eq!(common::json_u64(line, "joints_stuck"), Some(500), "{line}");
    let rows = estimates_csv(&run.artefacts.join("in-process/estimates.csv"));
    for (a, b) in [(10.0, 20.0), (20.0, 30.0), (30.0, 40.0)] {
        let rejected: f64 = rows
            .iter()
            .filter(|r| (a..b).contains(&r["t_s"]))
            .map(|r| r["n_rejected"])
            .sum();
        assert!(rejected > 0.0, "nothing rejected in [{a}, {b}) s");
    }
    assert!(rows.iter().all(|r| r["flags"] as u32 & INCONSISTENT == 0));
    for (body, at) in [("base", BASE_POSITION), ("ee", EE_POSITION)] {
        let outside = rows
            .iter()
            .filter(|r| {
                !position_error(r, body, at)
                    .iter()
                    .all(|(e, s)| e.abs() <= *s)
            })
            .count();
        assert!(
            outside * 20 <= rows.len(),
            "{body}: {outside} of {} outside 3σ",
            rows.len()
        );
    }
    // the fault-free run of the same scenario, for the final errors
    let clean = scenario_with("sup-badin-clean", 60.0, "");
    in_process(&clean, &run.artefacts.join("clean"));
    let clean_rows = estimates_csv(&run.artefacts.join("clean/estimates.csv"));
    let norm = |r: &std::collections::HashMap<String, f64>, body: &str, at: usize| {
        position_error(r, body, at)
            .iter()
            .map(|(e, _)| e * e)
            .sum::<f64>()
            .sqrt()
    };
    for (body, at) in [("base", BASE_POSITION), ("ee", EE_POSITION)] {
        let (f, c) = (
            norm(rows.last().unwrap(), body, at),
            norm(clean_rows.last().unwrap(), body, at),
        );
        assert!(
            f <= 2.0 * c + 0.005,
            "{body}: final error {f} m vs {c} m fault-free"
        );
    }
    run.assert_clean();
}

/// Setup: the run's directory under the shared `/tmp` base made first by another user (uid
/// 65534; only as root, who can hand it over) and by this user but writable by all.
/// Expected: the supervisor refuses both before starting anything, naming the directory and
/// what is wrong, and leaves nothing in shared memory. Invariant: a run never puts its node
/// and service files in a directory somebody else controls.
#[test]
fn a_run_directory_another_user_could_control_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let run = TestRun::new("sup-untrusted");
    let scn = scenario_with("sup-untrusted", 10.0, "");
    let root = run.domain.root_path().to_path_buf();
    fn open_to_all(p: &Path) {
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o777)).unwrap()
    }
    fn give_away(p: &Path) {
        std::os::unix::fs::chown(p, Some(65534), Some(65534)).unwrap()
    }
    type Make = fn(&Path);
    let mut cases: Vec<(&str, Make)> = vec![("writable by group or others", open_to_all)];
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        cases.push(("owned by uid 65534", give_away));
    }
    for (problem, make) in cases {
        std::fs::create_dir_all(&root).unwrap();
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o700)).unwrap();
        make(&root);
        let (out, dir) = supervise(&run, &scn, &[]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_ne!(out.status.code(), Some(0), "{err}");
        assert!(
            err.contains(&root.display().to_string()) && err.contains(problem),
            "{problem}: {err}"
        );
        assert!(!dir.join("logs").exists(), "processes were started");
        std::fs::remove_dir_all(&root).unwrap();
    }
    run.assert_clean();
}

/// Setup: a run whose output file system has less free space than `run.min_free_disk_mib`
/// (the floor set above any disk, so the test needs no small file system). Expected: the
/// logger stops at its first commit with the cause (exit 3: the environment refuses), the
/// supervisor restarts nothing (a restart would meet the same disk), exits non-zero, and its
/// last line carries the logger's error; nothing is left in shared memory. Before: Rerun's
/// file writer only logged "No space left on device", the run hung until the logger's health
/// deadline, and the cause was only in logger.log (a nearly full disk even ended "complete"
/// with a truncated recording).
#[test]
fn a_full_output_disk_stops_the_run_at_once_with_its_cause() {
    let run = TestRun::new("sup-full");
    let scn = scenario_with("sup-full", 30.0, "");
    let text = std::fs::read_to_string(&scn).unwrap().replacen(
        "[run]\n",
        "[run]\nmin_free_disk_mib = 1e11\n",
        1,
    );
    std::fs::write(&scn, text).unwrap();
    let (out, _) = supervise(&run, &scn, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    let last = err
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(
        last.contains("logger") && last.contains("no space left for the recording"),
        "last line: {last}\n{err}"
    );
    assert!(!err.contains("restarting"), "{err}");
    run.assert_clean();
}

/// Setup: a 30 s scenario with `sensors.pipeline = "images"` through the supervisor. Expected:
/// it runs the image chain's `render` and `features` (no `camera`), completes, and its
/// recording holds one row per estimate of the in-process run with identical values and the
/// in-process summary (the images cross shared memory, the features are bit for bit the
/// in-process step's); each camera view holds a JPEG image a frame; nothing is left in shared
/// memory.
#[test]
fn the_image_chain_runs_supervised_and_equals_the_in_process_run() {
    let run = TestRun::new("sup-img");
    let scn = scenario_with("sup-img", 30.0, "\n[sensors]\npipeline = \"images\"\n");
    let (out, dir) = supervise(&run, &scn, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let logs = dir.join("logs");
    assert!(logs.join("render.log").exists() && logs.join("features.log").exists());
    assert!(
        !logs.join("camera.log").exists(),
        "no camera process with images"
    );
    let (segments, killed) = segments_and_killed(&dir);
    assert_recording_matches_in_process(&run, &scn, &dir, &segments, &killed, "in-process summary");
    let report = check_recording(
        &segments,
        &killed,
        &run.artefacts.join("in-process/estimates.csv"),
    );
    for c in ["base", "ee"] {
        assert_eq!(report["images"][c].as_u64(), Some(31), "{report}");
    }
    run.assert_clean();
}

/// Setup: the image chain's 40 s run, paced at 4× real time. Fault: the renderer SIGKILLed at
/// 10 s, the extractor at 22 s. Expected recovery: the supervisor restarts each; the renderer
/// resumes from truth's history (the frames it renders again are skipped downstream as
/// already seen), the extractor from the image topic's history (its two frames are all the
/// renderer may have sent unhandled; it waited for the extractor meanwhile). Invariant:
/// nothing is lost: the recording holds every estimate of the uninterrupted in-process run
/// with identical values, and nothing is left in shared memory.
#[test]
fn the_image_chain_survives_its_processes_killed_mid_run() {
    let run = TestRun::new("sup-imgkill");
    let faults = "\n[sensors]\npipeline = \"images\"\n\
        [[faults]]\nkind = \"process_crash\"\nprocess = \"render\"\nat_s = 10.0\n\
        [[faults]]\nkind = \"process_crash\"\nprocess = \"features\"\nat_s = 22.0\n";
    let scn = scenario_with("sup-imgkill", 40.0, faults);
    let (out, dir) = supervise(&run, &scn, &["--real-time-factor", "4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for p in ["render", "features"] {
        assert!(
            err.contains(&format!("process_crash of {p}")),
            "no crash of {p}: {err}"
        );
    }
    let (segments, killed) = segments_and_killed(&dir);
    assert_recording_matches_in_process(&run, &scn, &dir, &segments, &killed, "in-process summary");
    run.assert_clean();
}
