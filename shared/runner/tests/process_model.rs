//! The filter's process model along the truth: propagate the true initial state with the
//! commands and the encoders, without measurements, and compare with the truth.

use smsnav_msgs::FLAG_END_OF_RUN;
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::estimator::Output;
use smsnav_nav::usque::{FilterConfig, Mat24};
use smsnav_nav::{Estimator, Filter, NavState};
use smsnav_pipeline::EncoderStep;
use smsnav_pipeline::truth::TruthRun;
use smsnav_runner::run::truth_state;
use std::sync::Arc;

fn scenario() -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    smsnav_config::Scenario::load(&path).unwrap()
}

/// Propagates the truth's state at `t0` over `seconds` (frames without features every second,
/// restarted from the truth at each) and returns the worst one-second errors
/// (base pos, base att, ee pos, ee att, ee rate, ee vel).
/// Per second k of the first `seconds` of the truth (simulated with `opts`), the filter's
/// model propagated from the true state at k over 1 s (commands and encoders, a frame without
/// features at k + 1), with the truth at k + 1.
fn one_second_propagations(
    s: &smsnav_config::Scenario,
    seconds: u64,
    opts: smsnav_plant::Options,
) -> Vec<(NavState, NavState)> {
    propagations(s, seconds, 1, opts, None)
}

/// As [`one_second_propagations`], over `horizon` seconds from every `horizon`-th second.
fn propagations(
    s: &smsnav_config::Scenario,
    seconds: u64,
    horizon: usize,
    opts: smsnav_plant::Options,
    measured_motion: Option<BaseMotion>,
) -> Vec<(NavState, NavState)> {
    windows(s, &Record::of(s, seconds, opts), horizon, measured_motion)
}

/// The first seconds of a truth: its states, commands and encoder readings every 10 ms.
struct Record {
    states: Vec<NavState>,
    cmds: Vec<smsnav_msgs::Commands>,
    joints: Vec<smsnav_msgs::JointReadings>,
}

impl Record {
    fn of(s: &smsnav_config::Scenario, seconds: u64, opts: smsnav_plant::Options) -> Record {
        let mut truth = TruthRun::new(s, opts).unwrap();
        let mut enc = EncoderStep::new(s);
        let mut r = Record {
            states: Vec::new(),
            cmds: Vec::new(),
            joints: Vec::new(),
        };
        while let Some(x) = truth.next_sample() {
            let (o, ts, c, _) = x.unwrap();
            if o.t_ns > seconds * 1_000_000_000 {
                break;
            }
            let last = ts.header.flags & FLAG_END_OF_RUN != 0;
            if let Some(j) = enc.on_truth(&ts, last).unwrap() {
                r.joints.push(j);
            }
            r.cmds.push(c);
            r.states.push(truth_state(&o));
        }
        r
    }
}

/// Per window of `horizon` s of the record `r`, the true state at its start propagated to its
/// end (the filter's model, or the base alone reacting to `measured_motion`), with the truth
/// there.
fn windows(
    s: &smsnav_config::Scenario,
    r: &Record,
    horizon: usize,
    measured_motion: Option<BaseMotion>,
) -> Vec<(NavState, NavState)> {
    let cfg = FilterConfig::from_scenario(s).unwrap();
    let model = Arc::new(NavModel::new(s, cfg.step_ns / 2).unwrap());
    let (states, cmds, joints) = (&r.states, &r.cmds, &r.joints);
    let step = 100 * horizon;
    (0..(states.len() - 1) / step)
        .map(|k| {
            let t0 = (k * horizon) as u64 * 1_000_000_000;
            if let Some(measured_motion) = &measured_motion {
                let x = base_with_measured_motion(
                    &model,
                    measured_motion,
                    cmds,
                    joints,
                    states[k * step],
                    t0,
                    horizon,
                );
                return (x, states[(k + 1) * step]);
            }
            let p0 = Mat24::identity() * 1e-12;
            let filter = Filter::new(cfg.clone(), model.clone(), t0, states[k * step], &p0);
            let mut est = Estimator::new(filter);
            for i in k * step..=(k + 1) * step {
                est.on_commands(&cmds[i]).unwrap();
                est.on_joints(&joints[i]).unwrap();
            }
            let mut h = smsnav_msgs::FeatureFrameHeader::default();
            h.header.t_sim_ns = t0 + horizon as u64 * 1_000_000_000;
            h.header.seq = k as u64;
            assert!(est.on_frame(&h, &[]));
            let mut out = Vec::new();
            est.poll(&mut out);
            let p = out
                .iter()
                .rev()
                .find_map(|o| match o {
                    Output::Estimate(_, p) => Some(p.state),
                    _ => None,
                })
                .unwrap();
            (p, states[(k + 1) * step])
        })
        .collect()
}

/// The arm's motion the base reacts to in [`base_with_measured_motion`].
#[derive(Clone)]
enum BaseMotion {
    /// Fitted to the encoders (`Inputs::joint_accel_fit` over each step and the half second
    /// before), the nominal robot's reaction (`NavModel::base_accelerations_measured`).
    Fitted,
    /// What the commands give the nominal robot, the reaction of this calibrated robot
    /// (`NavModel::base_accelerations_calibrated`).
    Commanded(smsnav_multibody::Model),
    /// The drives' reference, the reaction of this calibrated robot
    /// (`NavModel::base_accelerations_referenced`: the calibrated filter's).
    Referenced(smsnav_multibody::Model),
    /// As `Referenced`, without the drives' rotors in the reaction.
    ReferencedWithoutRotors(smsnav_multibody::Model),
}

/// `x0` at `t0_ns` propagated `horizon` s (RK4, 1 s steps), the base reacting to the arm's
/// `motion`; the EE is left as it was.
fn base_with_measured_motion(
    model: &NavModel,
    motion: &BaseMotion,
    cmds: &[smsnav_msgs::Commands],
    joints: &[smsnav_msgs::JointReadings],
    x0: NavState,
    t0_ns: u64,
    horizon: usize,
) -> NavState {
    use smsnav_nav::dynamics::{nav_derivative, nav_rk4_combine, nav_step, rk4_weights};
    let mut inputs = smsnav_nav::inputs::Inputs::new(model.n_joints());
    let (i0, i1) = (
        (t0_ns / 10_000_000) as usize,
        (t0_ns / 10_000_000) as usize + 100 * horizon,
    );
    for i in i0.saturating_sub(50)..=i1 {
        inputs.push_joints(&joints[i]).unwrap();
        inputs.push_commands(&cmds[i]).unwrap();
    }
    let mut dw = model.workspace();
    let mut rigid = model.clone();
    rigid.rotors.clear();
    let mut x = x0;
    let h_ns = 1_000_000_000u64;
    for step in 0..horizon as u64 {
        let t = t0_ns + step * h_ns;
        let (t_ref, c) = inputs
            .joint_accel_fit(t.saturating_sub(500_000_000), t + h_ns)
            .unwrap();

        let times = [t, t + h_ns / 2, t + h_ns / 2, t + h_ns];
        let dts = [0.0, 0.5, 0.5, 1.0];
        let mut k: Vec<smsnav_nav::dynamics::NavDot> = Vec::new();
        for s in 0..4 {
            let xs = if s == 0 {
                x
            } else {
                nav_step(&x, &k[s - 1], dts[s])
            };
            let (mut q, mut qd) = ([0.0; 16], [0.0; 16]);
            inputs.joints_at(times[s], &mut q, &mut qd).unwrap();
            let tau = (times[s] as f64 - t_ref as f64) * 1e-9;
            let qdd: Vec<f64> = c.iter().map(|(a, b)| a + b * tau).collect();
            let at = *model.orbit.at(times[s]).unwrap();
            let cmd = *inputs.command_at(times[s]).unwrap();
            let acc = match motion {
                BaseMotion::Fitted => {
                    model.base_accelerations_measured(&mut dw, &at, &xs.base, &q, &qd, &qdd, &cmd)
                }
                BaseMotion::Commanded(r) => {
                    model.base_accelerations_calibrated(r, &mut dw, &at, &xs.base, &q, &qd, &cmd)
                }
                BaseMotion::Referenced(r) => model
                    .base_accelerations_referenced(r, &mut dw, &at, &xs.base, &q, &cmd, times[s]),
                BaseMotion::ReferencedWithoutRotors(r) => rigid
                    .base_accelerations_referenced(r, &mut dw, &at, &xs.base, &q, &cmd, times[s]),
            }
            .unwrap();
            k.push(nav_derivative(&xs, &acc, &at));
        }
        x = nav_rk4_combine(&x, &[k[0], k[1], k[2], k[3]], rk4_weights(1.0), 1.0);
    }
    x
}

fn one_second_errors(s: &smsnav_config::Scenario, seconds: u64) -> [f64; 6] {
    let mut worst = [0.0f64; 6];
    let mut sq = [0.0f64; 6];
    for (p, tr) in one_second_propagations(s, seconds, smsnav_plant::Options::default()) {
        let e = [
            (p.base.r_lvlh - tr.base.r_lvlh).norm(),
            p.base.q_lvlh_from_body.angle_to(&tr.base.q_lvlh_from_body),
            (p.ee.r_lvlh - tr.ee.r_lvlh).norm(),
            p.ee.q_lvlh_from_body.angle_to(&tr.ee.q_lvlh_from_body),
            (p.ee.omega_body - tr.ee.omega_body).norm(),
            (p.ee.v_lvlh - tr.ee.v_lvlh).norm(),
        ];
        for i in 0..6 {
            worst[i] = worst[i].max(e[i]);
            sq[i] += e[i] * e[i];
        }
    }
    let rms: Vec<String> = sq
        .iter()
        .map(|x| format!("{:.2e}", (x / seconds as f64).sqrt()))
        .collect();
    eprintln!("RMS 1 s propagation errors (base m, rad; EE m, rad, rad/s, m/s): {rms:?}");
    worst
}

/// Setup: the first 20 s, the filter's model propagated 1 s from the true state each second.
/// Expected: the worst 1 s errors below 3× what was measured (base 1.8e-6 m / 6.0e-6 rad, EE
/// 2.0e-5 m / 1.8e-5 rad, EE rate 1.8e-5 rad/s, EE velocity 9.4e-6 m/s; RMS 4e-7 m / 1.4e-6 rad
/// and 4.6e-6 m / 4.2e-6 rad): a dropped rotor armature (0.2 rad/s² on the wrist) or a wrong
/// frame in the EE's acceleration misses by orders of magnitude.
#[test]
fn the_process_model_follows_the_truth_over_one_second() {
    let mut s = scenario();
    if let Ok(h) = std::env::var("NAV_STEP_NS") {
        s.filter_step_ns = h.parse().unwrap();
    }
    let seconds = std::env::var("NAV_SECONDS").map_or(20, |v| v.parse().unwrap());
    let w = one_second_errors(&s, seconds);
    eprintln!(
        "worst 1 s propagation errors: base {:.2e} m {:.2e} rad, EE {:.2e} m {:.2e} rad, EE rate {:.2e} rad/s, EE vel {:.2e} m/s",
        w[0], w[1], w[2], w[3], w[4], w[5]
    );
    let limit = [5.4e-6, 1.8e-5, 6e-5, 5.4e-5, 5.4e-5, 2.8e-5];
    for (k, (e, l)) in w.iter().zip(limit).enumerate() {
        assert!(*e < l, "quantity {k}: {e:e} ≥ {l:e} ({w:?})");
    }
}

/// Where the campaign's common-mode errors come from, term by term: the 1 s propagation
/// error of the filter's model from the true state (filter coordinates), per second over the
/// whole run, against the process noise's 1 s σ, with the truth's calibration errors on and
/// off, over the windows where the 900-run ensemble has every run outside ±3σ on a rate
/// (135–155 s, 260–290 s, 390–430 s) and between them. Measured: the calibration errors make
/// the base-rate mismatch 4–25× larger away from the EE keypoint at 150 s (1.9× there), and
/// without them only that keypoint (the reference's acceleration turning) stays above 1σ. `NAV_SECONDS` shortens it.
#[test]
fn calibration_errors_dominate_the_model_mismatch() {
    let seconds = std::env::var("NAV_SECONDS").map_or(600, |v| v.parse().unwrap());
    let windows = [
        (0.0, 130.0),
        (135.0, 155.0),
        (160.0, 255.0),
        (260.0, 290.0),
        (295.0, 385.0),
        (390.0, 430.0),
        (435.0, 600.0),
    ];
    let s = scenario();
    let q = &s.file.filter.process_noise;
    // 1 s σ of the rates under the white-acceleration process noise
    let sig = [
        q.base_angular_accel_psd_rad2_s3.sqrt(),
        q.base_linear_accel_psd_m2_s3.sqrt(),
        q.ee_angular_accel_psd_rad2_s3.sqrt(),
        q.ee_linear_accel_psd_m2_s3.sqrt(),
    ];
    let mut table = Vec::new();
    for (name, calibration) in [("truth as is", true), ("no calibration errors", false)] {
        let opts = smsnav_plant::Options {
            calibration,
            ..Default::default()
        };
        let e = per_second_errors(&s, seconds, opts);
        eprintln!(
            "== {name}: RMS 1 s rate errors / process-noise 1 s σ (base ω, base v, EE ω, EE v)"
        );
        let mut rows = Vec::new();
        for (a, b) in windows {
            let sel: Vec<&(f64, [f64; 24])> = e.iter().filter(|(t, _)| *t >= a && *t < b).collect();
            if sel.is_empty() {
                continue;
            }
            let rms = |i0: usize| {
                (sel.iter()
                    .map(|(_, x)| (i0..i0 + 3).map(|i| x[i] * x[i]).sum::<f64>())
                    .sum::<f64>()
                    / sel.len() as f64)
                    .sqrt()
            };
            let r = [
                rms(6) / sig[0],
                rms(9) / sig[1],
                rms(18) / sig[2],
                rms(21) / sig[3],
            ];
            eprintln!(
                "  {a:5.0}–{b:5.0} s: {:6.2} {:6.2} {:6.2} {:6.2}",
                r[0], r[1], r[2], r[3]
            );
            assert!(r.iter().all(|x| x.is_finite()), "{r:?}");
            rows.push(((a, b), r));
        }
        table.push(rows);
    }
    for (with, without) in table[0].iter().zip(&table[1]) {
        let ((a, b), w) = with;
        let (_, wo) = without;
        if *a == 135.0 {
            // the keypoint: a mismatch of its own remains, the calibration adds to it
            assert!(w[0] > wo[0] && wo[0] > 1.0, "{a}–{b} s: {w:?} vs {wo:?} σ");
            continue;
        }
        assert!(
            w[0] > 3.0 * wo[0],
            "{a}–{b} s: base-rate mismatch {:.2} σ with calibration errors, {:.2} σ without",
            w[0],
            wo[0]
        );
        assert!(
            wo.iter().all(|x| *x < 1.0),
            "{a}–{b} s: mismatch without calibration errors {wo:?} σ"
        );
    }
}

/// Per second k, the filter's state propagated from the truth at k over 1 s against the truth
/// at k + 1, as the error state (truth relative to the propagation).
fn per_second_errors(
    s: &smsnav_config::Scenario,
    seconds: u64,
    opts: smsnav_plant::Options,
) -> Vec<(f64, [f64; 24])> {
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
    one_second_propagations(s, seconds, opts)
        .into_iter()
        .enumerate()
        .map(|(k, (p, tr))| {
            let e = tr.error_from(&p, &grp);
            (k as f64, std::array::from_fn(|i| e[i]))
        })
        .collect()
}

/// The default scenario's text with `edit` applied, resolved again.
fn scenario_text(edit: impl FnOnce(String) -> String) -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    smsnav_config::Scenario::from_toml(&text, &path).unwrap()
}

/// RMS over `seconds` of the 1 s propagation errors of the EE (position m, attitude rad, rate
/// rad/s, velocity m/s) and the base (position, attitude).
fn one_second_rms(s: &smsnav_config::Scenario, seconds: u64, calibration: bool) -> [f64; 6] {
    let opts = smsnav_plant::Options {
        calibration,
        ..Default::default()
    };
    let mut sq = [0.0f64; 6];
    let pairs = one_second_propagations(s, seconds, opts);
    for (p, tr) in &pairs {
        let e = [
            (p.ee.r_lvlh - tr.ee.r_lvlh).norm(),
            p.ee.q_lvlh_from_body.angle_to(&tr.ee.q_lvlh_from_body),
            (p.ee.omega_body - tr.ee.omega_body).norm(),
            (p.ee.v_lvlh - tr.ee.v_lvlh).norm(),
            (p.base.r_lvlh - tr.base.r_lvlh).norm(),
            p.base.q_lvlh_from_body.angle_to(&tr.base.q_lvlh_from_body),
        ];
        for i in 0..6 {
            sq[i] += e[i] * e[i];
        }
    }
    sq.map(|x| (x / pairs.len() as f64).sqrt())
}

/// Where the EE's 1 s model mismatch comes from, term by term (issue 22 point 3): the filter's
/// model propagated 1 s from the true state over the first 120 s, with the truth as is, without
/// its calibration errors, then also with joints 16× stiffer (the flexibility's deflection ÷16;
/// plant step 0.5 ms for the faster modes), or with encoders 64× finer (the quantization and
/// linear interpolation of the readings). Measured (RMS, EE rate / velocity): as is 2.16e-6
/// rad/s / 2.33e-6 m/s; without calibration errors 1.96e-6 / 1.04e-6; stiffer 2.51e-6 /
/// 3.02e-6; finer encoders 1.83e-6 / 0.99e-6. Expected: the calibration errors are most of the
/// EE velocity mismatch but a tenth of the rate mismatch; neither less deflection nor finer
/// encoders removes what is left of the rate mismatch (stiffer joints make it larger): it is
/// not the flexibility's deflection nor the encoders' interpolation. The candidate that
/// remains is the drives' position-loop torques, which act on the joints and are not in the
/// published commands (stiffer joints pass more of them to the links).
#[test]
fn the_ee_model_mismatch_term_by_term() {
    let seconds = std::env::var("NAV_SECONDS").map_or(120, |v| v.parse().unwrap());
    let base = scenario();
    let stiff = scenario_text(|t| {
        t.replacen(
            "stiffness_nm_rad = [1.2e5, 1.2e5, 8.0e4, 8.0e4, 2.0e4, 4.0e4, 5.0e3]",
            "stiffness_nm_rad = [1.92e6, 1.92e6, 1.28e6, 1.28e6, 3.2e5, 6.4e5, 8.0e4]",
            1,
        )
        .replacen(
            "integration_step_s = 0.0025",
            "integration_step_s = 0.0005",
            1,
        )
    });
    let fine =
        scenario_text(|t| t.replacen("counts_per_rev = 65536", "counts_per_rev = 4194304", 1));
    let rows = [
        ("truth as is", one_second_rms(&base, seconds, true)),
        (
            "no calibration errors",
            one_second_rms(&base, seconds, false),
        ),
        (
            "  and joints 16x stiffer",
            one_second_rms(&stiff, seconds, false),
        ),
        (
            "  and encoders 64x finer",
            one_second_rms(&fine, seconds, false),
        ),
    ];
    eprintln!(
        "RMS 1 s mismatch: EE position m, attitude rad, rate rad/s, velocity m/s; base position m, attitude rad"
    );
    for (name, r) in &rows {
        eprintln!("  {name:26} {:?}", r.map(|x| format!("{x:.2e}")));
    }
    let [asis, nocal, stiffer, finer] = rows.map(|r| r.1);
    // EE velocity: the calibration errors are most of it; EE rate: a small part
    assert!(asis[3] > 1.5 * nocal[3], "{asis:?} vs {nocal:?}");
    assert!(asis[2] < 1.3 * nocal[2], "{asis:?} vs {nocal:?}");
    // what is left of the rate mismatch is neither the deflection nor the encoders
    assert!(stiffer[2] > 0.8 * nocal[2], "{stiffer:?} vs {nocal:?}");
    assert!(finer[2] > 0.8 * nocal[2], "{finer:?} vs {nocal:?}");
}

/// Point 3 of issue 22, the base: its model mismatch over 1, 10, 30 and 60 s from the true
/// state, RMS per axis over the run, for four models of the arm's motion:
/// * `commands`: the nominal robot's forward dynamics under the commands (the paper's eq. 3);
/// * `fitted`: the flying base's inverse dynamics for the joints' accelerations fitted to the
///   encoders (`Inputs::joint_accel_fit`, 3 % RMS error);
/// * `commanded`: the joints move as the commands move the nominal robot, the base reacts as
///   the calibrated robot (`NavModel::base_accelerations_calibrated`, the truth's
///   calibration);
/// * `referenced`: the joints move as the drives' reference (its rate and acceleration), the
///   base reacts as the calibrated robot with the drives' rotors
///   (`NavModel::base_accelerations_referenced`: what the calibrated filter uses, with its
///   estimate), and the same without the rotors.
///
/// Measured (attitude per axis at 10 / 30 / 60 s), default scenario without the truth's
/// calibration errors: commands 3.2e-6 / 5.1e-6 / 1.0e-5 rad, fitted 2.4e-5 / 8.5e-5 rad at 10 /
/// 30 s (the fit's error costs more than the loop torques the commands miss); with them:
/// commands 1.2e-5 / 9.2e-5 rad — the calibration errors are most of the base's mismatch —,
/// commanded 3.2e-6 / 4.8e-6 / 1.5e-5, referenced without the rotors 3.1e-6 / 3.5e-6 / 1.1e-5,
/// referenced 3.1e-6 / 2.7e-6 / 8.2e-6; tuning scenario: commanded 3.2e-6 / 2.0e-5 / 6.7e-5,
/// without the rotors 2.6e-6 / 1.5e-5 / 4.2e-5, referenced 2.7e-6 / 1.5e-5 / 4.1e-5. The nominal
/// forward dynamics run at the read angles, not the plan's the feed-forward was made for: their
/// joint accelerations drift from the reference the drives hold, and the base's rate,
/// integrating the reaction to them against the read joint rates, gains a momentum the system
/// does not have (tuning scenario, 60 s: 2.0e-6 rad/s per axis against 0.92e-6). The
/// white-acceleration PSDs that match (`σ(H) = √(q H³ / 3)`) are printed.
#[test]
fn the_base_reacts_as_the_calibrated_robot_to_the_drives_reference() {
    let seconds = std::env::var("NAV_SECONDS").map_or(600, |v| v.parse().unwrap());
    const HORIZONS: [usize; 4] = [1, 10, 30, 60];
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    // per horizon, (position, attitude) RMS per axis of each motion model on one truth
    let run = |file: &str, calibration: bool, motions: &[(&str, Option<BaseMotion>)]| {
        let mut s = smsnav_config::Scenario::load(&dir.join(file)).unwrap();
        if !calibration {
            s.file.joints.zero_offset_sigma_deg = 0.0;
            s.file.joints.link_length_sigma_m = 0.0;
        }
        let opts = smsnav_plant::Options {
            calibration,
            ..Default::default()
        };
        let record = Record::of(&s, seconds, opts);
        let mut rows = Vec::new();
        for (name, motion) in motions {
            let mut row = Vec::new();
            for h in HORIZONS {
                let e = windows(&s, &record, h, motion.clone());
                let rms = |f: &dyn Fn(&(NavState, NavState)) -> f64| {
                    (e.iter().map(|x| f(x).powi(2)).sum::<f64>() / e.len() as f64).sqrt()
                };
                let r = rms(&|(p, t)| (p.base.r_lvlh - t.base.r_lvlh).norm() / 3f64.sqrt());
                let a = rms(&|(p, t)| {
                    p.base.q_lvlh_from_body.angle_to(&t.base.q_lvlh_from_body) / 3f64.sqrt()
                });
                let w = rms(&|(p, t)| (p.base.omega_body - t.base.omega_body).norm() / 3f64.sqrt());
                let h3 = (h * h * h) as f64;
                eprintln!(
                    "{file}, {}, {name}, {h:2} s: base position {r:.2e} m, attitude {a:.2e} rad, rate {w:.2e} rad/s per axis → PSD {:.1e} m²/s³, {:.1e} rad²/s³",
                    if calibration {
                        "calibration errors"
                    } else {
                        "no calibration errors"
                    },
                    3.0 * r * r / h3,
                    3.0 * a * a / h3
                );
                row.push((r, a));
            }
            rows.push(row);
        }
        rows
    };
    let truth_robot = |file: &str| {
        let s = smsnav_config::Scenario::load(&dir.join(file)).unwrap();
        let p = smsnav_runner::run::true_params(&s, s.file.run.seed);
        let (zero, origin) = smsnav_nav::arm::split_params(&p, s.n_joints);
        NavModel::new(&s, 500_000_000)
            .unwrap()
            .robot
            .with_joint_offsets(&zero, &origin)
    };
    let plain = run(
        "default.toml",
        false,
        &[("commands", None), ("fitted", Some(BaseMotion::Fitted))],
    );
    let robot = truth_robot("default.toml");
    let cal = run(
        "default.toml",
        true,
        &[
            ("commands", None),
            ("commanded", Some(BaseMotion::Commanded(robot.clone()))),
            (
                "referenced, rigid",
                Some(BaseMotion::ReferencedWithoutRotors(robot.clone())),
            ),
            ("referenced", Some(BaseMotion::Referenced(robot))),
        ],
    );
    let robot = truth_robot("tuning.toml");
    let tuning = run(
        "tuning.toml",
        true,
        &[
            ("commanded", Some(BaseMotion::Commanded(robot.clone()))),
            (
                "referenced, rigid",
                Some(BaseMotion::ReferencedWithoutRotors(robot.clone())),
            ),
            ("referenced", Some(BaseMotion::Referenced(robot))),
        ],
    );
    for k in 1..3 {
        let (c, f) = (plain[0][k], plain[1][k]);
        assert!(c.0 < f.0 && c.1 < f.1, "{k}: {c:?} vs {f:?}");
        // the calibration errors' share of the mismatch is removed by the calibrated reaction
        let (cc, cr) = (cal[0][k], cal[1][k]);
        assert!(cr.1 < 0.5 * cc.1 && cr.0 < cc.0, "{k}: {cr:?} vs {cc:?}");
        assert!(cr.1 < 2.0 * c.1 && cr.0 < 2.0 * c.0, "{k}: {cr:?} vs {c:?}");
    }
    // over the horizons the filter remembers, the reference's motion keeps the momentum
    for (name, rows) in [("default", &cal[1..]), ("tuning", &tuning[..])] {
        for k in 2..4 {
            let (commanded, rigid, referenced) = (rows[0][k], rows[1][k], rows[2][k]);
            assert!(
                referenced.1 < 0.8 * commanded.1,
                "{name}, {} s: {referenced:?} vs {commanded:?}",
                HORIZONS[k]
            );
            // the rotors' reaction is part of the base's motion
            assert!(
                referenced.1 < rigid.1,
                "{name}, {} s: {referenced:?} vs {rigid:?} without the rotors",
                HORIZONS[k]
            );
        }
    }
}

/// The measured-motion base dynamics against the forward dynamics: given the joint
/// accelerations the forward dynamics (ABA) produce under some joint torques, the flying
/// base's inverse dynamics give back the same base acceleration (to 1e-9 relative). The
/// forward dynamics are the paper filter's rigid robot (its rotors only as reflected inertia
/// on the joints), so the inverse runs without the rotors' stator reactions.
#[test]
fn the_measured_motion_base_dynamics_invert_the_forward_dynamics() {
    let s = scenario();
    let mut model = NavModel::new(&s, 500_000_000).unwrap();
    model.rotors.clear();
    let mut dw = model.workspace();
    let at = *model.orbit.at(100_000_000_000).unwrap();
    let base = smsnav_nav::BodyMotion {
        q_lvlh_from_body: nalgebra::UnitQuaternion::from_euler_angles(0.2, -0.1, 0.4),
        r_lvlh: nalgebra::Vector3::new(-12.0, 1.0, 0.5),
        omega_body: nalgebra::Vector3::new(1e-3, -2e-3, 5e-4),
        v_lvlh: nalgebra::Vector3::new(1e-3, 0.0, -2e-3),
    };
    let n = model.n_joints();
    let q: Vec<f64> = (0..n).map(|i| 0.3 * (i as f64 + 1.0).sin()).collect();
    let qd: Vec<f64> = (0..n).map(|i| 0.01 * (i as f64 + 0.5).cos()).collect();
    let mut cmd = smsnav_nav::inputs::CommandSample {
        t_ns: 0,
        torque_body: [0.1, -0.2, 0.05],
        force_body: [1.0, 0.5, -0.3],
        tau: [0.0; 8],
        tau_ff: [0.0; 8],
        q_ref: [0.0; 8],
        qd_ref: [0.0; 8],
        qdd_ref: [0.0; 8],
    };
    for i in 0..n {
        cmd.tau[i] = 0.5 * (i as f64 - 3.0);
    }
    let fwd = model
        .accelerations(&mut dw, &at, &base, &q, &qd, &cmd)
        .unwrap();
    // the joint accelerations of that forward dynamics
    let qdd = dw.joint_accelerations().to_vec();
    let inv = model
        .base_accelerations_measured(&mut dw, &at, &base, &q, &qd, &qdd, &cmd)
        .unwrap();
    let rel = |a: &nalgebra::Vector3<f64>, b: &nalgebra::Vector3<f64>| (a - b).norm() / b.norm();
    assert!(
        rel(&inv.alpha_base, &fwd.alpha_base) < 1e-9,
        "{inv:?} vs {fwd:?}"
    );
    assert!(rel(&inv.a_base, &fwd.a_base) < 1e-9, "{inv:?} vs {fwd:?}");
}

/// Setup: the tuning scenario (`configs/tuning.toml`) with the estimating calibrated filter at
/// the judged scenarios' `[filter.calibrated_process_noise]`, and at ten times it. Expected, at
/// the scenario's, for every pose quantity: the filter's last-200 s RMS is at most 1.02× that
/// of the efficient estimator of the same draw (`nav::bound::Realized`: its structure's
/// linearization at the truth with zero process noise, fed the run's own pixel noise and
/// initial error): the noise costs at most 2 %; the covariance it makes the filter carry (its
/// structure's bound with the filter's noise) is at most 0.5 % over that estimator's (b) (a 1 %
/// larger variance moves the average NEES 1 % low, half the 900-run band's ±2 %); the same
/// estimator with the filter's noise and an exact model makes the filter's errors to 5 % (the
/// model mismatch moves nothing the cameras see); at ten times the noise one of the two
/// fails (the largest value of the decade grid that meets both); the judged scenarios take
/// exactly these values and name this scenario. Measured: cost 1.00, 0.99, 1.00, 0.99,
/// covariance 1.0015–1.0019 (10×: cost 1.01, 1.00, 1.01, 1.00, covariance 1.013–1.018: the
/// previous value, whose late-run inflation kept the 200-run campaign's NEES 5 % low); the
/// filter / the exact-model estimator 0.99–1.00.
#[test]
fn the_calibrated_process_noise_costs_the_tuning_scenario_at_most_2_percent() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut tuning = smsnav_config::Scenario::load(&dir.join("tuning.toml")).unwrap();
    let chosen = smsnav_config::Scenario::load(&dir.join("default.toml"))
        .unwrap()
        .file
        .filter
        .calibrated_process_noise
        .expect("default.toml: no [filter.calibrated_process_noise]");
    assert_eq!(chosen.tuned_on, "tuning.toml", "default.toml");
    tuning.file.filter.calibrated_process_noise = Some(chosen.clone());
    let grp =
        smsnav_geometry::Grp::new(tuning.file.filter.grp_a, tuning.file.filter.grp_f).unwrap();
    let realized = |scale: f64| {
        let mut s = tuning.clone();
        let c = s.file.filter.calibrated_process_noise.as_mut().unwrap();
        c.base_linear_accel_psd_m2_s3 *= scale;
        c.base_angular_accel_psd_rad2_s3 *= scale;
        let out = smsnav_runner::run::run(
            &s,
            &smsnav_runner::run::RunOptions {
                bound: true,
                calibration: Some(smsnav_config::CalibrationMode::Estimate),
                ..Default::default()
            },
        )
        .unwrap();
        let b = smsnav_evaluation::summary::summarize(&out, &grp)
            .bound
            .unwrap();
        let k = b.kinematic.unwrap();
        // the covariance the noise adds: the structure's bound with the filter's noise over (b)
        let inflation = [
            k.filter_noise_base[0] / k.learn_base[0],
            k.filter_noise_base[1] / k.learn_base[1],
            k.filter_noise_ee[0] / k.learn_ee[0],
            k.filter_noise_ee[1] / k.learn_ee[1],
        ];
        let r = k.realized.unwrap();
        eprintln!(
            "PSDs ×{scale}: filter / efficient on the draw {:?}, / the exact-model estimator with its noise {:?}, covariance over (b) {inflation:?}",
            r.efficiency, r.filter_over_filter_noise
        );
        (r, inflation)
    };
    let (at, inflation) = realized(1.0);
    for k in 0..4 {
        assert!(at.efficiency[k] <= 1.02, "{:?}", at.efficiency);
        assert!(inflation[k] <= 1.005, "{inflation:?}");
        assert!(
            (at.filter_over_filter_noise[k] - 1.0).abs() <= 0.05,
            "{:?}",
            at.filter_over_filter_noise
        );
    }
    let (above, above_inflation) = realized(10.0);
    assert!(
        above.efficiency.iter().any(|e| *e > 1.02) || above_inflation.iter().any(|i| *i > 1.005),
        "ten times the noise costs no more and inflates the covariance no more: {:?}, {above_inflation:?}",
        above.efficiency
    );
    for name in ["realistic.toml", "closed_loop.toml", "images.toml"] {
        let judged = smsnav_config::Scenario::load(&dir.join(name)).unwrap();
        let c = judged
            .file
            .filter
            .calibrated_process_noise
            .clone()
            .unwrap_or_else(|| panic!("{name}: no [filter.calibrated_process_noise]"));
        assert_eq!(c.tuned_on, "tuning.toml", "{name}");
        assert_eq!(
            [
                c.base_linear_accel_psd_m2_s3,
                c.base_angular_accel_psd_rad2_s3
            ],
            [
                chosen.base_linear_accel_psd_m2_s3,
                chosen.base_angular_accel_psd_rad2_s3
            ],
            "{name}"
        );
    }
}
