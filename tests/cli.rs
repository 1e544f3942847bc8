//! The `smsnav` command line: exit codes and messages a user sees.

mod common;

use common::bin;
use std::process::Command;

fn repo() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn check_config_prints_the_resolved_default_scenario() {
    let out = Command::new(bin("smsnav"))
        .args(["check-config", "configs/default.toml"])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "duration_s = 600.0",
        "# Derived",
        "field of view",
        "actuated joints            7",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
    }
}

#[test]
fn a_bad_scenario_exits_2_naming_every_bad_field() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli-bad-config");
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy(
        repo().join("configs/robots/chaser.urdf"),
        dir.join("robots/chaser.urdf"),
    )
    .unwrap();
    let text = std::fs::read_to_string(repo().join("configs/default.toml"))
        .unwrap()
        .replace(
            "pixel_sigma_px = 1.0          # 1σ",
            "pixel_sigma_px = -1.0          # 1σ",
        )
        .replace("ut_alpha = 1.0", "ut_alpha = 0.0");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let out = Command::new(bin("smsnav"))
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sensors.cameras.base.pixel_sigma_px = -1.0: allowed [0, 50]"),
        "{err}"
    );
    assert!(
        err.contains("filter.ut_alpha = 0.0: allowed (0, 1]"),
        "{err}"
    );
    assert!(err.contains("2 problem(s)"), "{err}");
    assert_eq!(
        err.matches("pixel_sigma_px = -1.0").count(),
        1,
        "printed once: {err}"
    );
}

/// A reader that stops early (`smsnav visibility | head -n 2`): the tool ends quietly on the
/// closed pipe (SIGPIPE), without a panic or a backtrace.
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    use std::io::{BufRead, BufReader};
    let mut child = Command::new(bin("smsnav"))
        .args(["visibility", "configs/default.toml"])
        .current_dir(repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut reader = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    reader.read_line(&mut line).unwrap();
    assert!(line.starts_with("t_s,"), "{line}");
    drop(reader);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        out.status.signal(),
        Some(libc_sigpipe()),
        "{:?}",
        out.status
    );
}

fn libc_sigpipe() -> i32 {
    13 // SIGPIPE on Linux
}

#[test]
fn an_invalid_run_id_is_bad_input() {
    let out = Command::new(bin("smsnav"))
        .args(["ipc-clean", "--run-id", "Not_Valid"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid run id"));
}

// The config's limits are the shared-memory capacities, checked at compile time (the config
// crate does not depend on msgs; this test crate sees both).
const _: () = {
    assert!(smsnav_config::validate::MAX_JOINTS == smsnav_msgs::MAX_JOINTS);
    assert!(smsnav_config::validate::MAX_MARKER_ID == smsnav_msgs::MAX_MARKER_ID);
    assert!(2 * smsnav_config::validate::MAX_MARKERS <= smsnav_msgs::MAX_FEATURES);
};

fn dynamics(input: &str) -> std::process::Output {
    use std::io::Write;
    let mut child = Command::new(bin("smsnav"))
        .args(["dynamics", "--urdf"])
        .arg(repo().join("configs/robots/chaser.urdf"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn dynamics_tool_answers_json_and_names_bad_fields() {
    let zeros = |n: usize| format!("[{}]", vec!["0"; n].join(","));
    let ok = dynamics(&format!(
        r#"{{"states":[{{"q":{q},"qd":{q},"tau":{t}}}],"jacobians":[{{"frame":"tool0"}}]}}"#,
        q = zeros(7),
        t = zeros(13)
    ));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(
        text.contains(r#""nv":13"#) && text.contains(r#""frame":"tool0""#),
        "{text}"
    );
    let short = dynamics(&format!(
        r#"{{"states":[{{"q":{},"qd":{},"tau":{}}}]}}"#,
        zeros(6),
        zeros(7),
        zeros(13)
    ));
    assert_eq!(short.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&short.stderr).contains("states[0].q: length 6, expected 7"));
    // a zero quaternion used to be normalized into NaN output
    let zero_quat = dynamics(&format!(
        r#"{{"states":[{{"base_quaternion_xyzw":[0,0,0,0],"q":{q},"qd":{q},"tau":{t}}}]}}"#,
        q = zeros(7),
        t = zeros(13)
    ));
    assert_eq!(zero_quat.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&zero_quat.stderr).contains("states[0].base_quaternion_xyzw"),
        "{}",
        String::from_utf8_lossy(&zero_quat.stderr)
    );
    let frame = dynamics(r#"{"states":[],"jacobians":[{"frame":"nope"}]}"#);
    assert_eq!(frame.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&frame.stderr).contains("unknown frame \"nope\""));
}

/// `smsnav visibility` on a short run: one CSV row per camera frame. Its visible counts are
/// exactly what the camera step (the camera process's library code) reports for the same truth,
/// camera by camera; and since the target is a convex box, the corner opposite the camera is
/// always hidden by the box itself (or already behind the camera or outside the image).
#[test]
fn visibility_tool_agrees_with_the_camera_step_and_the_box_hides_a_corner() {
    let scn = common::scenario_with_duration("cli-visibility", 5.0);
    let out = Command::new(bin("smsnav"))
        .arg("visibility")
        .arg(&scn)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..3], ["t_s", "base_visible", "ee_visible"]);
    let rows: Vec<Vec<usize>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6, "frames at 0..=5 s");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for cam in ["base", "ee"] {
        let hidden = [
            col(&format!("{cam}_BehindCamera")),
            col(&format!("{cam}_OutsideImage")),
            col(&format!("{cam}_FaceTurnedAway")),
        ];
        for r in &rows {
            assert!(
                hidden.iter().map(|c| r[*c]).sum::<usize>() >= 1,
                "{cam}: every corner seen at once through a convex box: {r:?}"
            );
        }
    }
    // the same scenario through the camera step, in-process
    let s = smsnav_config::Scenario::load(&scn).unwrap();
    let mut truth =
        smsnav_pipeline::truth::TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let mut step = smsnav_pipeline::CameraStep::new(&s).unwrap();
    let mut counted = Vec::new();
    while let Some(sample) = truth.next_sample() {
        let (_, t, _, _) = sample.unwrap();
        if t.header.t_sim_ns % 1_000_000_000 != 0 {
            continue;
        }
        let (_, f) = step.on_truth(&t, false).unwrap().unwrap();
        let per = |c: u32| f.iter().filter(|x| x.camera == c).count();
        counted.push(vec![
            (t.header.t_sim_ns / 1_000_000_000) as usize,
            per(0),
            per(1),
        ]);
    }
    let tool: Vec<Vec<usize>> = rows.iter().map(|r| r[..3].to_vec()).collect();
    assert_eq!(tool, counted, "visibility tool vs camera step");
}

/// The default scenario shows the paper's Fig. 5 pattern: few markers are visible in the early
/// phase (first minute) compared with the middle of the run, and markers are visible in all but
/// a few frames.
#[test]
fn default_scenario_visibility_has_the_papers_pattern() {
    let out = Command::new(bin("smsnav"))
        .args(["visibility", "configs/default.toml"])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<usize>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 601);
    let mean = |lo: usize, hi: usize| {
        let sel: Vec<usize> = rows
            .iter()
            .filter(|r| r[0] >= lo && r[0] < hi)
            .map(|r| r[1] + r[2])
            .collect();
        sel.iter().sum::<usize>() as f64 / sel.len() as f64
    };
    let (early, middle) = (mean(0, 60), mean(150, 450));
    let empty = rows.iter().filter(|r| r[1] + r[2] == 0).count();
    eprintln!(
        "visible markers (both cameras): first minute {early:.2}, 150–450 s {middle:.2}; {empty} frames with none"
    );
    assert!(early < 0.7 * middle, "early {early} vs middle {middle}");
    assert!(empty <= 5, "{empty} frames without any marker");
}

/// Setup: an 8-run, 30 s campaign, once whole and once as two shards (run in the other order)
/// merged. Expected: the merge writes exactly the whole campaign's files (per-run records,
/// per-time ensemble statistics, part.bin), byte for byte, and so does a campaign stopped
/// after three runs and resumed; a rerun of one run reproduces its record; every run is ok; the runs differ
/// (each has its own initial draw and noise); a shard outside [0, N) exits 2 naming it.
/// Invariant: a run is a pure function of (scenario, campaign seed, index), and the ensemble
/// sums do not depend on how the runs are split.
#[test]
fn campaign_shards_merge_into_exactly_the_whole_campaign() {
    let scn = common::scenario_with_duration("cli-campaign", 30.0);
    let dir = scn.parent().unwrap().to_path_buf();
    for out in ["whole", "s0", "s1", "merged", "resumed", "bad"] {
        let _ = std::fs::remove_dir_all(dir.join(out));
    }
    let campaign = |extra: &[&str], out: &str| {
        let o = Command::new(bin("smsnav"))
            .args(["campaign", "run"])
            .arg(&scn)
            .args(["--runs", "8", "--seed", "5", "--out"])
            .arg(dir.join(out))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    campaign(&[], "whole");
    campaign(&["--shard", "1/2"], "s1");
    campaign(&["--shard", "0/2"], "s0");
    let o = Command::new(bin("smsnav"))
        .args(["campaign", "merge"])
        .args([dir.join("s1"), dir.join("s0")])
        .arg("--out")
        .arg(dir.join("merged"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["part.bin", "runs.csv", "stats.csv"] {
        let a = std::fs::read(dir.join("whole").join(f)).unwrap();
        let b = std::fs::read(dir.join("merged").join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the whole campaign and the merged shards"
        );
    }
    let runs = std::fs::read_to_string(dir.join("whole/runs.csv")).unwrap();
    let rows: Vec<&str> = runs.lines().skip(1).collect();
    assert_eq!(rows.len(), 8, "{runs}");
    assert!(
        rows.iter().all(|r| r.split(',').nth(2) == Some("ok")),
        "{runs}"
    );
    let rms: std::collections::BTreeSet<&str> =
        rows.iter().map(|r| r.split(',').nth(3).unwrap()).collect();
    assert_eq!(rms.len(), 8, "runs with identical errors: {runs}");
    let report = std::fs::read_to_string(dir.join("whole/report.md")).unwrap();
    assert!(
        report.contains("## Verdict") && report.contains("8 ok"),
        "{report}"
    );
    assert!(
        std::fs::metadata(dir.join("whole/campaign.rrd"))
            .unwrap()
            .len()
            > 10_000
    );

    // interrupted after 3 runs (--limit), then resumed: the whole campaign, byte for byte
    campaign(&["--limit", "3", "--checkpoint-every", "1"], "resumed");
    let manifest = std::fs::read_to_string(dir.join("resumed/manifest.json")).unwrap();
    assert!(manifest.contains("\"missing\": 5"), "{manifest}");
    assert!(!dir.join("resumed/report.md").exists());
    let o = Command::new(bin("smsnav"))
        .args(["campaign", "resume"])
        .arg(dir.join("resumed"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["part.bin", "runs.csv", "stats.csv"] {
        let a = std::fs::read(dir.join("whole").join(f)).unwrap();
        let b = std::fs::read(dir.join("resumed").join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the whole and the resumed campaign"
        );
    }
    // a run re-executed alone reproduces its record bit for bit
    let o = Command::new(bin("smsnav"))
        .args(["campaign", "rerun"])
        .arg(dir.join("merged"))
        .args(["--index", "5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("bit for bit"));
    assert!(dir.join("merged/run-5/estimates.csv").exists());
    // a second `run` into a campaign directory is refused (resume is the way on)
    let o = Command::new(bin("smsnav"))
        .args(["campaign", "run"])
        .arg(&scn)
        .arg("--out")
        .arg(dir.join("whole"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("campaign resume"));
    let o = Command::new(bin("smsnav"))
        .args(["campaign", "run"])
        .arg(&scn)
        .args(["--runs", "8", "--shard", "2/2", "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard = 2/2"));
}
