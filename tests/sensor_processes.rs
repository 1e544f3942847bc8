//! The camera and encoder processes behind a real truth process, checked by
//! `smsnav ipc-probe sensors`.

mod common;

use common::{TestRun, bin, json_u64, scenario_with};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);

/// Runs truth, camera, encoders and the checker on `scenario`; returns the checker's summary.
fn pipeline(tag: &str, scenario: &std::path::Path) -> String {
    let run = TestRun::new(tag);
    let cfg = scenario.to_str().unwrap();
    let mut check = run.spawn(
        "check",
        &bin("smsnav"),
        &["ipc-probe", "sensors", "--config", cfg],
    );
    let mut camera = run.spawn("camera", &bin("smsnav-camera"), &["--config", cfg]);
    let mut encoders = run.spawn("encoders", &bin("smsnav-encoders"), &["--config", cfg]);
    let mut controller = run.spawn_controller(cfg);
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", "4"],
    );
    for p in [&mut truth, &mut camera, &mut encoders, &mut check] {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    let out = check.stdout();
    let line = out
        .lines()
        .find(|l| l.contains("\"role\":\"sensors\""))
        .unwrap_or_else(|| panic!("{out}"))
        .to_string();
    drop((truth, camera, encoders, check));
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
    line
}

/// The same measurements computed in-process with the library steps the processes wrap:
/// (joint readings, frames, features, digest).
fn in_process(scenario: &std::path::Path) -> (u64, u64, u64, String) {
    use smsnav_pipeline::{CameraStep, EncoderStep, SensorDigest, truth::TruthRun};
    let s = smsnav_config::Scenario::load(scenario).unwrap();
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let (mut camera, mut encoders) = (CameraStep::new(&s).unwrap(), EncoderStep::new(&s));
    let (mut digest, mut features) = (SensorDigest::default(), 0u64);
    while let Some(sample) = truth.next_sample() {
        let (_, t, _, _) = sample.unwrap();
        let last = t.header.flags & smsnav_msgs::FLAG_END_OF_RUN != 0;
        if let Some(j) = encoders.on_truth(&t, last).unwrap() {
            digest.add_joints(&j);
        }
        if let Some((h, f)) = camera.on_truth(&t, last).unwrap() {
            digest.add_frame(&h, f);
            features += f.len() as u64;
        }
    }
    (
        encoders.readings(),
        camera.frames(),
        features,
        format!("{:016x}", digest.value()),
    )
}

fn digest(line: &str) -> &str {
    line.split("\"digest\":\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap()
}

/// Setup: a 5 s run of truth, camera and encoders. Expected: 501 joint readings at 10 ms and 6
/// feature frames at 1 s, all valid and in order, ending with the run; run again with the same
/// seed, every reading and pixel is bit-identical (same digest); another seed differs.
#[test]
fn camera_and_encoders_publish_every_measurement_and_same_seed_gives_same_measurements() {
    let a = pipeline("sens-a", &scenario_with("sens-a", 5.0, ""));
    let b = pipeline("sens-b", &scenario_with("sens-b", 5.0, ""));
    assert_eq!(json_u64(&a, "joints"), Some(501), "{a}");
    assert_eq!(json_u64(&a, "frames"), Some(6), "{a}");
    assert_eq!(json_u64(&a, "errors"), Some(0), "{a}");
    assert!(json_u64(&a, "features").unwrap() > 0, "{a}");
    assert_eq!(digest(&a), digest(&b), "same scenario and seed: {a} vs {b}");
    // the processes publish exactly what the library computes in-process: every count, angle,
    // rate, mask and pixel (the digest covers every field)
    let (joints, frames, features, local) = in_process(&scenario_with("sens-a", 5.0, ""));
    assert_eq!(json_u64(&a, "joints"), Some(joints), "{a}");
    assert_eq!(json_u64(&a, "frames"), Some(frames), "{a}");
    assert_eq!(json_u64(&a, "features"), Some(features), "{a}");
    assert_eq!(digest(&a), local, "IPC vs in-process: {a}");
    let text = std::fs::read_to_string(scenario_with("sens-c", 5.0, ""))
        .unwrap()
        .replace("seed = 20240717", "seed = 7");
    let other = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("scenarios/sens-c/scenario.toml");
    std::fs::write(&other, text).unwrap();
    let c = pipeline("sens-c", &other);
    assert_ne!(
        digest(&a),
        digest(&c),
        "another seed must change the measurements"
    );
}

/// Setup: the same run with NaN pixels on the EE camera over [1, 3) s. Fault: every EE feature
/// in the window is NaN. Expected: the checker sees unusable features only with the fault,
/// and the processes keep running and end normally.
#[test]
fn a_nan_pixel_fault_reaches_the_feature_stream_only_when_configured() {
    let fault = "\n[[faults]]\nkind = \"nan_pixels\"\ncamera = \"ee\"\nstart_s = 1.0\nend_s = 3.0\nprobability = 1.0\n";
    let with = pipeline("sens-nan", &scenario_with("sens-nan", 5.0, fault));
    let without = pipeline("sens-clean", &scenario_with("sens-clean", 5.0, ""));
    assert_eq!(
        json_u64(&without, "unusable_features"),
        Some(0),
        "{without}"
    );
    let bad = json_u64(&with, "unusable_features").unwrap();
    assert!(bad > 0, "{with}");
    // only the EE camera (bit 1), only inside [1, 3) s
    assert_eq!(
        json_u64(&with, "unusable_camera_mask"),
        Some(0b10),
        "{with}"
    );
    let first = json_u64(&with, "unusable_first_t_ns").unwrap();
    let last = json_u64(&with, "unusable_last_t_ns").unwrap();
    assert!(
        first >= 1_000_000_000 && last < 3_000_000_000,
        "unusable features at {first}..={last} ns: {with}"
    );
    assert_eq!(
        json_u64(&with, "features"),
        json_u64(&without, "features"),
        "NaN pixels are reported, not dropped"
    );
}

/// Setup: a 20 s run with `sensors.pipeline = "images"`: the camera process renders each
/// frame and extracts its markers. Expected: every feature carries the extractor's covariance,
/// and the process publishes bit for bit what the in-process camera step computes.
#[test]
fn the_image_chain_gives_the_same_features_through_ipc_as_in_process() {
    let images = "\n[sensors]\npipeline = \"images\"\n";
    let a = pipeline("sens-img", &scenario_with("sens-img", 20.0, images));
    assert_eq!(json_u64(&a, "frames"), Some(21), "{a}");
    assert_eq!(json_u64(&a, "errors"), Some(0), "{a}");
    let (_, frames, features, local) = in_process(&scenario_with("sens-img", 20.0, images));
    assert!(
        features > 0,
        "the image chain finds markers in the first 20 s"
    );
    assert_eq!(json_u64(&a, "frames"), Some(frames), "{a}");
    assert_eq!(json_u64(&a, "features"), Some(features), "{a}");
    assert_eq!(digest(&a), local, "IPC vs in-process: {a}");
    let projected = pipeline("sens-proj", &scenario_with("sens-proj", 20.0, ""));
    assert_ne!(
        digest(&a),
        digest(&projected),
        "the images are not the projections"
    );
}
