//! The truth process with real consumers (`smsnav ipc-probe tap`), over real shared memory.

mod common;

use common::{TestRun, bin, json_f64, json_u64, scenario_with_duration};
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(120);

fn tap_summary(p: &common::Proc) -> String {
    let out = p.stdout();
    out.lines()
        .find(|l| l.contains("\"role\":\"tap\""))
        .unwrap_or_else(|| panic!("no tap summary; stdout {out}; stderr {}", p.stderr()))
        .to_string()
}

/// Setup: a 5 s scenario, truth and one tap. Expected: truth publishes all 501 samples
/// (0…5 s every 10 ms) of state and commands, each exactly once, in order, at t = seq × 10 ms,
/// valid, the base 12–20 m away; both stop by themselves with exit code 0.
/// Invariant: nothing of the run is left in /dev/shm or the root path.
#[test]
fn truth_publishes_every_sample_at_the_declared_rate_and_stops_cleanly() {
    let run = TestRun::new("truth-rate");
    let scn = scenario_with_duration("truth-rate", 5.0);
    let cfg = scn.to_str().unwrap();
    let mut tap = run.spawn(
        "tap",
        &bin("smsnav"),
        &["ipc-probe", "tap", "--config", cfg],
    );
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "2"],
    );
    assert!(truth.wait(LIMIT).success(), "truth: {}", truth.stderr());
    assert!(tap.wait(LIMIT).success(), "tap: {}", tap.stderr());
    let line = tap_summary(&tap);
    assert_eq!(json_u64(&line, "truth"), Some(501), "{line}");
    assert_eq!(json_u64(&line, "commands"), Some(501), "{line}");
    assert_eq!(json_u64(&line, "errors"), Some(0), "{line}");
    let range = json_f64(&line, "min_range_m").unwrap();
    assert!((12.0..=20.0).contains(&range), "base at {range} m: {line}");
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}

/// Setup: a 20 s scenario (2001 samples, four times a subscriber's buffer) and a tap that takes
/// 3 ms per sample, three times slower than truth.
/// Expected: flow control holds truth back; the tap receives every sample (none overwritten).
#[test]
fn a_slow_consumer_loses_no_sample() {
    let run = TestRun::new("truth-slow");
    let scn = scenario_with_duration("truth-slow", 20.0);
    let cfg = scn.to_str().unwrap();
    let mut tap = run.spawn(
        "tap",
        &bin("smsnav"),
        &["ipc-probe", "tap", "--config", cfg, "--delay-ms", "3"],
    );
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "2"],
    );
    assert!(truth.wait(LIMIT).success(), "truth: {}", truth.stderr());
    assert!(
        tap.wait(LIMIT).success(),
        "tap: {}\n{}",
        tap.stderr(),
        tap.stdout()
    );
    let line = tap_summary(&tap);
    assert_eq!(json_u64(&line, "truth"), Some(2001), "{line}");
    assert_eq!(json_u64(&line, "errors"), Some(0), "{line}");
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}

/// Setup: truth with a 2 s grace period and one tap three times slower than truth.
/// Fault: the tap is frozen (SIGSTOP) once it has reported progress.
/// Expected recovery: truth reports that it stopped waiting for the silent consumer (exactly
/// one drop event; its longest flow-control wait more than half the grace period, so it did
/// wait — the grace runs from the tap's last report, and truth may first use what is left of
/// its 1024-sample window — and far below the 60 s bound of this test: by construction at most
/// grace + one 50 ms poll), and finishes the run by itself (exit 0).
/// Invariant: a hung consumer never blocks truth forever; the domain is clean afterwards.
#[test]
fn a_hung_consumer_does_not_block_truth_forever() {
    let run = TestRun::new("truth-hung");
    let scn = scenario_with_duration("truth-hung", 20.0);
    let cfg = scn.to_str().unwrap();
    let mut tap = run.spawn(
        "tap",
        &bin("smsnav"),
        &["ipc-probe", "tap", "--config", cfg, "--delay-ms", "3"],
    );
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "2", "--grace-s", "2"],
    );
    // freeze the consumer once the run is under way (an observable event, not a fixed sleep)
    let deadline = Instant::now() + Duration::from_secs(60);
    while !tap.stdout().contains("progress 199") {
        assert!(
            Instant::now() < deadline,
            "tap made no progress: {}",
            tap.stderr()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    tap.signal("STOP");
    let status = truth.wait(Duration::from_secs(60));
    tap.signal("CONT");
    tap.signal("KILL");
    let _ = tap.wait(Duration::from_secs(20));
    assert!(status.success(), "truth: {}", truth.stderr());
    let out = truth.stdout();
    let line = out
        .lines()
        .find(|l| l.contains("\"role\":\"truth\""))
        .unwrap_or_else(|| panic!("no truth summary: {out}"));
    assert_eq!(json_u64(line, "samples"), Some(2001), "{line}");
    assert_eq!(json_u64(line, "dropped_consumers"), Some(1), "{line}");
    let waited = json_f64(line, "max_flow_wait_s").unwrap();
    assert!(
        waited > 1.0 && waited < 10.0,
        "truth waited {waited} s for the frozen consumer (grace 2 s): {line}"
    );
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}

#[test]
fn truth_exits_2_on_a_bad_scenario_naming_the_field() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("truth-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/default.toml"),
    )
    .unwrap()
    .replace("truth_rate_hz = 100.0", "truth_rate_hz = -100.0")
    .replace(
        "urdf = \"robots/chaser.urdf\"",
        "urdf = \"../../../../configs/robots/chaser.urdf\"",
    );
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let out = std::process::Command::new(bin("smsnav-truth"))
        .arg("--config")
        .arg(&path)
        .args(["--run-id", "t-bad-truth"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("run.truth_rate_hz = -100.0"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Setup: a 2 s scenario paced at 20× real time. Expected: every sample arrives, and the run
/// takes at least 2 s / 20 of wall time (pacing never runs ahead of the clock; a lower bound,
/// so the check cannot be flaky).
#[test]
fn paced_mode_publishes_every_sample_no_faster_than_the_real_time_factor() {
    let run = TestRun::new("truth-paced");
    let scn = scenario_with_duration("truth-paced", 2.0);
    let cfg = scn.to_str().unwrap();
    let mut tap = run.spawn(
        "tap",
        &bin("smsnav"),
        &["ipc-probe", "tap", "--config", cfg],
    );
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &[
            "--config",
            cfg,
            "--consumers",
            "2",
            "--real-time-factor",
            "20",
        ],
    );
    assert!(truth.wait(LIMIT).success(), "truth: {}", truth.stderr());
    assert!(tap.wait(LIMIT).success(), "tap: {}", tap.stderr());
    assert_eq!(json_u64(&tap_summary(&tap), "truth"), Some(201));
    let out = truth.stdout();
    let wall: f64 = out
        .split("\"wall_s\":")
        .nth(1)
        .and_then(|s| s.split([',', '}']).next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        wall >= 0.099,
        "paced run took {wall} s of wall time, less than 2 s / 20"
    );
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}

/// Setup: truth (grace 10 s: room for a restart on a loaded machine) and a tap three times
/// slower than truth, 20 s scenario.
/// Fault: the tap is SIGKILLed mid-run and a new one is started at once (`--resume`, as the
/// supervisor would restart it). Expected recovery: truth holds within its window and the grace
/// period, the new tap catches up from the services' history, and the run completes.
/// Invariant: nothing is lost: the new tap's first sample is no later than the sample after the
/// last progress the killed one reported, and from there it receives every sample to the end.
#[test]
fn a_consumer_restarted_within_the_grace_period_loses_nothing() {
    let run = TestRun::new("truth-restart");
    let scn = scenario_with_duration("truth-restart", 20.0);
    let cfg = scn.to_str().unwrap();
    let smsnav = bin("smsnav");
    let mut tap1 = run.spawn(
        "tap1",
        &smsnav,
        &["ipc-probe", "tap", "--config", cfg, "--delay-ms", "3"],
    );
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "2", "--grace-s", "10"],
    );
    // wait (bounded) until the first tap has reported some progress, then kill it
    let deadline = Instant::now() + Duration::from_secs(30);
    while !tap1.stdout().contains("progress 999") {
        assert!(
            Instant::now() < deadline,
            "tap1 made no progress: {}",
            tap1.stderr()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    tap1.signal("KILL");
    let _ = tap1.wait(Duration::from_secs(20));
    let last_reported: u64 = tap1
        .stdout()
        .lines()
        .filter_map(|l| {
            l.strip_prefix("progress ")
                .and_then(|s| s.trim().parse().ok())
        })
        .max()
        .expect("progress lines");
    let mut tap2 = run.spawn(
        "tap2",
        &smsnav,
        &["ipc-probe", "tap", "--config", cfg, "--resume"],
    );
    assert!(truth.wait(LIMIT).success(), "truth: {}", truth.stderr());
    assert!(
        tap2.wait(LIMIT).success(),
        "tap2: {}\n{}",
        tap2.stderr(),
        tap2.stdout()
    );
    let line = tap_summary(&tap2);
    let first = json_u64(&line, "first_seq").unwrap();
    eprintln!(
        "killed tap reported up to sample {last_reported}; its replacement started at {first}: {line}"
    );
    assert!(
        first <= last_reported + 1,
        "samples {}..{first} were lost",
        last_reported + 1
    );
    assert_eq!(json_u64(&line, "errors"), Some(0), "{line}");
    assert_eq!(json_u64(&line, "truth"), Some(2001 - first), "{line}");
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
}
