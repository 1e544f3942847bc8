//! The estimator's behaviour on real frames of the default scenario: bad features gated and
//! counted, a large initial attitude error, restart from a checkpoint.

use smsnav_msgs::{FLAG_END_OF_RUN, Feature, FeatureFrameHeader};
use smsnav_nav::estimator::Output;
use smsnav_nav::{Estimator, Published};
use smsnav_pipeline::truth::TruthRun;
use smsnav_pipeline::{CameraStep, EncoderStep};
use smsnav_runner::{RunOptions, initial_filter, run, summarize};

fn scenario(edit: impl FnOnce(String) -> String) -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    smsnav_config::Scenario::from_toml(&text, &path).unwrap()
}

/// The inputs of a run, in the order the pipeline produces them.
enum Input {
    Commands(Box<smsnav_msgs::Commands>),
    Joints(smsnav_msgs::JointReadings),
    Frame(FeatureFrameHeader, Vec<Feature>),
}

fn inputs(s: &smsnav_config::Scenario) -> Vec<Input> {
    let mut truth = TruthRun::new(s, smsnav_plant::Options::default()).unwrap();
    let (mut cam, mut enc) = (CameraStep::new(s).unwrap(), EncoderStep::new(s));
    let mut v = Vec::new();
    while let Some(x) = truth.next_sample() {
        let (_, ts, c, _) = x.unwrap();
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        v.push(Input::Commands(Box::new(c)));
        if let Some(j) = enc.on_truth(&ts, last).unwrap() {
            v.push(Input::Joints(j));
        }
        if let Some((h, f)) = cam.on_truth(&ts, last).unwrap() {
            v.push(Input::Frame(h, f.to_vec()));
        }
    }
    v
}

fn feed(e: &mut Estimator, i: &Input, out: &mut Vec<Output>) {
    match i {
        Input::Commands(c) => {
            let _ = e.on_commands(c);
        }
        Input::Joints(j) => {
            let _ = e.on_joints(j);
        }
        Input::Frame(h, f) => {
            e.on_frame(h, f);
        }
    }
    e.poll(out);
}

fn estimates(out: &[Output]) -> Vec<(smsnav_msgs::Estimate, Published)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Estimate(e, p) => Some((**e, (**p).clone())),
            _ => None,
        })
        .collect()
}

/// Setup: the default scenario's first 120 s. Fault: in the frame at 100 s one feature is
/// moved by 50 px and another is NaN. Expected: both are refused and counted in that update
/// (`n_rejected = 2`, the outlier's innovation not accepted), the rest of the frame is used,
/// and nothing non-finite is published.
#[test]
fn a_50_px_outlier_and_a_nan_feature_are_gated_and_counted() {
    let s = scenario(|t| t.replacen("duration_s = 600.0", "duration_s = 120.0", 1));
    let mut e = Estimator::new(initial_filter(&s, 0).unwrap());
    let mut out = Vec::new();
    let mut seen = false;
    for mut i in inputs(&s) {
        if let Input::Frame(h, f) = &mut i
            && h.header.t_sim_ns == 100_000_000_000
        {
            assert!(f.len() >= 4, "enough features at 100 s: {}", f.len());
            f[0].u_px += 50.0;
            f[1].v_px = f64::NAN;
            seen = true;
        }
        feed(&mut e, &i, &mut out);
    }
    assert!(seen);
    let at100: Vec<_> = estimates(&out)
        .into_iter()
        .filter(|(m, _)| m.header.t_sim_ns == 100_000_000_000)
        .collect();
    let (msg, _) = at100.last().unwrap();
    assert_eq!(msg.n_rejected, 2, "{msg:?}");
    assert!(msg.n_measurements >= 4);
    let innovations = out
        .iter()
        .find_map(|o| match o {
            Output::Innovations(h, items) if h.header.t_sim_ns == 100_000_000_000 => Some(items),
            _ => None,
        })
        .unwrap();
    assert_eq!(
        innovations[0].accepted, 0,
        "the outlier is gated: {:?}",
        innovations[0]
    );
    assert!(innovations[0].d2 > 13.82);
    assert!(
        estimates(&out)
            .iter()
            .all(|(m, _)| m.sigma3.iter().all(|x| x.is_finite())
                && m.base.r_lvlh_m.iter().all(|x| x.is_finite()))
    );
}

/// Setup: base and EE start 30° off in attitude (about different axes), their positions,
/// rates and velocities off by the run's random draw of the prior, the initial attitude σ
/// raised to 10° per axis (30° is 3σ), 300 s. Expected: the filter converges: attitude
/// errors after 200 s below 0.2°, positions below 5 cm, no failed step.
#[test]
fn a_30_degree_initial_attitude_error_still_converges() {
    let s = scenario(|t| {
        t.replacen("duration_s = 600.0", "duration_s = 300.0", 1)
            .replacen("attitude_deg = 0.7 ", "attitude_deg = 10.0 ", 1)
    });
    let deg = std::f64::consts::PI / 180.0;
    let out = run(
        &s,
        &RunOptions {
            initial_rotation: Some([
                nalgebra::Vector3::new(30.0 * deg, 0.0, 0.0),
                nalgebra::Vector3::new(0.0, 0.0, -30.0 * deg),
            ]),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let grp = smsnav_geometry::Grp::A1_F4;
    let first = &out.rows[0];
    let e0 = first
        .est
        .base
        .q_lvlh_from_body
        .angle_to(&first.truth.base.q_lvlh_from_body)
        .to_degrees();
    assert!(e0 > 29.0, "initial base error {e0}°");
    let m = summarize(&out, &grp);
    eprintln!(
        "30° start: last 200 s base {:.2} mm {:.3}°, EE {:.2} mm {:.3}°",
        m.base.rms_position_mm,
        m.base.rms_attitude_deg,
        m.ee.rms_position_mm,
        m.ee.rms_attitude_deg
    );
    let late: Vec<_> = out
        .rows
        .iter()
        .filter(|r| r.t_ns >= 200_000_000_000)
        .collect();
    for r in &late {
        assert!(
            r.est
                .base
                .q_lvlh_from_body
                .angle_to(&r.truth.base.q_lvlh_from_body)
                .to_degrees()
                < 0.2
        );
        assert!(
            r.est
                .ee
                .q_lvlh_from_body
                .angle_to(&r.truth.ee.q_lvlh_from_body)
                .to_degrees()
                < 0.2
        );
        assert!((r.est.base.r_lvlh - r.truth.base.r_lvlh).norm() < 0.05);
        assert!((r.est.ee.r_lvlh - r.truth.ee.r_lvlh).norm() < 0.05);
    }
    assert_eq!(out.counters.map(|c| c.steps_failed), Some(0));
}

/// Setup: the first 60 s; a second estimator resumes from the first one's checkpoint at 30 s
/// and is fed what followed. Expected: every estimate after the checkpoint is bit-identical
/// to the uninterrupted run's (state, covariance, NIS), flags aside (the first carries
/// `EST_FLAG_RESUMED`).
#[test]
fn restart_from_a_checkpoint_continues_bit_identically() {
    restarts_bit_identically(&scenario(|t| {
        t.replacen("duration_s = 600.0", "duration_s = 60.0", 1)
    }));
}

/// As [`restart_from_a_checkpoint_continues_bit_identically`] with the estimating calibrated
/// filter: the checkpoint carries its calibration and its chart's covariance (a resume from
/// the 24 error states alone restarts the calibration from its prior and differs).
#[test]
fn a_calibrated_filter_restarts_from_its_checkpoint_bit_identically() {
    restarts_bit_identically(&scenario(|t| {
        t.replacen("duration_s = 600.0", "duration_s = 60.0", 1)
            .replacen("[filter]\n", "[filter]\ncalibration = \"estimate\"\n", 1)
    }));
}

fn restarts_bit_identically(s: &smsnav_config::Scenario) {
    let s = s.clone();
    let all = inputs(&s);
    let mut a = Estimator::new(initial_filter(&s, 0).unwrap());
    let mut out_a = Vec::new();
    let mut checkpoint = None;
    let mut resume_at = 0;
    for (k, i) in all.iter().enumerate() {
        feed(&mut a, i, &mut out_a);
        if checkpoint.is_none()
            && let Some(cp) = out_a.iter().rev().find_map(|o| match o {
                Output::Checkpoint(c) if c.header.t_sim_ns == 30_000_000_000 => Some(**c),
                _ => None,
            })
        {
            checkpoint = Some(cp);
            resume_at = k + 1;
        }
    }
    let cp = checkpoint.expect("a checkpoint at 30 s");
    let mut b = Estimator::resume(initial_filter(&s, 0).unwrap(), &cp).unwrap();
    let mut out_b = Vec::new();
    // what the publishers' history replays: everything after the checkpoint's inputs
    for i in &all[resume_at..] {
        feed(&mut b, i, &mut out_b);
    }
    let ea: Vec<_> = estimates(&out_a)
        .into_iter()
        .filter(|(m, _)| m.header.t_sim_ns > 30_000_000_000)
        .collect();
    let eb = estimates(&out_b);
    assert!(
        !eb.is_empty() && eb.len() == ea.len(),
        "{} vs {}",
        eb.len(),
        ea.len()
    );
    for ((ma, pa), (mb, pb)) in ea.iter().zip(&eb) {
        assert_eq!(pa.state, pb.state, "at {} ns", ma.header.t_sim_ns);
        assert_eq!(pa.p, pb.p);
        assert_eq!(pa.params, pb.params);
        assert_eq!(pa.params_sigma, pb.params_sigma);
        assert_eq!(pa.nis, pb.nis);
        assert_eq!(ma.header.seq, mb.header.seq);
    }
    assert_ne!(eb[0].0.flags & smsnav_msgs::EST_FLAG_RESUMED, 0);
}

/// Setup: the first 150 s, the filter told its initial attitude is good to 0.1° and its rates
/// to 0.005°/s per axis while the base starts 2° off about its y axis (20σ: an over-confident
/// prior, as a run whose base drifted unobserved ends up), the EE on the planned state.
/// Fault: none; the base camera's features (one marker from ≈ 10 s, three from ≈ 49 s) arrive
/// far outside their innovation covariance. Expected: per-feature gating alone refuses them
/// (a lockout: the prediction they would correct is what is wrong; measured without
/// re-acquisition: every base feature gated until ≈ 110 s, the base 2° off all that time); the
/// base camera has given no accepted feature for `DEGRADED_AFTER_FRAMES` updates, so once it
/// offers `REACQUIRE_MIN_FEATURES` markers the filter re-acquires it (`EST_FLAG_REACQUIRED`),
/// its features are accepted from then on in nine frames of ten, the base attitude error stays
/// below 1° from 60 s on (0.53° measured) and ends below 0.2°, inside its 3σ. Invariant: the
/// unfaulted start of the default scenario is never re-acquired.
#[test]
fn a_camera_locked_out_by_the_gate_is_reacquired() {
    use smsnav_msgs::{EST_FLAG_REACQUIRED, EST_FLAG_UPDATED};
    let s = scenario(|t| {
        t.replacen("duration_s = 600.0", "duration_s = 150.0", 1)
            .replacen("attitude_deg = 0.7 ", "attitude_deg = 0.1 ", 1)
            .replacen("rate_deg_s = 0.181 ", "rate_deg_s = 0.005 ", 1)
    });
    let deg = std::f64::consts::PI / 180.0;
    let out = run(
        &s,
        &RunOptions {
            initial_rotation: Some([
                nalgebra::Vector3::new(0.0, 2.0 * deg, 0.0),
                nalgebra::Vector3::zeros(),
            ]),
            ..RunOptions::default()
        },
    )
    .unwrap();
    // whether the update at t had base-camera features (accepted ones only, or any)
    let base_features = |t: u64, accepted_only: bool| {
        out.innovations
            .iter()
            .find(|(ti, _)| *ti == t)
            .is_some_and(|(_, v)| {
                v.iter()
                    .any(|i| i.camera == 0 && (!accepted_only || i.accepted != 0))
            })
    };
    let base_accepted = |t: u64| base_features(t, true);
    let base_offered = |t: u64| base_features(t, false);
    let reacq: Vec<&smsnav_runner::Row> = out
        .rows
        .iter()
        .filter(|r| r.flags & EST_FLAG_REACQUIRED != 0)
        .collect();
    let e = |r: &smsnav_runner::Row| {
        r.est
            .base
            .q_lvlh_from_body
            .angle_to(&r.truth.base.q_lvlh_from_body)
            .to_degrees()
    };
    let last = out.rows.last().unwrap();
    let grp = smsnav_geometry::Grp::A1_F4;
    let err = last.est.error_from(&last.truth, &grp);
    eprintln!(
        "base re-acquired {} times, first at {:.0} s; base attitude error {:.3}° at the end",
        reacq.len(),
        reacq.first().map_or(f64::NAN, |r| r.t_ns as f64 * 1e-9),
        e(last)
    );
    let worst_after_60 = out
        .rows
        .iter()
        .filter(|r| r.t_ns >= 60_000_000_000)
        .map(e)
        .fold(0.0, f64::max);
    assert!(
        worst_after_60 < 1.0,
        "base attitude error up to {worst_after_60}° after 60 s"
    );
    assert!(e(last) < 0.2, "{}°", e(last));
    for k in 0..3 {
        assert!(err[k].abs() <= last.sigma3[k], "axis {k}: {err}");
    }
    assert!(!reacq.is_empty(), "the base camera was never re-acquired");
    let first = reacq[0].t_ns;
    // before it: no base feature accepted for at least DEGRADED_AFTER_FRAMES updates
    let updates_before = out
        .rows
        .iter()
        .filter(|r| r.t_ns < first && r.flags & EST_FLAG_UPDATED != 0)
        .count();
    assert!(
        updates_before >= smsnav_msgs::DEGRADED_AFTER_FRAMES as usize
            && !out
                .rows
                .iter()
                .any(|r| r.t_ns < first && base_accepted(r.t_ns)),
        "re-acquired at {} s after {updates_before} updates",
        first as f64 * 1e-9
    );
    assert!(
        base_accepted(first),
        "features refused at the re-acquisition"
    );
    // accepted base features from the re-acquisition on, in most frames that offer them
    let (offered, accepted) = out
        .rows
        .iter()
        .filter(|r| r.t_ns >= first && r.flags & EST_FLAG_UPDATED != 0 && base_offered(r.t_ns))
        .fold((0, 0), |(o, a), r| {
            (o + 1, a + usize::from(base_accepted(r.t_ns)))
        });
    assert!(accepted * 10 >= offered * 9, "{accepted} of {offered}");
    // the unfaulted default start never needs it
    let default = scenario(|t| t.replacen("duration_s = 600.0", "duration_s = 150.0", 1));
    let clean = run(&default, &RunOptions::default()).unwrap();
    assert!(
        clean
            .rows
            .iter()
            .all(|r| r.flags & EST_FLAG_REACQUIRED == 0)
    );
}

/// Issue 22 point 2, measured on the default run (600 s), the calibrated filter against the
/// paper's: `estimate` learns the arm's 28 calibration parameters (each inside its ±3σ on ≥ 95 %
/// of the updates after 60 s; the zero offsets' σ down to ≤ 0.3 of the prior at the end) and
/// its base beats the paper's (measured 10.2 mm / 0.049° against 13.3 mm / 0.070°; EE 7.5 mm /
/// 0.052° against 5.9 mm / 0.042°: this run is the tail of the calibrated filter's campaign,
/// whose mean is 4.9 mm / 0.027° and 3.5 mm / 0.026°); `consider` carries them without learning (σ stays the prior's, the EE attitude
/// keeps the zero offsets' error: ≥ 0.15°). `estimate` keeps the EE's rate and velocity inside
/// 3σ on ≥ 90 % (fitted joint rates with their variance). Not asserted, measured: `consider`'s
/// EE attitude is inside its 3σ on only 73–76 % and its rate on 87 % (open in issue 22).
#[test]
fn the_calibrated_filter_learns_the_arm_and_carries_it_when_considering() {
    use smsnav_config::CalibrationMode;
    let s = scenario(|t| t);
    let grp = smsnav_geometry::Grp::A1_F4;
    let mut figures = Vec::new();
    for mode in [CalibrationMode::Estimate, CalibrationMode::Consider] {
        let out = run(
            &s,
            &RunOptions {
                calibration: Some(mode),
                ..RunOptions::default()
            },
        )
        .unwrap();
        let sum = summarize(&out, &grp);
        let c = sum.calibration.clone().expect("calibration figures");
        eprintln!(
            "{mode:?}: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°, inside 3σ {:?}, calibration inside min {:.3}, σ/prior {:?}",
            sum.base.rms_position_mm,
            sum.base.rms_attitude_deg,
            sum.ee.rms_position_mm,
            sum.ee.rms_attitude_deg,
            sum.inside_3sigma
                .iter()
                .map(|x| (x * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>(),
            c.inside_3sigma_min,
            c.end_sigma_over_prior_median
        );
        if mode == CalibrationMode::Estimate {
            for k in 18..24 {
                assert!(
                    sum.inside_3sigma[k] >= 0.9,
                    "EE twist {k}: {:?}",
                    sum.inside_3sigma
                );
            }
        }
        figures.push((sum, c));
    }
    let (est, c) = &figures[0];
    assert!(c.inside_3sigma_min >= 0.95, "{c:?}");
    assert!(c.end_sigma_over_prior_median[0] <= 0.3, "{c:?}");
    assert!(
        est.base.rms_position_mm < 12.0 && est.base.rms_attitude_deg < 0.06,
        "{est:?}"
    );
    assert!(
        est.ee.rms_position_mm < 8.5 && est.ee.rms_attitude_deg < 0.06,
        "{est:?}"
    );
    let (con, c) = &figures[1];
    assert!(
        c.end_sigma_over_prior
            .iter()
            .all(|r| (r - 1.0).abs() < 1e-9),
        "{c:?}"
    );
    assert!(con.ee.rms_attitude_deg > 0.15, "{con:?}");
}
