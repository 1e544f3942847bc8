//! Tests of the truth plant: tracking, range, flexible-joint convergence, calibration errors,
//! determinism and momentum/energy bookkeeping.

use super::*;
use crate::plant::camera_mount_errors;
use nalgebra::{Isometry3, Vector3, Vector6};
use smsnav_multibody::{State, Workspace};

/// The plant flown by the scenario's flight software (open loop in these scenarios).
struct Flown {
    p: Plant,
    c: smsnav_gnc::Controller,
    /// The commands in force.
    cmd: DriveCommand,
}

impl Flown {
    fn new(s: &smsnav_config::Scenario, o: Options) -> Flown {
        let mut p = Plant::new(s, o).unwrap();
        let mut c = smsnav_gnc::Controller::new(s, p.nominal_model(), o.gravity).unwrap();
        let cmd = c.command(0).unwrap();
        p.apply(cmd.clone()).unwrap();
        Flown { p, c, cmd }
    }

    /// One truth sample on: the output there (the commands computed for it applied).
    fn advance(&mut self) -> TruthOut {
        self.p.advance_sample().unwrap();
        let o = self.p.output();
        self.cmd = self.c.command(o.t_ns).unwrap();
        self.p.apply(self.cmd.clone()).unwrap();
        o
    }
}

fn scenario() -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    smsnav_config::Scenario::load(&path).unwrap()
}

/// Documented sizes (ARCHITECTURE.md, "Truth plant"): the default scenario, base open loop,
/// stays within these (measured: 8.3e-5 rad, 1.1e-5 rad, 12.9 mm, 0.34°).
const MOTOR_TRACKING_RAD: f64 = 2e-4;
const DEFLECTION_RAD: f64 = 1e-4;
const BASE_TRACKING_M: f64 = 0.02;
const BASE_POINTING_DEG: f64 = 0.5;

/// Setup: the default scenario, all 600 s, truth with calibration errors, gravity, control.
/// Expected: base within 12–20 m of the target throughout; motors track the reference, joints
/// deflect and the base follows its line within the documented sizes; the base camera keeps the
/// target on its boresight; reference joints stay within their limits.
#[test]
fn default_run_tracks_its_guidance_and_stays_between_12_and_20_m() {
    let s = scenario();
    let mut f = Flown::new(&s, Options::default());
    let limits: Vec<(f64, f64)> =
        f.p.nominal_model()
            .bodies
            .iter()
            .skip(1)
            .map(|b| b.joint.as_ref().unwrap().limits)
            .collect();
    let (mut motor, mut defl, mut base, mut point) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut rmin, mut rmax) = (f64::INFINITY, 0.0f64);
    let samples = s.duration_ns / s.truth_period_ns;
    for _ in 0..samples {
        let o = f.advance();
        let (p, q_ref) = (&f.p, &f.cmd.q_ref);
        for (i, (lo, hi)) in limits.iter().enumerate() {
            let gear = p.drives().gear[i];
            motor = motor.max((o.q_motor[i] / gear - q_ref[i]).abs());
            defl = defl.max(
                (o.q_motor[i] / gear - (o.q_link[i] - p.calibration().zero_offsets_rad[i])).abs(),
            );
            assert!(
                q_ref[i] >= *lo && q_ref[i] <= *hi,
                "joint {i} reference outside its limits"
            );
        }
        let planned = f.c.guidance().base(o.t_ns as f64 * 1e-9);
        base = base.max((o.base.r_lvlh - planned.motion.r_lvlh).norm());
        let cam = &o.cameras[0];
        point = point.max(
            (cam.rotation * Vector3::z())
                .angle(&(-cam.translation.vector))
                .to_degrees(),
        );
        let range = o.base.r_lvlh.norm();
        rmin = rmin.min(range);
        rmax = rmax.max(range);
    }
    eprintln!(
        "600 s: motor tracking {motor:.2e} rad, deflection {defl:.2e} rad, base tracking {base:.2e} m, base camera off-axis {point:.3}°, range {rmin:.2}–{rmax:.2} m"
    );
    assert!(motor < MOTOR_TRACKING_RAD, "motor tracking {motor:e}");
    assert!(defl < DEFLECTION_RAD && defl > 0.0, "deflection {defl:e}");
    assert!(base < BASE_TRACKING_M, "base tracking {base:e}");
    assert!(point < BASE_POINTING_DEG, "pointing {point}");
    assert!(rmin >= 12.0 && rmax <= 20.0, "range {rmin}–{rmax}");
}

fn ee_after(stiffness_scale: f64, step_ns: u64, seconds: u64) -> Vector3<f64> {
    let mut s = scenario();
    for (k, d) in s
        .file
        .joints
        .stiffness_nm_rad
        .iter_mut()
        .zip(s.file.joints.damping_nms_rad.iter_mut())
    {
        *k *= stiffness_scale;
        *d *= stiffness_scale.sqrt(); // same damping ratio
    }
    s.integration_step_ns = step_ns;
    let mut f = Flown::new(
        &s,
        Options {
            calibration: false,
            ..Options::default()
        },
    );
    let mut o = f.p.output();
    for _ in 0..seconds * 100 {
        o = f.advance();
    }
    o.ee.r_lvlh
}

/// Setup: the same run with the joints 1×, 10× and 100× stiffer (same damping ratio, smaller
/// steps for the stiffer ones). Expected: the EE trajectory converges as the stiffness grows,
/// the difference to the stiffest shrinking roughly like 1/K (the rigid limit).
#[test]
fn stiff_joints_converge_to_the_rigid_model() {
    let seconds = 20;
    let e1 = ee_after(1.0, 1_000_000, seconds);
    let e10 = ee_after(10.0, 250_000, seconds);
    let e100 = ee_after(100.0, 100_000, seconds);
    let (d1, d10) = ((e1 - e100).norm(), (e10 - e100).norm());
    eprintln!(
        "EE difference to the 100× stiffer plant after {seconds} s: 1×: {d1:.2e} m, 10×: {d10:.2e} m"
    );
    assert!(d1 > 0.0 && d10 < d1 / 3.0, "no convergence: {d1:e} {d10:e}");
}

/// Setup: the truth robot has seeded calibration errors; the EE pose is computed from the
/// nominal URDF, the true base pose and the encoder angles θ/N (what a navigation system without
/// the filter would do). Expected: a documented, non-trivial error; without calibration errors
/// it vanishes (only the tiny joint deflections remain).
#[test]
fn calibration_errors_make_nominal_kinematics_miss_the_true_ee_pose() {
    let s = scenario();
    let measure = |cal: bool| {
        let mut f = Flown::new(
            &s,
            Options {
                calibration: cal,
                ..Options::default()
            },
        );
        let model = f.p.nominal_model().clone();
        let tool = model.frame_index(&s.file.chaser.ee_link).unwrap();
        let mut ws = Workspace::new(&model);
        let (mut worst_p, mut worst_a) = (0.0f64, 0.0f64);
        for _ in 0..60 {
            let mut o = f.p.output();
            for _ in 0..100 {
                o = f.advance();
            }
            let q: Vec<f64> = o
                .q_motor
                .iter()
                .zip(&f.p.drives().gear)
                .map(|(t, g)| t / g)
                .collect();
            let base = Isometry3::from_parts(o.base.r_lvlh.into(), o.base.q_lvlh_from_body);
            let zero = Vector6::zeros();
            ws.kinematics(
                &model,
                &State {
                    base_pose: &base,
                    base_twist: &zero,
                    q: &q,
                    qd: &vec![0.0; q.len()],
                },
            )
            .unwrap();
            let ee = ws.frame_pose(&model, tool);
            worst_p = worst_p.max((ee.translation.vector - o.ee.r_lvlh).norm());
            worst_a = worst_a.max(ee.rotation.angle_to(&o.ee.q_lvlh_from_body).to_degrees());
        }
        (worst_p, worst_a)
    };
    let (pos, att) = measure(true);
    let (pos0, att0) = measure(false);
    eprintln!(
        "nominal kinematics + encoders vs truth EE: {pos:.4} m, {att:.3}° with calibration errors; {pos0:.1e} m, {att0:.1e}° without"
    );
    assert!(pos > 2e-3 && pos < 0.05, "EE position error {pos}");
    assert!(att > 0.05 && att < 2.0, "EE attitude error {att}");
    // measured without calibration errors: 1.4e-6 m, 3.2e-5° (joint deflections only)
    assert!(
        pos0 < 5e-6 && att0 < 1e-4,
        "without calibration errors: {pos0} {att0}"
    );
}

/// Setup: the default scenario (open-loop base) twice, the second with the true initial base
/// pose moved by 10 cm and turned by 2°. Expected: every published command (base wrench, joint
/// torque commands) is bit-identical sample for sample: they are the feed-forward of the
/// reference and know nothing of the true state, while the truth itself differs.
/// Invariant: DESIGN invariant 6 for the commands stream.
#[test]
fn open_loop_commands_do_not_depend_on_the_true_state() {
    let s = scenario();
    let perturbed = Options {
        initial_base_perturbation: Isometry3::from_parts(
            nalgebra::Translation3::new(0.06, -0.05, 0.06),
            nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(0.02, -0.02, 0.02)),
        ),
        ..Options::default()
    };
    let mut a = Flown::new(&s, Options::default());
    let mut b = Flown::new(&s, perturbed);
    let mut dbase = 0.0f64;
    for _ in 0..2000 {
        let (oa, ob) = (a.advance(), b.advance());
        dbase = dbase.max((oa.base.r_lvlh - ob.base.r_lvlh).norm());
        assert_eq!(a.cmd, b.cmd);
    }
    eprintln!("20 s: base states differ by up to {dbase:.3} m, commands identical");
    assert!(dbase > 0.05, "the perturbation reached the truth: {dbase}");
}

#[test]
fn identical_seeds_give_identical_output_and_other_seeds_other_robots() {
    let s = scenario();
    let run = |s: &smsnav_config::Scenario| {
        let mut f = Flown::new(s, Options::default());
        for _ in 0..200 {
            f.advance();
        }
        (f.p.output(), f.p.calibration().clone())
    };
    let (a, ca) = run(&s);
    let (b, cb) = run(&s);
    assert_eq!(a, b, "same seed, same scenario: bit-identical truth");
    assert_eq!(ca, cb);
    let mut other = s.clone();
    other.file.run.seed += 1;
    let (c, cc) = run(&other);
    assert_ne!(ca, cc);
    assert_ne!(a.ee.r_lvlh, c.ee.r_lvlh);
    // the calibration errors have the configured sizes
    let z = &ca.zero_offsets_rad;
    let rms = (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64)
        .sqrt()
        .to_degrees();
    assert!(
        rms > 0.2 * s.file.joints.zero_offset_sigma_deg
            && rms < 3.0 * s.file.joints.zero_offset_sigma_deg,
        "rms {rms}"
    );
}

fn free_motion_energy_drift(
    step_ns: u64,
    rotor_mismatch: f64,
    seconds: u64,
) -> (f64, f64, f64, f64) {
    let mut s = scenario();
    s.file
        .joints
        .damping_nms_rad
        .iter_mut()
        .for_each(|d| *d = 0.0);
    s.integration_step_ns = step_ns;
    let mut p = Plant::new(
        &s,
        Options {
            gravity: false,
            control: false,
            calibration: true,
            ..Options::default()
        },
    )
    .unwrap();
    let qd = [0.02, -0.03, 0.05, 0.01, -0.04, 0.06, 0.08];
    // rotors turning slightly faster than their links: the springs oscillate
    let thd: Vec<f64> = qd
        .iter()
        .zip(&p.drives().gear)
        .map(|(q, g)| q * g * (1.0 + rotor_mismatch))
        .collect();
    p.set_rates(&qd, &thd);
    let (p0, h0, e0, w0) = p.momentum_and_energy();
    assert_eq!(w0, 0.0);
    let (mut dp, mut dh, mut de, mut w_max) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for _ in 0..seconds * 100 {
        p.advance_sample().unwrap();
        let (pp, h, e, w) = p.momentum_and_energy();
        dp = dp.max((pp - p0).norm() / p0.norm());
        dh = dh.max((h - h0).norm() / h0.norm());
        de = de.max((e + w - e0).abs() / e0);
        w_max = w_max.max(w.abs() / e0);
    }
    (dp, dh, de, w_max)
}

/// Setup: gravity and control off, undamped drives, joints moving and rotors turning 1 % faster
/// than their links (the springs oscillate), at 1 ms and at the default 2.5 ms step.
/// Expected: the chaser's linear and angular momentum (rotor spins included) are conserved, and
/// so is its mechanical energy once the work `W` exchanged between rotating stators and rotors
/// (left out of the reduced rotor model's kinetic energy) is counted.
#[test]
fn momentum_and_energy_bookkeeping_with_gravity_and_control_off() {
    // (step, momentum bound, energy bound): a few times the figures measured here
    for (step_ns, momentum_bound, energy_bound) in
        [(1_000_000, 3e-13, 2e-7), (2_500_000, 1e-12, 2e-6)]
    {
        let (dp, dh, de, w) = free_motion_energy_drift(step_ns, 0.01, 10);
        eprintln!(
            "10 s free motion, {} ms step: relative drift of linear momentum {dp:.1e}, angular momentum {dh:.1e}, energy E + W {de:.1e} (|W|/E up to {w:.1e})",
            step_ns as f64 * 1e-6
        );
        assert!(
            dp < momentum_bound && dh < momentum_bound,
            "momentum {dp:e} {dh:e}"
        );
        assert!(de < energy_bound, "energy {de:e}");
    }
}

/// Setup: the same free motion with violent spring oscillations (rotors at −50 % of N·q̇).
/// Expected: the energy lost is RK4's numerical damping of the stiff joint modes (the wrist's
/// ≈ 1300 rad/s link mode is at ω·dt ≈ 1.3 with the 1 ms step), so it shrinks fast with the step.
#[test]
fn energy_loss_of_violent_joint_oscillations_is_integration_error_that_shrinks_with_the_step() {
    let (_, _, de_1ms, _) = free_motion_energy_drift(1_000_000, -1.5, 3);
    let (_, _, de_quarter, _) = free_motion_energy_drift(250_000, -1.5, 3);
    eprintln!(
        "violent oscillations, 3 s: energy drift {de_1ms:.1e} at 1 ms, {de_quarter:.1e} at 0.25 ms"
    );
    assert!(de_quarter < de_1ms / 10.0, "{de_1ms:e} vs {de_quarter:e}");
}

/// Setup: the realistic scenario's camera mount errors (0.05° and 2 mm per axis, 1σ) against the
/// default scenario (exact mounts), same seed. Expected: the base, EE and every other truth
/// output identical; each true camera pose is the nominal one composed with the drawn mount
/// error exactly (`camera_mount_errors`), the errors of plausible size (under 4σ) and different
/// per camera; with zero σ the errors are the identity.
#[test]
fn camera_mount_errors_move_only_the_true_cameras() {
    let s = scenario();
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/realistic.toml");
    let r = smsnav_config::Scenario::load(&path).unwrap();
    assert_eq!(camera_mount_errors(&s), [Isometry3::identity(); 2]);
    let errors = camera_mount_errors(&r);
    assert_ne!(errors[0], errors[1]);
    for e in &errors {
        let (deg, mm) = (
            e.rotation.angle().to_degrees(),
            e.translation.vector.norm() * 1e3,
        );
        assert!(deg > 1e-4 && deg < 4.0 * 0.05 * 3f64.sqrt(), "{deg}°");
        assert!(mm > 1e-3 && mm < 4.0 * 2.0 * 3f64.sqrt(), "{mm} mm");
    }
    let out = |s: &smsnav_config::Scenario| {
        let mut f = Flown::new(s, Options::default());
        for _ in 0..50 {
            f.advance();
        }
        f.p.output()
    };
    let (a, b) = (out(&s), out(&r));
    assert_eq!((a.base, a.ee), (b.base, b.ee));
    for (c, ((ca, cb), e)) in a.cameras.iter().zip(&b.cameras).zip(&errors).enumerate() {
        let want = ca * e;
        assert!(
            (want.translation.vector - cb.translation.vector).norm() < 1e-12
                && want.rotation.angle_to(&cb.rotation) < 1e-12,
            "camera {c}"
        );
        assert!((ca.translation.vector - cb.translation.vector).norm() > 1e-6);
    }
}

/// Setup: the default scenario flown 20 s; the onboard ephemeris (`gnc::Ephemeris`) propagated
/// beside it. Expected: its target position and velocity equal the plant's integrated target
/// orbit bit for bit at every sample (the open-loop commands depend on it: this is what makes
/// them bit-identical to those the plant once computed from its own state).
#[test]
fn the_onboard_ephemeris_is_the_truth_s_target_orbit_to_the_bit() {
    let s = scenario();
    let mut f = Flown::new(&s, Options::default());
    let mut e = smsnav_gnc::Ephemeris::new(&s);
    let k = 13 + 4 * s.n_joints;
    for _ in 0..2000 {
        let o = f.advance();
        e.advance_to(o.t_ns);
        let x = f.p.state();
        assert_eq!(
            e.r(),
            Vector3::new(x[k], x[k + 1], x[k + 2]),
            "at {} ns",
            o.t_ns
        );
        assert_eq!(e.v(), Vector3::new(x[k + 3], x[k + 4], x[k + 5]));
    }
}

/// Largest differences of a flown run at `step_ns` from the same run at a quarter of it, over
/// `seconds`: base position (m), EE position (m), link angles (rad), and the RMS of the EE's
/// angular rate after the first second (rad/s).
fn integration_error(step_ns: u64, seconds: u64) -> [f64; 4] {
    let run = |h: u64| {
        let mut s = scenario();
        s.integration_step_ns = h;
        let mut f = Flown::new(&s, Options::default());
        (0..seconds * 100).map(|_| f.advance()).collect::<Vec<_>>()
    };
    let (coarse, fine) = (run(step_ns), run(step_ns / 4));
    let mut e = [0.0f64; 4];
    let mut n = 0.0;
    for (k, (a, b)) in coarse.iter().zip(&fine).enumerate() {
        e[0] = e[0].max((a.base.r_lvlh - b.base.r_lvlh).norm());
        e[1] = e[1].max((a.ee.r_lvlh - b.ee.r_lvlh).norm());
        for (qa, qb) in a.q_link.iter().zip(&b.q_link) {
            e[2] = e[2].max((qa - qb).abs());
        }
        // the rate after the drives' start-up transient (their loops meet the first command's
        // deflection at t = 0 and ring for ≈ 0.1 s, before the filter's first update)
        if k >= 100 {
            e[3] += (a.ee.omega_body - b.ee.omega_body).norm_squared();
            n += 1.0;
        }
    }
    e[3] = (e[3] / n).sqrt();
    e
}

/// The truth's integration budget: what the plant's RK4 step may cost, far below what the
/// sensors resolve and the filter estimates (default run, last 200 s: base 13 mm, EE 5.9 mm, EE
/// rate 2.7e-5 rad/s RMS; an encoder count is 9.6e-7 rad at the link, a pixel ≈ 1e-2 m at 15 m).
const BUDGET: [f64; 4] = [1e-9, 2e-8, 3e-7, 3e-7];

/// Setup: the default run's first 150 s (the start-up transient and the reference's fast stretch
/// at 139 s, where the wrist mode is excited most) flown at the scenario's step and at a quarter
/// of it; then the first 60 s at the next coarser step that divides the truth period (5 ms).
/// Expected: at the scenario's step every difference is inside the budget (measured at 2.5 ms:
/// 1.4e-11 m, 5.9e-9 m, 1.6e-7 rad — all three in the start-up transient, whose EE rate error
/// peaks at 5.6e-5 rad/s at 20 ms, 2.3e-5 at the 2 ms step — and 1.7e-7 rad/s); at 5 ms the EE's
/// rate is not (7.3e-7 rad/s over 60 s; by 600 s the run diverges).
#[test]
fn the_plant_s_step_keeps_its_integration_error_inside_the_truth_s_budget() {
    let s = scenario();
    let e = integration_error(s.integration_step_ns, 150);
    eprintln!(
        "{} ms step vs a quarter of it, 150 s: base {:.1e} m, EE {:.1e} m, joints {:.1e} rad, EE rate RMS {:.1e} rad/s",
        s.integration_step_ns as f64 * 1e-6,
        e[0],
        e[1],
        e[2],
        e[3]
    );
    for (k, (v, b)) in e.iter().zip(BUDGET).enumerate() {
        assert!(v < &b, "error {k}: {v:e} over the budget {b:e}");
    }
    let coarse = integration_error(5_000_000, 60);
    eprintln!("5 ms step: EE rate RMS {:.1e} rad/s", coarse[3]);
    assert!(coarse[3] > BUDGET[3], "{coarse:?}");
}
