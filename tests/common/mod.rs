//! Harness for multi-process tests: the workspace's real binaries, one isolated IPC domain per
//! test, kill-on-drop children, bounded waits only, logs kept under the target directory.

#![allow(dead_code)]

use smsnav_runtime::{IpcDomain, RunId};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// Path of a workspace binary: `$SMSNAV_BIN_DIR/<name>`, else next to this test executable's
/// directory (`target/<profile>/`). The test command builds all binaries first.
pub fn bin(name: &str) -> PathBuf {
    let dir = std::env::var_os("SMSNAV_BIN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let exe = std::env::current_exe().expect("current exe");
            exe.parent()
                .and_then(Path::parent)
                .expect("target dir")
                .to_path_buf()
        });
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not found: build the binaries first (cargo build --release --workspace --bins) or set SMSNAV_BIN_DIR",
        path.display()
    );
    path
}

/// One test's run: a unique run id, its IPC domain and an artefact directory.
/// [`TestRun::assert_clean`] tears the domain down and checks that nothing is left; dropping it
/// tears down what is left after a failure.
pub struct TestRun {
    pub run_id: String,
    pub domain: IpcDomain,
    pub artefacts: PathBuf,
}

impl TestRun {
    /// A run named after the test (`tag`), unique per test process.
    pub fn new(tag: &str) -> TestRun {
        let run_id = format!("t{}-{tag}", std::process::id());
        let domain = IpcDomain::new(&RunId::new(&run_id).expect("valid run id")).expect("domain");
        // A previous crashed attempt with the same id (pid reuse) must not leak into this one.
        let _ = domain.remove();
        let artefacts = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join("mp-tests")
            .join(&run_id);
        std::fs::create_dir_all(&artefacts).expect("artefact dir");
        TestRun {
            run_id,
            domain,
            artefacts,
        }
    }

    /// Spawns `bin` with `args` (plus `--run-id`), stdout and stderr to artefact files.
    pub fn spawn(&self, name: &str, bin: &Path, args: &[&str]) -> Proc {
        let out = std::fs::File::create(self.artefacts.join(format!("{name}.out"))).unwrap();
        let err = std::fs::File::create(self.artefacts.join(format!("{name}.err"))).unwrap();
        let child = Command::new(bin)
            .args(args)
            .args(["--run-id", &self.run_id])
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {}: {e}", bin.display()));
        Proc {
            child: Some(child),
            name: name.to_string(),
            artefacts: self.artefacts.clone(),
        }
    }

    /// Spawns the controller of scenario `cfg` (the flight software truth waits for: count it
    /// among truth's `--consumers`).
    pub fn spawn_controller(&self, cfg: &str) -> Proc {
        self.spawn("controller", &bin("smsnav-controller"), &["--config", cfg])
    }

    /// Waits (bounded by `timeout`) until a node of this run is alive.
    pub fn wait_for_node(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.domain.alive_nodes().unwrap() == 0 {
            assert!(
                Instant::now() < deadline,
                "no node of {} appeared within {timeout:?}",
                self.run_id
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Tears the domain down (all children must have exited) and asserts nothing is left in
    /// `/dev/shm` or the root path.
    pub fn assert_clean(&self) {
        assert_eq!(
            self.domain.alive_nodes().unwrap(),
            0,
            "nodes still alive in {}",
            self.run_id
        );
        self.domain.remove().expect("remove domain");
        let left = self.domain.leftovers();
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

impl Drop for TestRun {
    /// Best-effort teardown, also when a test fails: declare `TestRun` before its [`Proc`]s so
    /// the children are killed and reaped first. The artefacts (logs) are kept.
    fn drop(&mut self) {
        let _ = self.domain.remove();
    }
}

/// A child process that is killed and reaped when dropped.
pub struct Proc {
    child: Option<Child>,
    pub name: String,
    artefacts: PathBuf,
}

impl Proc {
    /// Waits at most `timeout` for the process to exit; kills it (and panics) otherwise.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("not yet reaped");
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                self.child = None;
                return status;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                self.child = None;
                panic!(
                    "{} did not exit within {timeout:?}; logs: {}",
                    self.name,
                    self.artefacts.display()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// Sends a signal (`kill -<sig>`).
    pub fn signal(&self, sig: &str) {
        let status = Command::new("kill")
            .args([&format!("-{sig}"), &self.pid().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }

    /// Its captured stdout.
    pub fn stdout(&self) -> String {
        std::fs::read_to_string(self.artefacts.join(format!("{}.out", self.name)))
            .unwrap_or_default()
    }

    /// Its captured stderr.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(self.artefacts.join(format!("{}.err", self.name)))
            .unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Extracts `"key":<number>` from a one-line JSON summary.
pub fn json_u64(line: &str, key: &str) -> Option<u64> {
    let pat = format!("\"{key}\":");
    let rest = &line[line.find(&pat)? + pat.len()..];
    rest.split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// The number after `"key":` in a JSON line.
pub fn json_f64(line: &str, key: &str) -> Option<f64> {
    let pat = format!("\"{key}\":");
    let rest = &line[line.find(&pat)? + pat.len()..];
    rest.split(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
        .next()?
        .parse()
        .ok()
}

/// A copy of the default scenario with `duration_s` changed (and the robot beside it), under the
/// target's temporary directory; returns its path.
pub fn scenario_with_duration(tag: &str, duration_s: f64) -> PathBuf {
    scenario_with(tag, duration_s, "")
}

/// Like [`scenario_with_duration`], with `extra` TOML appended (e.g. `[[faults]]`).
pub fn scenario_with(tag: &str, duration_s: f64, extra: &str) -> PathBuf {
    scenario_copy(tag, "default.toml", |text| {
        let old = "duration_s = 600.0 ";
        assert!(text.contains(old), "default.toml changed its duration line");
        text.replace(old, &format!("duration_s = {duration_s:.1} ")) + extra
    })
}

/// `configs/closed_loop.toml` copied under the test's scenarios with `edit` applied to its
/// text.
pub fn closed_loop_scenario(tag: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    scenario_copy(tag, "closed_loop.toml", edit)
}

/// `configs/<name>` with `edit` applied to its text, its robot and the tuning scenario it may
/// name beside it, under the target's temporary directory; returns its path.
fn scenario_copy(tag: &str, name: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("scenarios")
        .join(tag);
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy(
        repo.join("configs/robots/chaser.urdf"),
        dir.join("robots/chaser.urdf"),
    )
    .unwrap();
    std::fs::copy(repo.join("configs/tuning.toml"), dir.join("tuning.toml")).unwrap();
    let text = std::fs::read_to_string(repo.join("configs").join(name)).unwrap();
    let path = dir.join("scenario.toml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// `smsnav estimate` on `cfg` into `out` (no bound): the estimates the pipeline must publish
/// (it equals the in-process run bit for bit) and the in-process `summary.json`.
pub fn in_process_estimate(cfg: &Path, out: &Path) -> serde_json::Value {
    let status = Command::new(bin("smsnav"))
        .arg("estimate")
        .arg(cfg)
        .args(["--no-bound", "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "smsnav estimate failed");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// A run directory's recording segments in order (`run.rrd`, `run.1.rrd`, …).
pub fn segments_of(dir: &Path) -> Vec<PathBuf> {
    let mut segments: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rrd"))
        .collect();
    segments.sort_by_key(|p| {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        name.split('.')
            .nth(1)
            .and_then(|k| k.parse::<u32>().ok())
            .unwrap_or(0)
    });
    segments
}

/// `tests/oracle/check_recording.py` (the Python rerun-sdk) on `segments` against the
/// published `estimates` (`no_footer`: segments of killed loggers); its JSON report.
pub fn check_recording(
    segments: &[PathBuf],
    no_footer: &[usize],
    estimates: &Path,
) -> serde_json::Value {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut cmd = Command::new("python3");
    cmd.arg(repo.join("tests/oracle/check_recording.py"))
        .arg("--rrd")
        .args(segments)
        .arg("--estimates")
        .arg(estimates);
    if !no_footer.is_empty() {
        cmd.arg("--no-footer")
            .args(no_footer.iter().map(|k| k.to_string()));
    }
    let out = cmd.output().expect("python3");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "check_recording failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect("report JSON")
}

/// The figures of a `summary.json` that a recorded run and the in-process run must share.
pub fn summary_figures(v: &serde_json::Value) -> Vec<(String, Option<f64>)> {
    let mut out = Vec::new();
    for body in ["base", "ee", "kinematic_ee"] {
        for k in ["rms_position_mm", "rms_attitude_deg"] {
            out.push((format!("{body}.{k}"), v[body][k].as_f64()));
        }
    }
    for k in ["mean_nis", "inside_3sigma_min", "estimates", "updates"] {
        out.push((k.to_string(), v[k].as_f64()));
    }
    out
}

/// The checks every recorded run shares: `smsnav estimate` of `scn` into the run's artefacts,
/// the recording `segments` (`no_footer`: killed loggers') against its estimates (one row per
/// estimate, same values), and the logger's summary against the in-process one
/// (`what`: the assertion's label). Returns the logger's summary.
pub fn assert_recording_matches_in_process(
    run: &TestRun,
    scn: &Path,
    dir: &Path,
    segments: &[PathBuf],
    no_footer: &[usize],
    what: &str,
) -> serde_json::Value {
    let reference = run.artefacts.join("in-process");
    let inproc = in_process_estimate(scn, &reference);
    let report = check_recording(segments, no_footer, &reference.join("estimates.csv"));
    assert_eq!(
        report["rows"].as_u64(),
        inproc["estimates"].as_u64(),
        "{report}"
    );
    let logged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary_figures(&logged), summary_figures(&inproc), "{what}");
    logged
}

/// The longest a supervised test run may take.
pub const SUPERVISE_LIMIT: Duration = Duration::from_secs(300);

/// Runs the supervisor on `cfg` for `run` (its run id, output under the artefacts), bounded.
pub fn supervise(run: &TestRun, cfg: &Path, extra: &[&str]) -> (Output, PathBuf) {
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
    let deadline = Instant::now() + SUPERVISE_LIMIT;
    while child.try_wait().expect("try_wait").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "supervisor did not finish within {SUPERVISE_LIMIT:?}: {}",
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
