//! Physics tests of the orbital environment.

use super::*;
use crate::relative::{TargetAndPoint, rk4_step, target_and_point_derivative};
use approx::assert_relative_eq;
use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

const MU: f64 = 3.986004418e14;
const RE: f64 = 6378137.0;
const J2: f64 = 1.08262668e-3;

fn leo(i_deg: f64) -> (Vector3<f64>, Vector3<f64>) {
    Elements {
        a_m: 6878137.0,
        e: 0.001,
        i_rad: i_deg.to_radians(),
        raan_rad: 0.3,
        argp_rad: 0.5,
        nu_rad: 0.1,
    }
    .to_state(MU)
}

fn inertial_derivative(g: &Gravity, s: &SVector<f64, 6>) -> SVector<f64, 6> {
    let r: Vector3<f64> = s.fixed_rows::<3>(0).into();
    let v: Vector3<f64> = s.fixed_rows::<3>(3).into();
    let a = g.accel(&r);
    SVector::<f64, 6>::from_iterator(v.iter().chain(a.iter()).copied())
}

fn inertial_step(g: &Gravity, x: &SVector<f64, 6>, dt: f64) -> SVector<f64, 6> {
    rk4_step(|s| inertial_derivative(g, s), x, dt)
}

/// Propagates one point both ways for `duration_s` and returns the largest position and velocity
/// differences seen (m, m/s).
fn relative_vs_inertial(
    g: &Gravity,
    rho0: Vector3<f64>,
    rho_dot0: Vector3<f64>,
    duration_s: f64,
) -> (f64, f64) {
    let (r, v) = leo(51.6);
    let frame = LvlhFrame::from_gravity(g, &r, &v).unwrap();
    let c = frame.inertial_from_lvlh;
    // inertial initial state of the point: r + Cρ, v + C(ρ̇ + ω×ρ)
    let rc = r + c * rho0;
    let vc = v + c * (rho_dot0 + frame.omega_lvlh.cross(&rho0));
    // Two independent inertial propagations (compensated, see `propagate`), differenced afterwards.
    let mut target = TargetOrbit::new(*g, r, v);
    let mut chaser = TargetOrbit::new(*g, rc, vc);
    let mut rel = TargetAndPoint::from_iterator(
        r.iter()
            .chain(v.iter())
            .chain(rho0.iter())
            .chain(rho_dot0.iter())
            .copied(),
    );
    let dt = 1.0;
    let (mut worst_p, mut worst_v) = (0.0f64, 0.0f64);
    for _ in 0..(duration_s / dt) as usize {
        target.step(dt);
        chaser.step(dt);
        rel = rk4_step(|x| target_and_point_derivative(g, x), &rel, dt);
        let (rt, vt, rch, vch) = (target.r(), target.v(), chaser.r(), chaser.v());
        let f = target.frame().unwrap();
        let cinv = f.inertial_from_lvlh.inverse();
        let rho_diff = cinv * (rch - rt);
        let rho_dot_diff = cinv * (vch - vt) - f.omega_lvlh.cross(&rho_diff);
        let rho: Vector3<f64> = rel.fixed_rows::<3>(6).into();
        let rho_dot: Vector3<f64> = rel.fixed_rows::<3>(9).into();
        worst_p = worst_p.max((rho - rho_diff).norm());
        worst_v = worst_v.max((rho_dot - rho_dot_diff).norm());
    }
    (worst_p, worst_v)
}

#[test]
fn val_relative_equations_match_differenced_inertial_propagation_kepler_and_j2() {
    let period = 2.0 * std::f64::consts::PI * (6878137.0f64.powi(3) / MU).sqrt();
    for g in [
        Gravity::kepler(MU),
        Gravity {
            mu_m3_s2: MU,
            radius_m: RE,
            j2: J2,
        },
    ] {
        for (rho, rho_dot) in [
            (
                Vector3::new(-19.0, 3.0, 5.0),
                Vector3::new(0.01, -0.002, 0.003),
            ),
            (
                Vector3::new(8.0, -6.0, 3.0),
                Vector3::new(-0.005, 0.004, 0.0),
            ),
        ] {
            let (dp, dv) = relative_vs_inertial(&g, rho, rho_dot, period);
            eprintln!(
                "J2 = {:e}, |ρ| = {:.1} m: max |Δρ| = {dp:.2e} m, max |Δρ̇| = {dv:.2e} m/s over one orbit",
                g.j2,
                rho.norm()
            );
            // measured: ≤ 1.6e-8 m and ≤ 7e-12 m/s (ARCHITECTURE "Orbital environment")
            assert!(dp <= 5e-8, "position disagreement {dp:e} m");
            assert!(dv <= 2e-11, "velocity disagreement {dv:e} m/s");
        }
    }
}

#[test]
fn dropping_the_perturbation_driven_omega_z_would_be_visible() {
    // The J2-driven ω_z matters (domain-notes: 1.9 cm at 10 m). Check it is really in the frame.
    let g = Gravity {
        mu_m3_s2: MU,
        radius_m: RE,
        j2: J2,
    };
    let (r, v) = leo(51.6);
    let f = LvlhFrame::from_gravity(&g, &r, &v).unwrap();
    assert!(f.omega_lvlh.z.abs() > 1e-8, "ω_z = {:e}", f.omega_lvlh.z);
    let fk = LvlhFrame::from_gravity(&Gravity::kepler(MU), &r, &v).unwrap();
    assert!(
        fk.omega_lvlh.z.abs() < 1e-18,
        "Kepler: ω_z is roundoff only, {:e}",
        fk.omega_lvlh.z
    );
}

#[test]
fn val_circular_small_separation_limit_is_clohessy_wiltshire() {
    // Circular Kepler orbit, 10 m separation, quarter orbit. CW in Hill axes (x radial out,
    // y along-track, z normal), mapped to LVLH: x_H = −z, y_H = x, z_H = −y.
    let g = Gravity::kepler(MU);
    let a = 6878137.0;
    let (r, v) = Elements {
        a_m: a,
        e: 0.0,
        i_rad: 0.9,
        raan_rad: 0.2,
        argp_rad: 0.0,
        nu_rad: 0.0,
    }
    .to_state(MU);
    let n = (MU / (a * a * a)).sqrt();
    let rho0 = Vector3::new(6.0, -3.0, 7.0);
    let rho_dot0 = Vector3::new(0.004, 0.002, -0.003);
    let mut x = TargetAndPoint::from_iterator(
        r.iter()
            .chain(v.iter())
            .chain(rho0.iter())
            .chain(rho_dot0.iter())
            .copied(),
    );
    let (h0, hd0) = (
        Vector3::new(-rho0.z, rho0.x, -rho0.y),
        Vector3::new(-rho_dot0.z, rho_dot0.x, -rho_dot0.y),
    );
    let dt = 1.0;
    let steps = (0.25 * 2.0 * std::f64::consts::PI / n / dt) as usize;
    let mut worst = 0.0f64;
    for k in 1..=steps {
        x = rk4_step(|s| target_and_point_derivative(&g, s), &x, dt);
        let t = k as f64 * dt;
        let (s, c) = (n * t).sin_cos();
        let hx = (4.0 - 3.0 * c) * h0.x + s / n * hd0.x + 2.0 / n * (1.0 - c) * hd0.y;
        let hy = 6.0 * (s - n * t) * h0.x + h0.y - 2.0 / n * (1.0 - c) * hd0.x
            + (4.0 * s - 3.0 * n * t) / n * hd0.y;
        let hz = c * h0.z + s / n * hd0.z;
        let cw_lvlh = Vector3::new(hy, -hz, -hx);
        let rho: Vector3<f64> = x.fixed_rows::<3>(6).into();
        worst = worst.max((rho - cw_lvlh).norm());
    }
    eprintln!("max |ρ − ρ_CW| = {worst:.2e} m over a quarter orbit at ≈10 m");
    // nonlinear terms are O(ρ²/r) ≈ 1e-5 m: CW agrees to that order, and no better
    assert!(worst < 1e-4, "{worst:e}");
}

/// Minimal double-double arithmetic (Dekker / Knuth two-sum, FMA two-product): ≈ 32 digits.
#[derive(Clone, Copy, Debug)]
struct Dd(f64, f64);

impl Dd {
    fn from(x: f64) -> Dd {
        Dd(x, 0.0)
    }
    fn two_sum(a: f64, b: f64) -> Dd {
        let s = a + b;
        let bb = s - a;
        Dd(s, (a - (s - bb)) + (b - bb))
    }
    fn add(self, o: Dd) -> Dd {
        let s = Dd::two_sum(self.0, o.0);
        let e = s.1 + self.1 + o.1;
        Dd::two_sum(s.0, e)
    }
    fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    fn mul(self, o: Dd) -> Dd {
        let p = self.0 * o.0;
        let e = self.0.mul_add(o.0, -p) + (self.0 * o.1 + self.1 * o.0);
        Dd::two_sum(p, e)
    }
    fn div(self, o: Dd) -> Dd {
        let q1 = self.0 / o.0;
        let r = self.add(o.mul(Dd::from(q1)).neg());
        let q2 = r.0 / o.0;
        let r = r.add(o.mul(Dd::from(q2)).neg());
        let q3 = r.0 / o.0;
        Dd::two_sum(q1, q2).add(Dd::from(q3))
    }
    fn sqrt(self) -> Dd {
        let x = Dd::from(self.0.sqrt());
        // one Newton step doubles the digits
        x.add(self.add(x.mul(x).neg()).div(x.mul(Dd::from(2.0))))
    }
}

/// Naive Kepler g(r+δ) − g(r) evaluated in double-double.
fn kepler_diff_dd(r: &Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
    let g = |p: [Dd; 3]| -> [Dd; 3] {
        let n2 = p[0].mul(p[0]).add(p[1].mul(p[1])).add(p[2].mul(p[2]));
        let n3 = n2.mul(n2.sqrt());
        let k = Dd::from(-MU).div(n3);
        [p[0].mul(k), p[1].mul(k), p[2].mul(k)]
    };
    let rd = [0, 1, 2].map(|i| Dd::from(r[i]).add(Dd::from(d[i])));
    let a = g(rd);
    let b = g([0, 1, 2].map(|i| Dd::from(r[i])));
    Vector3::from_fn(|i, _| a[i].add(b[i].neg()).0)
}

/// a_J2(r+δ) − a_J2(r) evaluated in double-double.
fn j2_diff_dd(r: &Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
    let a = |p: [Dd; 3]| -> [Dd; 3] {
        let r2 = p[0].mul(p[0]).add(p[1].mul(p[1])).add(p[2].mul(p[2]));
        let r5 = r2.mul(r2).mul(r2.sqrt());
        let k = Dd::from(-1.5 * J2 * MU)
            .mul(Dd::from(RE).mul(Dd::from(RE)))
            .div(r5);
        let w = Dd::from(5.0).mul(p[2].mul(p[2])).div(r2);
        let one_w = Dd::from(1.0).add(w.neg());
        let three_w = Dd::from(3.0).add(w.neg());
        [
            p[0].mul(one_w).mul(k),
            p[1].mul(one_w).mul(k),
            p[2].mul(three_w).mul(k),
        ]
    };
    let x = a([0, 1, 2].map(|i| Dd::from(r[i]).add(Dd::from(d[i]))));
    let y = a([0, 1, 2].map(|i| Dd::from(r[i])));
    Vector3::from_fn(|i, _| x[i].add(y[i].neg()).0)
}

#[test]
fn cancellation_free_differential_gravity_matches_double_double_reference() {
    let g = Gravity::kepler(MU);
    let (r, _) = leo(51.6);
    let (mut worst_ours, mut worst_naive) = (0.0f64, 0.0f64);
    for d in [
        Vector3::new(10.0, -3.0, 2.0),
        Vector3::new(-19.0, 3.0, 5.0),
        Vector3::new(0.01, 0.02, -0.03),
        Vector3::new(1e-4, 0.0, 0.0),
    ] {
        let reference = kepler_diff_dd(&r, &d);
        let ours = g.differential(&r, &d);
        let naive = g.accel(&(r + d)) - g.accel(&r);
        let rel = |x: Vector3<f64>| (x - reference).norm() / reference.norm();
        worst_ours = worst_ours.max(rel(ours));
        worst_naive = worst_naive.max(rel(naive));
    }
    eprintln!(
        "relative error vs double-double: cancellation-free {worst_ours:.1e}, naive {worst_naive:.1e}"
    );
    assert!(worst_ours < 1e-14, "{worst_ours:e}");
    // the naive difference really loses digits (more at small separations)
    assert!(
        worst_naive > 1e3 * worst_ours.max(1e-16),
        "naive {worst_naive:e}"
    );
    // The J2 part's plain difference against the same difference in double-double.
    let gj = Gravity {
        mu_m3_s2: MU,
        radius_m: RE,
        j2: J2,
    };
    for d in [Vector3::new(-19.0, 3.0, 5.0), Vector3::new(0.5, -0.2, 0.1)] {
        let j2_diff = gj.differential(&r, &d) - g.differential(&r, &d);
        let reference = j2_diff_dd(&r, &d);
        let err = (j2_diff - reference).norm();
        eprintln!(
            "J2 differential at |δ| = {:.1} m: {:.3e} m/s², abs error {err:.1e} m/s²",
            d.norm(),
            reference.norm()
        );
        assert!(err < 1e-17, "{err:e}");
        assert!(
            reference.norm() > 1e-11,
            "the J2 differential is not negligible"
        );
    }
}

#[test]
fn lvlh_rate_and_acceleration_match_the_finite_differenced_frame() {
    let g = Gravity {
        mu_m3_s2: MU,
        radius_m: RE,
        j2: J2,
    };
    let (r, v) = leo(51.6);
    let x0 = SVector::<f64, 6>::from_iterator(r.iter().chain(v.iter()).copied());
    let h = 0.5;
    let at = |x: &SVector<f64, 6>| {
        let (r, v): (Vector3<f64>, Vector3<f64>) =
            (x.fixed_rows::<3>(0).into(), x.fixed_rows::<3>(3).into());
        LvlhFrame::from_gravity(&g, &r, &v).unwrap()
    };
    let (xp, xm) = (inertial_step(&g, &x0, h), inertial_step(&g, &x0, -h));
    let (f0, fp, fm) = (at(&x0), at(&xp), at(&xm));
    let m = f0.inertial_from_lvlh.matrix();
    assert_relative_eq!(m.transpose() * m, Matrix3::identity(), epsilon = 1e-15);
    // [ω×] = Cᵀ Ċ in LVLH components
    let cdot = (fp.inertial_from_lvlh.matrix() - fm.inertial_from_lvlh.matrix()) / (2.0 * h);
    let w = m.transpose() * cdot;
    let omega_fd = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
    // central differences: truncation ≈ h²ω³/6 ≈ 6e-11 rad/s on ω_y, roundoff ≈ 1e-13
    eprintln!("ω analytic {:?}\nω FD       {:?}", f0.omega_lvlh, omega_fd);
    assert!(
        (omega_fd - f0.omega_lvlh).norm() < 2e-10,
        "{omega_fd:?} vs {:?}",
        f0.omega_lvlh
    );
    assert_relative_eq!(omega_fd.z, f0.omega_lvlh.z, max_relative = 1e-4);
    let omega_dot_fd = (fp.omega_lvlh - fm.omega_lvlh) / (2.0 * h);
    eprintln!(
        "ω̇ analytic {:?}\nω̇ FD       {:?}",
        f0.omega_dot_lvlh, omega_dot_fd
    );
    assert_relative_eq!(omega_dot_fd, f0.omega_dot_lvlh, max_relative = 1e-6);
    assert!(
        f0.omega_dot_lvlh.z.abs() > 0.0 && f0.omega_lvlh.z.abs() > 0.0,
        "J2 drives ω_z"
    );
}

fn default_scenario() -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    smsnav_config::Scenario::load(&path).unwrap()
}

#[test]
fn target_markers_stay_rigid_and_spin_about_lvlh_z() {
    let s = default_scenario();
    let env = Environment::from_scenario(&s);
    let t = &env.target;
    let pairwise = |ts: f64| {
        let m: Vec<Vector3<f64>> = t.markers_lvlh(ts).map(|(_, p)| p).collect();
        let mut d = Vec::new();
        for i in 0..m.len() {
            for j in 0..i {
                d.push((m[i] - m[j]).norm());
            }
        }
        d
    };
    let d0 = pairwise(0.0);
    for ts in [13.0, 250.0, 599.0] {
        for (a, b) in d0.iter().zip(pairwise(ts)) {
            assert_relative_eq!(*a, b, epsilon = 1e-12);
        }
    }
    // the body rate is the spin about LVLH Z; the quaternion's rate agrees with it
    let ts = 42.0;
    let q = t.q_lvlh_from_target(ts);
    let w = t.omega_body_rad_s(ts);
    assert_relative_eq!(
        q * w,
        Vector3::new(0.0, 0.0, 0.75f64.to_radians()),
        epsilon = 1e-15
    );
    let hq = 1e-3;
    let qd = (t.q_lvlh_from_target(ts + hq).into_inner()
        - t.q_lvlh_from_target(ts - hq).into_inner())
        / (2.0 * hq);
    assert_relative_eq!(
        smsnav_geometry::kinematics::body_rate(&q, &qd),
        w,
        epsilon = 1e-9
    );
    // the spin axis is no principal axis and agrees with the config's check
    let z_body = q.inverse() * Vector3::z();
    let expected = smsnav_config::validate::spin_axis_in_body(&s.file.target.tilt_deg);
    assert_relative_eq!(z_body, Vector3::from(expected), epsilon = 1e-12);
    // markers spin: after a quarter turn about Z the first marker has moved
    let quarter = 90.0 / 0.75;
    let m0 = t.markers_lvlh(0.0).next().unwrap().1;
    let m1 = t.markers_lvlh(quarter).next().unwrap().1;
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    assert_relative_eq!(rz * m0, m1, epsilon = 1e-12);
}

#[test]
fn rigid_body_gravity_wrench_equals_the_sum_over_its_point_masses() {
    // A body of 8 point masses at the corners of a box: the exact force and torque about its CoM
    // are sums of per-point differential gravities; the rigid-body formulas must match them to
    // the order neglected (|ρ_i|/|R| relative).
    let g = Gravity::kepler(MU);
    let (r, v) = leo(30.0);
    let frame = LvlhFrame::from_gravity(&g, &r, &v).unwrap();
    let cm = Vector3::new(-12.0, 2.0, 4.0);
    let rot = UnitQuaternion::from_euler_angles(0.3, -0.5, 1.2);
    let (half, m_point) = (Vector3::new(1.0, 0.7, 0.4), 25.0);
    let mut points = Vec::new();
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                points.push(rot * Vector3::new(sx * half.x, sy * half.y, sz * half.z));
            }
        }
    }
    let inertia = points.iter().fold(Matrix3::zeros(), |acc, p| {
        acc + (Matrix3::identity() * p.norm_squared() - p * p.transpose()) * m_point
    });
    let c = frame.inertial_from_lvlh;
    let (mut f_sum, mut t_sum) = (Vector3::zeros(), Vector3::zeros());
    for p in &points {
        let f = c.inverse() * g.differential(&r, &(c * (cm + p))) * m_point;
        f_sum += f;
        t_sum += p.cross(&f);
    }
    let (f, t) = gravity_wrench(&frame, &g, &r, &cm, 8.0 * m_point, &inertia);
    assert_relative_eq!(f, f_sum, max_relative = 1e-6);
    assert_relative_eq!(t, t_sum, max_relative = 1e-5);
    assert!(t.norm() > 1e-8, "a non-spherical body feels a torque: {t}");
}

#[test]
fn sun_direction_is_a_unit_vector_in_lvlh() {
    let s = default_scenario();
    let env = Environment::from_scenario(&s);
    let f =
        LvlhFrame::from_gravity(&env.gravity, &env.r0_inertial_m, &env.v0_inertial_m_s).unwrap();
    assert_relative_eq!(sun_dir_lvlh(&env.sun, &f).norm(), 1.0, epsilon = 1e-15);
    assert!((env.r0_inertial_m.norm() - 6878137.0).abs() < 1e-6);
}
