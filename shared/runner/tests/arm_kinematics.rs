//! The calibrated filter's premise, on the truth: the EE is the base composed with the arm's
//! kinematics of the encoder readings and the calibration (`nav::arm`), up to the joints'
//! deflection and the encoders' quantization.

use smsnav_msgs::FLAG_END_OF_RUN;
use smsnav_nav::arm::ArmKinematics;
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::inputs::Inputs;
use smsnav_nav::usque::JOINT_RATE_WINDOW_NS;
use smsnav_pipeline::EncoderStep;
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::TruthOut;
use smsnav_runner::run::{true_params, truth_state};

fn scenario() -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    smsnav_config::Scenario::load(&path).unwrap()
}

/// The default run's truth with the encoders read and fed to `Inputs`; every 0.5 s from
/// `from_ns` on, `at` gets the truth and the filter's joints there (angles as read, rates from
/// `Inputs::joint_rates_tracking` over the last 1 s, and that fit's variance factor).
fn every_half_second(from_ns: u64, mut at: impl FnMut(&TruthOut, &[f64; 16], &[f64; 16], f64)) {
    every_half_second_of(&scenario(), from_ns, |o, q, qd, f, _| at(o, q, qd, f))
}

/// [`every_half_second`] of scenario `s`, with the inputs (the commands) as well.
fn every_half_second_of(
    s: &smsnav_config::Scenario,
    from_ns: u64,
    mut at: impl FnMut(&TruthOut, &[f64; 16], &[f64; 16], f64, &Inputs),
) {
    let s = s.clone();
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let mut enc = EncoderStep::new(&s);
    let mut inputs = Inputs::new(s.n_joints);
    let compliance = NavModel::new(&s, 500_000_000)
        .unwrap()
        .joint_compliance_rad_per_nm;
    while let Some(x) = truth.next_sample() {
        let (o, ts, cmd, _) = x.unwrap();
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        inputs.push_commands(&cmd).unwrap();
        let Some(j) = enc.on_truth(&ts, last).unwrap() else {
            continue;
        };
        inputs.push_joints(&j).unwrap();
        let t = o.t_ns;
        if t < from_ns || t % 500_000_000 != 0 {
            continue;
        }
        let (mut q, mut qd) = ([0.0; 16], [0.0; 16]);
        inputs.joints_at(t, &mut q, &mut qd).unwrap();
        let f = inputs
            .joint_rates_tracking(t - JOINT_RATE_WINDOW_NS, t, &compliance, &mut qd)
            .unwrap();
        at(&o, &q, &qd, f, &inputs);
        inputs.prune_before(t.saturating_sub(JOINT_RATE_WINDOW_NS));
    }
}

/// Setup: the default run's truth (flexible geared joints, the truth's calibration errors),
/// every 0.5 s: the true base composed with `ArmKinematics` of the encoder readings (angles
/// as read, rates from the drives' reference and the tracking residual fitted over the last
/// 1 s of readings, `Inputs::joint_rates_tracking`) with the truth's calibration, and with the
/// nominal one. Measured: 1.3e-6 m, 4.8e-5°, 1.03e-6 rad/s, 1.15e-6 m/s RMS (what remains is the
/// joints' deflection and the quantization; a quadratic through the angles alone over 0.5 s
/// left 3.8e-6 rad/s and 5.5e-6 m/s). Expected: with the truth's calibration the EE pose is
/// within 0.1 mm and 0.001° RMS of the truth's, its rate within 2e-6 rad/s and velocity within
/// 3e-6 m/s RMS; with the nominal calibration the pose is off by over 1 mm and 0.02° (so the
/// layout of the parameters matters, and matches the truth's).
#[test]
fn the_ee_is_the_base_through_the_calibrated_kinematics_of_the_encoders() {
    let s = scenario();
    let model = NavModel::new(&s, 500_000_000).unwrap();
    let arm = ArmKinematics::new(&model.robot, &model.tool).unwrap();
    let truth_p = true_params(&s, s.file.run.seed);
    let nominal = vec![0.0; truth_p.len()];
    // per parameter set: squared errors of position, attitude, rate, velocity; count
    let mut sums = [[0.0f64; 4]; 2];
    let mut n = 0.0;
    every_half_second(1_000_000_000, |o, q, qd, _| {
        let x = truth_state(o);
        for (k, p) in [&truth_p, &nominal].into_iter().enumerate() {
            let ee = ArmKinematics::ee_of(&x.base, &arm.tool(p, q, qd));
            sums[k][0] += (ee.r_lvlh - x.ee.r_lvlh).norm_squared();
            sums[k][1] += ee.q_lvlh_from_body.angle_to(&x.ee.q_lvlh_from_body).powi(2);
            sums[k][2] += (ee.omega_body - x.ee.omega_body).norm_squared();
            sums[k][3] += (ee.v_lvlh - x.ee.v_lvlh).norm_squared();
        }
        n += 1.0;
    });
    let rms = sums.map(|s| s.map(|v| (v / n).sqrt()));
    for (name, r) in ["truth's calibration", "nominal"].iter().zip(&rms) {
        eprintln!(
            "{name}: EE position {:.3e} m, attitude {:.3e}°, rate {:.2e} rad/s, velocity {:.2e} m/s (RMS over {n} instants)",
            r[0],
            r[1].to_degrees(),
            r[2],
            r[3]
        );
    }
    let [good, nom] = rms;
    assert!(n > 1000.0, "{n}");
    assert!(good[0] < 1e-4 && good[1].to_degrees() < 1e-3, "{good:?}");
    assert!(good[2] < 2e-6 && good[3] < 3e-6, "{good:?}");
    assert!(nom[0] > 1e-3 && nom[1].to_degrees() > 0.02, "{nom:?}");
}

/// Setup: the default run's truth; every 1 s, the joints' accelerations fitted to the encoder
/// readings of `[t − 0.5 s, t + 1 s]` (`Inputs::joint_accel_fit`) against the truth's link
/// accelerations (central differences of its link rates, averaged over ±50 ms). Measured: RMS
/// error 2.3e-5 rad/s² per joint, 3 % of the motion's own 7.1e-4 (the cubic cannot follow the
/// reference's turns at the keypoints) — too coarse for the base's reaction (`process_model`
/// test: the commands' model is better), fine for what it is. Expected: below 5e-5 and 5 %.
#[test]
fn the_joint_accelerations_fitted_to_the_encoders_follow_the_truth() {
    let s = scenario();
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let mut enc = EncoderStep::new(&s);
    let mut inputs = Inputs::new(s.n_joints);
    let mut rates: Vec<(u64, Vec<f64>)> = Vec::new();
    while let Some(x) = truth.next_sample() {
        let (o, ts, _, _) = x.unwrap();
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        if let Some(j) = enc.on_truth(&ts, last).unwrap() {
            inputs.push_joints(&j).unwrap();
        }
        rates.push((o.t_ns, o.qd_link.clone()));
    }
    let dt = 0.01;
    let (mut err2, mut sig2, mut n) = (0.0, 0.0, 0.0);
    for k in (100..rates.len() - 200).step_by(100) {
        let t = rates[k].0;
        let (t_ref, c) = inputs
            .joint_accel_fit(t - 500_000_000, t + 1_000_000_000)
            .unwrap();
        let tau = (t as f64 - t_ref as f64) * 1e-9;
        for (i, (a, b)) in c.iter().enumerate() {
            let fit = a + b * tau;
            let truth = (rates[k + 5].1[i] - rates[k - 5].1[i]) / (10.0 * dt);
            err2 += (fit - truth).powi(2);
            sig2 += truth * truth;
            n += 1.0;
        }
    }
    let (e, m) = ((err2 / n).sqrt(), (sig2 / n).sqrt());
    eprintln!("fitted joint accelerations: RMS error {e:.2e} rad/s², the motion's RMS {m:.2e}");
    assert!(e < 5e-5 && e < 0.05 * m, "{e:e} vs {m:e}");
}

/// Setup: the realistic scenario (camera mounts off their nominal poses) with the calibrated
/// filter's mount states, over its truth. Expected: the filter's camera poses, the true base
/// and EE poses composed with the nominal mounts moved by the truth's mount parameters
/// (`true_params`' layout, `measurement::mount_with_error`), are the truth's cameras to 1e-9
/// m and rad; with the nominal mounts they are off by the drawn errors (over 0.5 mm), so the
/// parameters' layout and convention match the truth's.
#[test]
fn the_mount_parameters_move_the_filter_s_cameras_onto_the_truth_s() {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/realistic.toml");
    let mut s = smsnav_config::Scenario::load(&path).unwrap();
    s.file.filter.calibration = smsnav_config::CalibrationMode::Estimate;
    s.file.filter.camera_mount_states = true;
    let model = NavModel::new(&s, 500_000_000).unwrap();
    let p = true_params(&s, s.file.run.seed);
    let k = 4 * s.n_joints;
    assert_eq!(p.len(), k + 12);
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let (mut worst, mut nominal_off) = (0.0f64, f64::INFINITY);
    let mut n = 0;
    while let Some(x) = truth.next_sample() {
        let (o, _, _, _) = x.unwrap();
        if o.t_ns % 10_000_000_000 != 0 {
            continue;
        }
        if o.t_ns > 100_000_000_000 {
            break;
        }
        let x = truth_state(&o);
        for c in 0..2 {
            let b = if c == 0 { &x.base } else { &x.ee };
            let body = b.pose();
            let moved = smsnav_nav::measurement::mount_with_error(
                &model.cam_mounts[c],
                &p[k + 6 * c..k + 6 * (c + 1)],
            );
            let d = (body * moved).inverse() * o.cameras[c];
            worst = worst
                .max(d.translation.vector.norm())
                .max(d.rotation.angle());
            let d0 = (body * model.cam_mounts[c]).inverse() * o.cameras[c];
            nominal_off = nominal_off.min(d0.translation.vector.norm());
        }
        n += 1;
    }
    assert!(n >= 10);
    assert!(worst < 1e-9, "filter camera vs truth camera: {worst:e}");
    assert!(
        nominal_off > 5e-4,
        "nominal mounts off by only {nominal_off:e} m"
    );
}

/// Setup: the default run's truth; every 0.5 s after 60 s, the link rates the calibrated filter
/// uses (`Inputs::joint_rates_tracking` over the last 1 s, the drives' commanded deflection
/// τ_ff/K removed from the readings) against the truth's, per joint, with the σ the filter
/// publishes for them (the encoders' quantization through the fit). Measured: RMS
/// 0.9–5.0e-7 rad/s (1–5.3× that σ, the wrist's joints the largest), worst 8.3e-6 rad/s at
/// 139.5–140.5 s, where the reference's accelerations swing by 2e-2 rad/s² within 2 s: a part
/// of the links' rate the motor-side readings do not hold (no shorter or higher fit finds it)
/// which the published covariance now carries (`the_joint_rate_noise_is_fitted_on_the_tuning_scenario`;
/// here the quantization-only σ). Expected: RMS ≤ 7e-7 and
/// worst ≤ 1.2e-5 per joint, and the worst of the wrist above 20× the σ (the finding stands).
#[test]
fn the_fitted_joint_rates_miss_the_links_where_the_reference_turns() {
    let s = scenario();
    let model = NavModel::new(&s, 500_000_000).unwrap();
    let nj = s.n_joints;
    let (mut sq, mut worst, mut var_sum, mut n) = (vec![0.0f64; nj], vec![0.0f64; nj], 0.0, 0.0);
    every_half_second(60_000_000_000, |o, _, qd, f| {
        var_sum += f * model.encoder_angle_var_rad2[0];
        for i in 0..nj {
            let e = qd[i] - o.qd_link[i];
            sq[i] += e * e;
            worst[i] = worst[i].max(e.abs());
        }
        n += 1.0;
    });
    let sigma = (var_sum / n).sqrt();
    let rms: Vec<f64> = sq.iter().map(|v| (v / n).sqrt()).collect();
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    eprintln!(
        "published σ {sigma:.2e} rad/s; RMS {}; worst {}",
        fmt(&rms),
        fmt(&worst)
    );
    assert!(rms.iter().all(|r| *r <= 7e-7), "{rms:?}");
    assert!(worst.iter().all(|w| *w <= 1.2e-5), "{worst:?}");
    assert!(
        worst[4..].iter().all(|w| *w > 20.0 * sigma),
        "{worst:?} vs {sigma:e}"
    );
}

/// Setup: the tuning scenario's truth (`configs/tuning.toml`), then the default run's; every
/// 0.5 s after 60 s, the joint rates the calibrated filter fits to the encoder readings
/// against the links' true rates, and how far the drives' reference acceleration moved over
/// the fit's 1 s window, and the reference's acceleration at its end. Expected: least squares
/// of the squared misses on the tuning scenario, `miss² = quantization² + floor_j² + (a_j q̈)² +
/// (c Δq̈)²`, gives the judged scenarios' `joint_rate_floor_rad_s` (to 3e-8 rad/s),
/// `joint_rate_per_accel_s` (to 2e-5 s) and `joint_rate_per_accel_change_s` (to 10 %); on the
/// default run that σ makes the misses' normalized RMS 0.55–1.4 per joint (measured 0.60–1.18;
/// the least squares of squared misses lets their tails set the floors), where the
/// quantization alone leaves the wrist's at 3–5 (which the test requires: the model is needed),
/// and their mean square over 120–180 s (the reference's fast stretch) at most 1.6, where the
/// model without the `a_j q̈` term leaves 2.4 (measured: 1.41; 0.66–1.12 elsewhere, 0.53–0.96
/// without it). With the drives' commanded deflection τ_ff/K left in the readings the fit
/// gave the shoulder (joint 1) an acceleration term of 3.0e-4 s; without it, none.
#[test]
fn the_joint_rate_noise_is_fitted_on_the_tuning_scenario() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let load = |n: &str| smsnav_config::Scenario::load(&dir.join(n)).unwrap();
    let judged = load("default.toml");
    let c = judged.file.filter.calibrated_process_noise.clone().unwrap();
    let nj = judged.n_joints;
    // per sample: its time, s, and per joint (miss, quantization variance, |Δq̈|, |q̈|)
    let samples = |s: &smsnav_config::Scenario| {
        let var = NavModel::new(s, 500_000_000)
            .unwrap()
            .encoder_angle_var_rad2;
        let mut v: Vec<(f64, Vec<[f64; 4]>)> = Vec::new();
        every_half_second_of(s, 60_000_000_000, |o, _, qd, f, inputs| {
            let t = o.t_ns;
            let now = inputs.command_at(t).unwrap();
            let back = inputs.command_at(t - JOINT_RATE_WINDOW_NS).unwrap();
            v.push((
                t as f64 * 1e-9,
                (0..nj)
                    .map(|i| {
                        let moved = (now.qdd_ref[i] - back.qdd_ref[i]).abs();
                        [
                            qd[i] - o.qd_link[i],
                            var[i] * f,
                            moved,
                            now.qdd_ref[i].abs(),
                        ]
                    })
                    .collect(),
            ));
        });
        v
    };
    // least squares: miss² − quantization² = floor_j² + a_j² q̈² + c² Δq̈²
    // (unknowns: per joint floor² and a², then c²)
    let tuning = samples(&load("tuning.toml"));
    let m = nalgebra::DMatrix::from_fn(tuning.len() * nj, 2 * nj + 1, |r, k| {
        let s = &tuning[r / nj].1[r % nj];
        match (k == 2 * nj, k / 2 == r % nj, k % 2) {
            (true, _, _) => s[2].powi(2),
            (false, true, 0) => 1.0,
            (false, true, _) => s[3].powi(2),
            _ => 0.0,
        }
    });
    let y = nalgebra::DVector::from_fn(tuning.len() * nj, |r, _| {
        let s = &tuning[r / nj].1[r % nj];
        s[0] * s[0] - s[1]
    });
    let x = (m.transpose() * &m)
        .lu()
        .solve(&(m.transpose() * y))
        .unwrap();
    let root = |v: f64| v.max(0.0).sqrt();
    let floors: Vec<f64> = (0..nj).map(|j| root(x[2 * j])).collect();
    let per_accel: Vec<f64> = (0..nj).map(|j| root(x[2 * j + 1])).collect();
    let per_change = root(x[2 * nj]);
    eprintln!(
        "tuning fit: floors {floors:?} rad/s, {per_accel:?} s per rad/s², {per_change:.3e} s per rad/s² moved"
    );
    for j in 0..nj {
        assert!(
            (floors[j] - c.joint_rate_floor_rad_s[j]).abs() <= 3e-8,
            "floor of joint {j}: {:?} against the fit {floors:?}",
            c.joint_rate_floor_rad_s
        );
        assert!(
            (per_accel[j] - c.joint_rate_per_accel_s[j]).abs() <= 2e-5,
            "per acceleration of joint {j}: {:?} against the fit {per_accel:?}",
            c.joint_rate_per_accel_s
        );
    }
    assert!(
        (per_change / c.joint_rate_per_accel_change_s - 1.0).abs() <= 0.1,
        "{} against the fit {per_change}",
        c.joint_rate_per_accel_change_s
    );
    let default = samples(&judged);
    // the misses' mean square over the samples in [from, to) s, per joint, under the model
    // (`with_accel`: its a_j q̈ term; without: the fit of the two other terms, the build before)
    let z2 = |model: Option<bool>, (from, to): (f64, f64)| -> Vec<f64> {
        let window: Vec<_> = default
            .iter()
            .filter(|(t, _)| (from..to).contains(t))
            .collect();
        (0..nj)
            .map(|j| {
                let sum: f64 = window
                    .iter()
                    .map(|(_, r)| {
                        let [e, q, moved, accel] = r[j];
                        let extra = match model {
                            Some(true) => {
                                c.joint_rate_floor_rad_s[j].powi(2)
                                    + (c.joint_rate_per_accel_change_s * moved).powi(2)
                                    + (c.joint_rate_per_accel_s[j] * accel).powi(2)
                            }
                            Some(false) => OLD_FLOOR[j].powi(2) + (OLD_PER_CHANGE * moved).powi(2),
                            None => 0.0,
                        };
                        e * e / (q + extra)
                    })
                    .sum();
                sum / window.len() as f64
            })
            .collect()
    };
    let all = (0.0, f64::INFINITY);
    let rms = |v: Vec<f64>| v.iter().map(|x| x.sqrt()).collect::<Vec<_>>();
    let (with, without) = (rms(z2(Some(true), all)), rms(z2(None, all)));
    eprintln!("default run, misses / σ (RMS): {with:.2?}; quantization alone {without:.2?}");
    assert!(with.iter().all(|z| (0.55..=1.4).contains(z)), "{with:?}");
    assert!(without[4..].iter().all(|z| *z > 3.0), "{without:?}");
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let fast = (120.0, 180.0);
    let (now, before) = (mean(z2(Some(true), fast)), mean(z2(Some(false), fast)));
    for w in [
        (60.0, 120.0),
        (180.0, 300.0),
        (300.0, 420.0),
        (420.0, 540.0),
        (540.0, 601.0),
    ] {
        eprintln!(
            "  {w:?} s: mean z² {:.2} (without the a q̈ term {:.2})",
            mean(z2(Some(true), w)),
            mean(z2(Some(false), w))
        );
    }
    eprintln!("  the fast stretch {fast:?} s: mean z² {now:.2} (without the a q̈ term {before:.2})");
    assert!(now <= 1.6 && before >= 2.0, "{now} {before}");
}

/// The joint-rate noise of the build before the `a_j q̈` term (tuning fit of floors and `c`).
const OLD_FLOOR: [f64; 7] = [8.9e-8, 4.2e-8, 0.0, 2.6e-8, 2.7e-7, 2.2e-7, 3.8e-7];
const OLD_PER_CHANGE: f64 = 2.9e-4;
