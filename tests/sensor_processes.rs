//! The camera and encoder processes behind a real truth process, checked by
//! `smsnav ipc-probe sensors`.

mod common;

use common::{TestRun, bin, json_u64, scenario_with};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);

/// Runs truth, camera, encoders and the checker on `scenario`; returns the checker's summary.
fn pipeline(tag: &str, scenario: &std::path::Path) -> String {
    pipeline_with(tag, scenario, false).0
}

/// Runs truth, the cameras — `smsnav-camera`, or with `images` the image chain's
/// `smsnav-render` and `smsnav-features` — encoders and the checker on `scenario`; returns the
/// checker's summary and the camera processes' last stdout lines.
fn pipeline_with(tag: &str, scenario: &std::path::Path, images: bool) -> (String, Vec<String>) {
    let run = TestRun::new(tag);
    let cfg = scenario.to_str().unwrap();
    let mut check = run.spawn(
        "check",
        &bin("smsnav"),
        &["ipc-probe", "sensors", "--config", cfg],
    );
    let names: &[&str] = if images {
        &["features", "render"]
    } else {
        &["camera"]
    };
    let mut cameras: Vec<_> = names
        .iter()
        .map(|n| run.spawn(n, &bin(&format!("smsnav-{n}")), &["--config", cfg]))
        .collect();
    let mut encoders = run.spawn("encoders", &bin("smsnav-encoders"), &["--config", cfg]);
    let mut controller = run.spawn_controller(cfg);
    let consumers = (3 + names.len()).to_string();
    let mut truth = run.spawn(
        "truth",
        &bin("smsnav-truth"),
        &["--config", cfg, "--consumers", &consumers],
    );
    for p in [&mut truth, &mut encoders, &mut check]
        .into_iter()
        .chain(cameras.iter_mut())
    {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    let out = check.stdout();
    let line = out
        .lines()
        .find(|l| l.contains("\"role\":\"sensors\""))
        .unwrap_or_else(|| panic!("{out}"))
        .to_string();
    let summaries = cameras
        .iter()
        .map(|c| c.stdout().lines().last().unwrap_or_default().to_string())
        .collect();
    drop((truth, cameras, encoders, check));
    assert!(
        controller.wait(LIMIT).success(),
        "controller: {}",
        controller.stderr()
    );
    run.assert_clean();
    (line, summaries)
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

/// Setup: a 20 s run with `sensors.pipeline = "images"`: `smsnav-render` renders each frame
/// into shared memory, `smsnav-features` extracts its markers there. Expected: the feature
/// frames are bit for bit what the in-process camera step computes (both halves in one
/// process), every frame is extracted, and the images are not the projections.
#[test]
fn the_image_chain_gives_the_same_features_through_ipc_as_in_process() {
    let images = "\n[sensors]\npipeline = \"images\"\n";
    let (a, procs) = pipeline_with("sens-img", &scenario_with("sens-img", 20.0, images), true);
    assert_eq!(json_u64(&a, "frames"), Some(21), "{a}");
    assert_eq!(json_u64(&a, "missed_frames"), Some(0), "{a}");
    assert_eq!(json_u64(&a, "errors"), Some(0), "{a}");
    let (_, frames, features, local) = in_process(&scenario_with("sens-img", 20.0, images));
    assert!(
        features > 0,
        "the image chain finds markers in the first 20 s"
    );
    assert_eq!(json_u64(&a, "frames"), Some(frames), "{a}");
    assert_eq!(json_u64(&a, "features"), Some(features), "{a}");
    assert_eq!(digest(&a), local, "IPC vs in-process: {a}");
    assert_eq!(json_u64(&procs[0], "images"), Some(21), "{procs:?}");
    assert_eq!(json_u64(&procs[1], "frames"), Some(21), "{procs:?}");
    let projected = pipeline("sens-proj", &scenario_with("sens-proj", 20.0, ""));
    assert_ne!(
        digest(&a),
        digest(&projected),
        "the images are not the projections"
    );
}

/// Setup: the image chain's 20 s run. Fault: the EE camera's frame headers corrupted over
/// [5, 8) s (`corrupt_image_header`: a flipped high bit in the image width). Expected: the
/// extractor's transport validation rejects those three frames and counts them, never reads
/// their pixels, publishes no feature frame for them and goes on; what it publishes is bit for
/// bit the in-process step's, which refuses the same frames.
#[test]
fn a_corrupted_image_header_is_rejected_and_counted_and_the_chain_goes_on() {
    let cfg = "\n[sensors]\npipeline = \"images\"\n\n[[faults]]\nkind = \"corrupt_image_header\"\ncamera = \"ee\"\nstart_s = 5.0\nend_s = 8.0\n";
    let scenario = scenario_with("sens-hdr", 20.0, cfg);
    let (a, procs) = pipeline_with("sens-hdr", &scenario, true);
    assert_eq!(json_u64(&procs[0], "rejected"), Some(3), "{procs:?}");
    assert_eq!(json_u64(&procs[0], "frames"), Some(18), "{procs:?}");
    assert_eq!(json_u64(&a, "frames"), Some(18), "{a}");
    assert_eq!(json_u64(&a, "missed_frames"), Some(3), "{a}");
    assert_eq!(json_u64(&a, "errors"), Some(0), "{a}");
    let (_, frames, _, local) = in_process(&scenario);
    assert_eq!(frames, 18);
    assert_eq!(digest(&a), local, "IPC vs in-process: {a}");
}
