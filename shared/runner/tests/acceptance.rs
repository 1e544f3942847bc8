//! The estimator on the default scenario (600 s, 1 px, 1 Hz), in-process, against the issue's
//! acceptance figures.

use smsnav_config::{FilterVariant, ProcessModel, Scenario};
use smsnav_runner::{RunOptions, run, summarize};

fn scenario() -> Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    Scenario::load(&path).unwrap()
}

fn grp(s: &Scenario) -> smsnav_geometry::Grp {
    smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap()
}

/// Setup: the default scenario through truth, sensors and USQUE.
/// Expected: every error component inside ±3σ for ≥ 95 % of the estimates after 60 s;
/// attitudes ≤ 0.1°; the EE below the kinematic reconstruction; the time-averaged NIS inside
/// its 95 % band; no failed step. The positions are held to what was measured plus margin
/// (13.3 mm base, 5.9 mm EE). They are not set by the information: its limit is 6.4 mm and
/// 2.1 mm (`bounds.rs`); the filter's model mismatch (the arm's calibration, its modelled
/// motion) and the process noise that covers it set them.
#[test]
fn usque_meets_the_acceptance_figures_on_the_default_scenario() {
    let s = scenario();
    let out = run(&s, &RunOptions::default()).unwrap();
    let m = summarize(&out, &grp(&s));
    eprintln!("{}", serde_json::to_string_pretty(&m).unwrap());
    assert!(m.inside_3sigma_min >= 0.95, "{:?}", m.inside_3sigma);
    assert!(m.base.rms_position_mm <= 16.0, "base {:?}", m.base);
    assert!(m.base.rms_attitude_deg <= 0.1, "base {:?}", m.base);
    assert!(m.ee.rms_position_mm <= 7.5, "EE {:?}", m.ee);
    assert!(m.ee.rms_attitude_deg <= 0.1, "EE {:?}", m.ee);
    assert!(m.kinematic_over_filter_position > 1.3, "{m:?}");
    assert!(
        m.mean_nis >= m.mean_nis_band[0] && m.mean_nis <= m.mean_nis_band[1],
        "NIS {} band {:?}",
        m.mean_nis,
        m.mean_nis_band
    );
    assert_eq!(m.failed_steps, Some(0));
    // innovations: zero-mean, unit spread, white (the paper's Fig. 7)
    assert!(
        m.innovation_mean_normalized.abs() < 0.1,
        "{}",
        m.innovation_mean_normalized
    );
    assert!(
        (m.innovation_std_normalized - 1.0).abs() < 0.2,
        "{}",
        m.innovation_std_normalized
    );
    for r in &m.innovation_autocorrelation {
        assert!(
            r.abs() < 0.15,
            "autocorrelation {:?}",
            m.innovation_autocorrelation
        );
    }
}

/// Setup: the same run with the plain UKF. Expected: it converges and stays consistent too
/// (the paper finds USQUE only marginally better on this problem).
#[test]
fn the_ukf_variant_runs_and_converges() {
    let s = scenario();
    let out = run(
        &s,
        &RunOptions {
            variant: Some(FilterVariant::Ukf),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let m = summarize(&out, &grp(&s));
    eprintln!(
        "UKF: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°, inside 3σ min {:.3}, NIS {:.2} {:?}",
        m.base.rms_position_mm,
        m.base.rms_attitude_deg,
        m.ee.rms_position_mm,
        m.ee.rms_attitude_deg,
        m.inside_3sigma_min,
        m.mean_nis,
        m.mean_nis_band
    );
    assert!(
        m.base.rms_position_mm <= 20.0 && m.ee.rms_position_mm <= 20.0,
        "{m:?}"
    );
    assert!(
        m.base.rms_attitude_deg <= 0.1 && m.ee.rms_attitude_deg <= 0.1,
        "{m:?}"
    );
    assert!(m.inside_3sigma_min >= 0.95, "{:?}", m.inside_3sigma);
    assert!(
        m.mean_nis >= m.mean_nis_band[0] && m.mean_nis <= m.mean_nis_band[1],
        "NIS {} band {:?}",
        m.mean_nis,
        m.mean_nis_band
    );
    assert_eq!(m.failed_steps, Some(0));
}

/// Setup: the constant-velocity baseline (no manipulator dynamics), its process noise sized so
/// that it stays consistent. Expected: the dynamics filter is far better (the paper's argument).
#[test]
fn the_dynamics_beat_a_constant_velocity_model() {
    let s = scenario();
    let dynamics = summarize(&run(&s, &RunOptions::default()).unwrap(), &grp(&s));
    let cv = summarize(
        &run(
            &s,
            &RunOptions {
                process_model: Some(ProcessModel::ConstantVelocity),
                psd: Some(CV_PSD),
                ..RunOptions::default()
            },
        )
        .unwrap(),
        &grp(&s),
    );
    eprintln!(
        "constant velocity: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°, inside 3σ min {:.3}, NIS {:.2} {:?}",
        cv.base.rms_position_mm,
        cv.base.rms_attitude_deg,
        cv.ee.rms_position_mm,
        cv.ee.rms_attitude_deg,
        cv.inside_3sigma_min,
        cv.mean_nis,
        cv.mean_nis_band
    );
    assert!(
        cv.inside_3sigma_min > 0.8,
        "CV tuned to stay consistent: {:?}",
        cv.inside_3sigma
    );
    assert!(
        cv.ee.rms_position_mm > 2.0 * dynamics.ee.rms_position_mm,
        "CV {} vs dynamics {}",
        cv.ee.rms_position_mm,
        dynamics.ee.rms_position_mm
    );
    assert!(cv.base.rms_position_mm > 2.0 * dynamics.base.rms_position_mm);
}

/// Process noise of the constant-velocity baseline (base lin, base ang, EE lin, EE ang): the
/// accelerations it leaves out (the base and arm motion along the guidance, up to ≈ 5e-4 m/s²
/// at the base and 4e-4 m/s² at the EE; measured consistent: 99 % inside ±3σ).
pub const CV_PSD: [f64; 4] = [1e-6, 1e-8, 1e-6, 1e-6];
