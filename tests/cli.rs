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
