use super::*;
use std::path::PathBuf;

fn default_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml")
}

fn default_text() -> String {
    std::fs::read_to_string(default_path()).unwrap()
}

fn load_edited(edit: impl FnOnce(&mut toml::Table)) -> Result<Scenario, ConfigError> {
    let mut table: toml::Table = toml::from_str(&default_text()).unwrap();
    edit(&mut table);
    Scenario::from_toml(&toml::to_string(&table).unwrap(), &default_path())
}

fn issues(r: Result<Scenario, ConfigError>) -> Vec<Issue> {
    match r {
        Err(ConfigError::Invalid { issues, .. }) => issues,
        other => panic!("expected Invalid, got {other:?}"),
    }
}

fn set(t: &mut toml::Table, path: &str, v: toml::Value) {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().unwrap();
    let mut cur = t;
    for p in parts {
        cur = cur.get_mut(p).unwrap().as_table_mut().unwrap();
    }
    cur.insert(last.to_string(), v);
}

#[test]
fn default_scenario_is_valid_with_derived_quantities() {
    let s = Scenario::load(&default_path()).unwrap();
    assert_eq!(s.truth_period_ns, 10_000_000);
    assert_eq!(s.integration_step_ns, 2_500_000);
    assert_eq!(s.camera_period_ns, [1_000_000_000; 2]);
    assert_eq!(s.encoder_period_ns, 10_000_000);
    assert_eq!(s.duration_ns, 600_000_000_000);
    assert_eq!(s.n_joints, 7);
    assert_eq!(s.file.target.markers.len(), 8);
    // 500 km circular orbit: period 5677 s (Vallado's 94.6 min)
    assert!(
        (s.orbit_period_s() - 5676.98).abs() < 0.1,
        "{}",
        s.orbit_period_s()
    );
    let report = s.report();
    for needle in [
        "fx_px = 1662.8",
        "period 5677.0 s",
        "λ = 1",
        "actuated joints            7",
    ] {
        assert!(
            report.contains(needle),
            "report lacks {needle:?}:\n{report}"
        );
    }
}

#[test]
fn the_report_is_itself_a_loadable_scenario() {
    let s = Scenario::load(&default_path()).unwrap();
    let report = s.report();
    let toml_part = report.split("# Derived").next().unwrap();
    let again = Scenario::from_toml(toml_part, &default_path()).unwrap();
    assert_eq!(again.file, s.file);
}

#[test]
fn unknown_field_is_a_parse_error_naming_it() {
    let text = default_text().replace("[run]\n", "[run]\nduraton_s = 5.0\n");
    match Scenario::from_toml(&text, &default_path()) {
        Err(ConfigError::Parse { message, .. }) => {
            assert!(message.contains("duraton_s"), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn every_problem_is_reported_at_once_with_field_value_and_range() {
    let found = issues(load_edited(|t| {
        set(t, "run.duration_s", (-5.0).into());
        set(t, "sensors.cameras.base.fx_px", 0.0.into());
        set(t, "filter.grp_a", 1.5.into());
        set(t, "orbit.eccentricity", 0.95.into());
    }));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    for f in [
        "run.duration_s",
        "sensors.cameras.base.fx_px",
        "filter.grp_a",
        "orbit.eccentricity",
    ] {
        assert!(fields.contains(&f), "{f} missing from {fields:?}");
    }
    let grp = found.iter().find(|i| i.field == "filter.grp_a").unwrap();
    assert_eq!(grp.value, "1.5");
    assert_eq!(grp.allowed, "[0, 1]");
    let text = ConfigError::Invalid {
        path: "x".into(),
        issues: found.clone(),
    }
    .to_string();
    assert!(
        text.contains("filter.grp_a = 1.5: allowed [0, 1]"),
        "{text}"
    );
}

#[test]
fn rates_must_give_whole_ns_periods_that_fit_the_truth_clock() {
    let found = issues(load_edited(|t| {
        set(t, "run.truth_rate_hz", 3.0.into()); // 333 333 333.3 ns
    }));
    assert!(
        found.iter().any(|i| i.field == "run.truth_rate_hz"),
        "{found:?}"
    );
    let found = issues(load_edited(|t| {
        set(t, "sensors.encoders.rate_hz", 300.0.into()); // period not a multiple of 10 ms
        set(t, "sensors.cameras.ee.rate_hz", 2.0.into()); // faster than the paper's 1 Hz
        set(t, "run.integration_step_s", 0.003.into()); // does not divide 10 ms
    }));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    assert!(fields.contains(&"sensors.encoders.rate_hz"), "{fields:?}");
    assert!(fields.contains(&"sensors.cameras.ee.rate_hz"), "{fields:?}");
    assert!(fields.contains(&"run.integration_step_s"), "{fields:?}");
    // whole-ns periods that are no multiple of the 10 ms truth period: 1.005 s and 25 ms
    let found = issues(load_edited(|t| {
        set(t, "sensors.cameras.base.rate_hz", (1.0 / 1.005).into());
        set(t, "sensors.encoders.rate_hz", 40.0.into());
    }));
    for field in ["sensors.cameras.base.rate_hz", "sensors.encoders.rate_hz"] {
        let issue = found.iter().find(|i| i.field == field);
        assert!(
            issue.is_some_and(|i| i.to_string().contains("multiple of the truth period")),
            "{field}: {found:?}"
        );
    }
}

#[test]
fn the_truth_state_base_pd_is_refused_and_closed_loop_needs_a_capture_section() {
    let s = Scenario::load(&default_path()).unwrap();
    assert_eq!(s.file.control.mode, ControlMode::OpenLoop);
    assert!(s.warnings().is_empty(), "{:?}", s.warnings());
    let found = issues(load_edited(|t| set(t, "control.base_kd_ns_m", 60.0.into())));
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].field, "control.base_kd_ns_m");
    assert!(found[0].allowed.contains("closed_loop"), "{found:?}");
    let found = issues(load_edited(|t| {
        set(t, "control.mode", "closed_loop".into())
    }));
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].field, "control.capture");
    // a latency that is no whole number of truth periods (10 ms)
    let found = issues(load_edited(|t| set(t, "control.latency_s", 0.015.into())));
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].field, "control.latency_s");
}

#[test]
fn spin_axis_on_a_principal_axis_is_rejected() {
    let found = issues(load_edited(|t| {
        set(
            t,
            "target.tilt_deg",
            toml::Value::try_from([0.0, 0.0, 30.0]).unwrap(),
        )
    }));
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].field, "target.tilt_deg");
    // the default tilt leaves the spin axis well away from every body axis
    let z = validate::spin_axis_in_body(&[12.0, -8.0, 0.0]);
    assert!((z.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(z.iter().all(|x| x.abs() < 0.99));
}

#[test]
fn urdf_cross_checks_links_and_joint_count() {
    let found = issues(load_edited(|t| {
        set(t, "chaser.ee_link", "no_such_link".into());
        set(
            t,
            "joints.gear_ratio",
            toml::Value::try_from([100.0; 6]).unwrap(),
        );
    }));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    assert!(fields.contains(&"chaser.ee_link"), "{fields:?}");
    assert!(fields.contains(&"joints.gear_ratio"), "{fields:?}");
    let missing = issues(load_edited(|t| {
        set(t, "chaser.urdf", "robots/missing.urdf".into())
    }));
    assert_eq!(missing[0].field, "chaser.urdf");
}

#[test]
fn markers_must_be_unique_and_on_the_box() {
    let found = issues(load_edited(|t| {
        let markers = t["target"]["markers"].as_array().unwrap().clone();
        let mut m = markers.clone();
        let mut dup = m[0].clone();
        dup.as_table_mut().unwrap().insert(
            "position_body_m".into(),
            toml::Value::try_from([3.0, 0.0, 0.0]).unwrap(),
        );
        m.push(dup);
        set(t, "target.markers", toml::Value::Array(m));
    }));
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found.iter().all(
        |i| i.field == "target.markers[8].id" || i.field == "target.markers[8].position_body_m"
    ));
}

#[test]
fn faults_parse_by_kind_and_are_checked() {
    let text = default_text()
        + "\n[[faults]]\nkind = \"camera_outage\"\ncamera = \"base\"\nstart_s = 100.0\nend_s = 110.0\n"
        + "\n[[faults]]\nkind = \"encoder_bias\"\njoint = 9\nstart_s = 10.0\nend_s = 5.0\nbias_deg = 0.1\n"
        + "\n[[faults]]\nkind = \"process_crash\"\nprocess = \"estimator\"\nat_s = 200.0\n";
    let found = issues(Scenario::from_toml(&text, &default_path()));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    assert_eq!(fields, ["faults[1].end_s", "faults[1].joint"], "{found:?}");
    // an unknown field inside a fault is a parse error
    let bad = default_text()
        + "\n[[faults]]\nkind = \"nan_pixels\"\ncamera = \"ee\"\nstart_s = 1.0\nend_s = 2.0\nprobability = 0.5\nsize_px = 3.0\n";
    assert!(matches!(
        Scenario::from_toml(&bad, &default_path()),
        Err(ConfigError::Parse { .. })
    ));
    let good = default_text()
        + "\n[[faults]]\nkind = \"wrong_marker_ids\"\ncamera = \"ee\"\nstart_s = 1.0\nend_s = 2.0\nprobability = 0.5\n";
    let s = Scenario::from_toml(&good, &default_path()).unwrap();
    assert_eq!(
        s.file.faults[0],
        Fault {
            window: FaultWindow {
                start_s: 1.0,
                end_s: 2.0
            },
            target: FaultTarget::Camera(CameraId::Ee),
            effect: FaultEffect::WrongMarkerIds { probability: 0.5 },
        }
    );
    // and back to the file's form, the same table
    let back = toml::to_string(&s.file.faults[0]).unwrap();
    assert_eq!(
        toml::from_str::<Fault>(&back).unwrap(),
        s.file.faults[0],
        "{back}"
    );
}

#[test]
fn guidance_must_cover_the_run() {
    let found = issues(load_edited(|t| set(t, "run.duration_s", 900.0.into())));
    assert!(
        found
            .iter()
            .any(|i| i.field.starts_with("trajectory.base.progress")),
        "{found:?}"
    );
}

#[test]
fn unreachable_ee_keypoints_are_rejected_with_the_arm_reach() {
    // the shoulder sits at (1.05, 0, 0) and the arm reaches 3.35 m: 4.5 m out is beyond it
    let found = issues(load_edited(|t| {
        let kp = t["trajectory"]["ee"]["keypoints"].as_array_mut().unwrap();
        let k = kp[2].as_table_mut().unwrap();
        k.insert(
            "r_base_m".into(),
            toml::Value::Array(vec![4.5.into(), 0.0.into(), 0.0.into()]),
        );
    }));
    let issue = found
        .iter()
        .find(|i| i.field.starts_with("trajectory.ee.keypoints[2].r_base_m"))
        .unwrap_or_else(|| panic!("{found:?}"));
    let text = issue.to_string();
    assert!(
        text.contains("3.450 m") && text.contains("3.350 m reach"),
        "{text}"
    );
    assert!(text.contains("[1.050, 0.000, 0.000]"), "{text}");
}

/// The realistic scenario validates, differs from the default only by its camera mount errors,
/// and a mount σ out of range is named with its allowed range (the keys default to 0 when
/// absent, as in the default scenario).
#[test]
fn the_realistic_scenario_adds_camera_mount_errors_and_their_range_is_checked() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/realistic.toml");
    let r = Scenario::load(&path).unwrap();
    let d = Scenario::load(&default_path()).unwrap();
    let c = &r.file.sensors.cameras;
    assert_eq!(c.base.mount_attitude_sigma_deg, 0.05);
    assert_eq!(c.ee.mount_position_sigma_m, 0.002);
    let mut same = r.file.clone();
    for cam in [&mut same.sensors.cameras.base, &mut same.sensors.cameras.ee] {
        cam.mount_attitude_sigma_deg = 0.0;
        cam.mount_position_sigma_m = 0.0;
    }
    assert_eq!(same, d.file);
    let bad = issues(load_edited(|t| {
        set(
            t,
            "sensors.cameras.ee.mount_attitude_sigma_deg",
            toml::Value::Float(7.0),
        )
    }));
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert_eq!(bad[0].field, "sensors.cameras.ee.mount_attitude_sigma_deg");
}

/// The calibrated filter is USQUE's: `calibration` with the UKF is refused, naming the field;
/// the default is the paper's filter.
#[test]
fn calibration_with_the_ukf_is_refused_by_name() {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let s = crate::Scenario::from_toml(&text, &path).unwrap();
    assert_eq!(s.file.filter.calibration, crate::CalibrationMode::None);
    let bad = text
        .replacen("variant = \"usque\"", "variant = \"ukf\"", 1)
        .replacen("[filter]\n", "[filter]\ncalibration = \"estimate\"\n", 1);
    let e = crate::Scenario::from_toml(&bad, &path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("filter.calibration"), "{e}");
    let ok = text.replacen("[filter]\n", "[filter]\ncalibration = \"consider\"\n", 1);
    let s = crate::Scenario::from_toml(&ok, &path).unwrap();
    assert_eq!(s.file.filter.calibration, crate::CalibrationMode::Consider);
}

/// The calibrated filter's process noise names its tuning scenario: an empty name or the
/// scenario itself is refused by field name, a file not beside the scenario is warned about,
/// and a PSD out of range is refused; without the section the calibrated filter uses
/// `[filter.process_noise]`.
#[test]
fn the_calibrated_process_noise_names_an_existing_other_tuning_scenario() {
    let d = Scenario::load(&default_path()).unwrap();
    let q = d.file.filter.calibrated_process_noise.clone().unwrap();
    assert_eq!(q.tuned_on, "tuning.toml");
    assert!(d.warnings().is_empty(), "{:?}", d.warnings());
    let elsewhere = load_edited(|t| {
        set(
            t,
            "filter.calibrated_process_noise.tuned_on",
            toml::Value::String("no-such.toml".into()),
        )
    })
    .unwrap();
    assert!(
        elsewhere
            .warnings()
            .iter()
            .any(|w| w.contains("no-such.toml")),
        "{:?}",
        elsewhere.warnings()
    );
    for (value, field) in [
        ("", "filter.calibrated_process_noise.tuned_on"),
        ("default.toml", "filter.calibrated_process_noise.tuned_on"),
        ("./default.toml", "filter.calibrated_process_noise.tuned_on"),
    ] {
        let bad = issues(load_edited(|t| {
            set(
                t,
                "filter.calibrated_process_noise.tuned_on",
                toml::Value::String(value.into()),
            )
        }));
        assert_eq!(bad.len(), 1, "{value}: {bad:?}");
        assert_eq!(bad[0].field, field, "{value}");
    }
    let bad = issues(load_edited(|t| {
        set(
            t,
            "filter.calibrated_process_noise.base_angular_accel_psd_rad2_s3",
            toml::Value::Float(0.0),
        )
    }));
    assert_eq!(
        bad[0].field,
        "filter.calibrated_process_noise.base_angular_accel_psd_rad2_s3"
    );
    let without = load_edited(|t| {
        t["filter"]
            .as_table_mut()
            .unwrap()
            .remove("calibrated_process_noise");
    })
    .unwrap();
    assert_eq!(without.file.filter.calibrated_process_noise, None);
}

/// Camera mount states belong to the calibrated filter: asked for with `calibration = "none"`
/// they are refused by name; with a calibrated filter they add 12 states.
#[test]
fn camera_mount_states_need_a_calibrated_filter() {
    let bad = issues(load_edited(|t| {
        set(t, "filter.camera_mount_states", toml::Value::Boolean(true))
    }));
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert_eq!(bad[0].field, "filter.camera_mount_states");
    let ok = load_edited(|t| {
        set(t, "filter.camera_mount_states", toml::Value::Boolean(true));
        set(
            t,
            "filter.calibration",
            toml::Value::String("estimate".into()),
        );
    })
    .unwrap();
    assert_eq!(
        validate::filter_state_dim(&ok.file.filter, ok.n_joints),
        12.0 + 28.0 + 12.0
    );
}

/// The arm's occlusion capsule radius is one scenario key (every camera model reads it):
/// absent it is 0.1 m, out of (0, 1] it is refused by name.
#[test]
fn the_link_radius_is_a_scenario_key_with_a_range() {
    let d = Scenario::load(&default_path()).unwrap();
    assert_eq!(d.file.chaser.link_radius_m, 0.1);
    let bad = issues(load_edited(|t| {
        set(t, "chaser.link_radius_m", toml::Value::Float(0.0))
    }));
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert_eq!(bad[0].field, "chaser.link_radius_m");
}

/// A closed loop needs every camera frame on an encoder reading (else the frame's estimates
/// wait for a reading whose truth sample waits for commands that wait for them) and a compute
/// latency of at least one truth period.
#[test]
fn a_closed_loop_needs_frames_on_encoder_readings_and_a_latency() {
    let path = default_path().with_file_name("closed_loop.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = |edit: &dyn Fn(&mut toml::Table)| {
        let mut table: toml::Table = toml::from_str(&text).unwrap();
        edit(&mut table);
        issues(Scenario::from_toml(
            &toml::to_string(&table).unwrap(),
            &path,
        ))
    };
    assert!(Scenario::load(&path).is_ok());
    // encoders every 30 ms: the 1 s frames fall between readings
    let found = edited(&|t| set(t, "sensors.encoders.rate_hz", (100.0 / 3.0).into()));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    assert_eq!(
        fields,
        ["sensors.cameras.base.rate_hz", "sensors.cameras.ee.rate_hz"],
        "{found:?}"
    );
    let found = edited(&|t| set(t, "control.latency_s", 0.0.into()));
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].field, "control.latency_s");
    assert!(found[0].allowed.contains("one truth period"), "{found:?}");
}

#[test]
fn the_image_chain_needs_corner_markers_tags_that_fit_and_sane_optics() {
    let found = issues(load_edited(|t| {
        set(t, "sensors.pipeline", "images".into());
        let mut images = toml::Table::new();
        images.insert("tag_size_m".into(), 0.7.into());
        images.insert("tag_white_albedo".into(), 0.02.into());
        images.insert("supersampling".into(), 0.into());
        set(t, "sensors.images", images.into());
        let marker = t["target"]["markers"].as_array().unwrap()[0].clone();
        let mut moved = marker.as_table().unwrap().clone();
        moved.insert(
            "position_body_m".into(),
            toml::Value::Array(vec![0.5.into(), 0.8.into(), 0.6.into()]),
        );
        let markers = t
            .get_mut("target")
            .unwrap()
            .as_table_mut()
            .unwrap()
            .get_mut("markers")
            .unwrap()
            .as_array_mut()
            .unwrap();
        markers[0] = moved.into();
    }));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    for f in [
        "sensors.images.tag_size_m",
        "sensors.images.tag_white_albedo",
        "sensors.images.supersampling",
        "target.markers[0].position_body_m",
    ] {
        assert!(fields.contains(&f), "{f} not in {found:?}");
    }
    // the projected pipeline places no such demands on the markers or the tag size
    let s = load_edited(|t| {
        let mut images = toml::Table::new();
        images.insert("tag_size_m".into(), 0.7.into());
        set(t, "sensors.images", images.into());
    })
    .unwrap();
    assert_eq!(s.file.sensors.pipeline, SensorPipeline::Projected);
}

#[test]
fn image_faults_need_the_image_chain_and_sane_sizes() {
    let text = default_text()
        + "\n[[faults]]\nkind = \"blurred_frame\"\ncamera = \"base\"\nstart_s = 10.0\nend_s = 20.0\nblur_px = -1.0\n\
           [[faults]]\nkind = \"sun_in_view\"\ncamera = \"ee\"\nstart_s = 10.0\nend_s = 20.0\n";
    let found = issues(Scenario::from_toml(&text, &default_path()));
    let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
    for f in ["faults[0].blur_px", "faults[0].kind", "faults[1].kind"] {
        assert!(fields.contains(&f), "{f} not in {found:?}");
    }
    let with_images =
        text.replace("blur_px = -1.0", "blur_px = 3.0") + "\n[sensors]\npipeline = \"images\"\n";
    let s = Scenario::from_toml(&with_images, &default_path()).unwrap();
    assert_eq!(
        s.file.faults[0].effect,
        FaultEffect::Image(ImageFault::Blur { blur_px: 3.0 })
    );
    // the file form round-trips
    let again = Scenario::from_toml(&toml::to_string(&s.file).unwrap(), &default_path()).unwrap();
    assert_eq!(again.file.faults, s.file.faults);
}
