//! Fully relative motion of a point near the target, in the target's LVLH frame
//! (Franzini & Innocenti 2020, eq. for ρ̈; domain-notes §3):
//!
//! `ρ̈ = −2ω×ρ̇ − ω̇×ρ − ω×(ω×ρ) + C_LI [g(r + C_IL ρ) − g(r)] + f`
//!
//! with ρ, ρ̇ the position and velocity relative to the target CoM and LVLH (LVLH components), r
//! the target's inertial position, g the full gravity field (Kepler + J2), f any specific force
//! on the point (control, LVLH components). The gravity difference is cancellation-free
//! ([`Gravity::differential`]), so nothing ever subtracts two 7000-km positions.

use crate::gravity::Gravity;
use crate::lvlh::LvlhFrame;
use nalgebra::{SVector, Vector3};

/// Relative acceleration of a point (m/s², LVLH components).
pub fn relative_accel(
    frame: &LvlhFrame,
    gravity: &Gravity,
    r_target_inertial_m: &Vector3<f64>,
    rho_lvlh_m: &Vector3<f64>,
    rho_dot_lvlh_m_s: &Vector3<f64>,
    specific_force_lvlh_m_s2: &Vector3<f64>,
) -> Vector3<f64> {
    let w = &frame.omega_lvlh;
    let wd = &frame.omega_dot_lvlh;
    let delta_inertial = frame.inertial_from_lvlh * rho_lvlh_m;
    let dg = frame.inertial_from_lvlh.inverse()
        * gravity.differential(r_target_inertial_m, &delta_inertial);
    -w.cross(rho_dot_lvlh_m_s) * 2.0 - wd.cross(rho_lvlh_m) - w.cross(&w.cross(rho_lvlh_m))
        + dg
        + specific_force_lvlh_m_s2
}

/// The differential gravity force (N) and gravity-gradient torque (N·m) on a rigid body of mass
/// `mass_kg` whose CoM is at `rho_cm_lvlh_m` from the target, with inertia about its CoM
/// `inertia_lvlh_kgm2` (LVLH axes). Both in LVLH components. This is the per-link wrench of the
/// truth model; the fictitious forces of the rotating frame are not included.
pub fn gravity_wrench(
    frame: &LvlhFrame,
    gravity: &Gravity,
    r_target_inertial_m: &Vector3<f64>,
    rho_cm_lvlh_m: &Vector3<f64>,
    mass_kg: f64,
    inertia_lvlh_kgm2: &nalgebra::Matrix3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let c = &frame.inertial_from_lvlh;
    let delta = c * rho_cm_lvlh_m;
    let force = c.inverse() * gravity.differential(r_target_inertial_m, &delta) * mass_kg;
    // R = r + δ in LVLH components: the target's position in LVLH is −|r| k̂ = (0, 0, −|r|)
    let r_cm_lvlh = Vector3::new(0.0, 0.0, -r_target_inertial_m.norm()) + rho_cm_lvlh_m;
    let torque = gravity.gravity_gradient_torque(&r_cm_lvlh, inertia_lvlh_kgm2);
    (force, torque)
}

/// State of the target orbit and one relative point, integrated together so that every
/// integrator stage sees a consistent frame: `[r_t, v_t (inertial); ρ, ρ̇ (LVLH)]`.
pub type TargetAndPoint = SVector<f64, 12>;

/// Time derivative of [`TargetAndPoint`] under `gravity` (no control).
pub fn target_and_point_derivative(gravity: &Gravity, x: &TargetAndPoint) -> TargetAndPoint {
    let r: Vector3<f64> = x.fixed_rows::<3>(0).into();
    let v: Vector3<f64> = x.fixed_rows::<3>(3).into();
    let rho: Vector3<f64> = x.fixed_rows::<3>(6).into();
    let rho_dot: Vector3<f64> = x.fixed_rows::<3>(9).into();
    let a = gravity.accel(&r);
    let frame = LvlhFrame::new(&r, &v, &a, &gravity.jerk(&r, &v))
        .expect("target orbit is non-degenerate (checked when the scenario was validated)");
    let rho_ddot = relative_accel(&frame, gravity, &r, &rho, &rho_dot, &Vector3::zeros());
    let mut d = TargetAndPoint::zeros();
    d.fixed_rows_mut::<3>(0).copy_from(&v);
    d.fixed_rows_mut::<3>(3).copy_from(&a);
    d.fixed_rows_mut::<3>(6).copy_from(&rho_dot);
    d.fixed_rows_mut::<3>(9).copy_from(&rho_ddot);
    d
}

/// One classical Runge–Kutta 4 step of `x' = f(x)`.
pub fn rk4_step<const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    x: &SVector<f64, N>,
    dt: f64,
) -> SVector<f64, N> {
    x + rk4_increment(f, x, dt)
}

/// The increment `Δx` of one RK4 step, for callers that accumulate it with compensated
/// summation.
pub fn rk4_increment<const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    x: &SVector<f64, N>,
    dt: f64,
) -> SVector<f64, N> {
    let k1 = f(x);
    let k2 = f(&(x + k1 * (dt / 2.0)));
    let k3 = f(&(x + k2 * (dt / 2.0)));
    let k4 = f(&(x + k3 * dt));
    (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}
