//! Target orbit propagation: inertial state under Kepler or Kepler + J2, classical RK4 with
//! Kahan-compensated accumulation of the state.
//!
//! Why compensated: adding a km-sized increment to a 7000-km position every step rounds by
//! ≈ 1e-9 m, and over one orbit of 1 s steps that grows to ≈ 1e-6 m (measured: halving the step
//! made a plain propagation *worse*). The compensated sum keeps the rounding of each step and
//! feeds it back, so the orbit carries only truncation error.

use crate::gravity::Gravity;
use crate::lvlh::LvlhFrame;
use crate::relative::rk4_increment;
use nalgebra::{SVector, Vector3};
use smsnav_geometry::GeometryError;

/// Inertial state `[r (m); v (m/s)]`.
pub type OrbitState = SVector<f64, 6>;

/// A propagated target orbit.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetOrbit {
    gravity: Gravity,
    x: OrbitState,
    compensation: OrbitState,
    t_s: f64,
}

fn derivative(g: &Gravity, s: &OrbitState) -> OrbitState {
    let r: Vector3<f64> = s.fixed_rows::<3>(0).into();
    let a = g.accel(&r);
    let mut d = OrbitState::zeros();
    d.fixed_rows_mut::<3>(0).copy_from(&s.fixed_rows::<3>(3));
    d.fixed_rows_mut::<3>(3).copy_from(&a);
    d
}

impl TargetOrbit {
    /// Starts at inertial `r0`, `v0` at t = 0.
    pub fn new(gravity: Gravity, r0_m: Vector3<f64>, v0_m_s: Vector3<f64>) -> TargetOrbit {
        let mut x = OrbitState::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&r0_m);
        x.fixed_rows_mut::<3>(3).copy_from(&v0_m_s);
        TargetOrbit {
            gravity,
            x,
            compensation: OrbitState::zeros(),
            t_s: 0.0,
        }
    }

    /// Advances by `dt_s` (one RK4 step).
    pub fn step(&mut self, dt_s: f64) {
        let g = self.gravity;
        let inc = rk4_increment(|s| derivative(&g, s), &self.x, dt_s);
        let y = inc - self.compensation;
        let t = self.x + y;
        self.compensation = (t - self.x) - y;
        self.x = t;
        self.t_s += dt_s;
    }

    /// Time since the start, s (diagnostic; the simulation clock is integer ns elsewhere).
    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    /// Inertial position, m.
    pub fn r(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into()
    }

    /// Inertial velocity, m/s.
    pub fn v(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into()
    }

    /// Acceleration, m/s².
    pub fn a(&self) -> Vector3<f64> {
        self.gravity.accel(&self.r())
    }

    /// Jerk, m/s³.
    pub fn jerk(&self) -> Vector3<f64> {
        self.gravity.jerk(&self.r(), &self.v())
    }

    /// The LVLH frame now.
    pub fn frame(&self) -> Result<LvlhFrame, GeometryError> {
        LvlhFrame::new(&self.r(), &self.v(), &self.a(), &self.jerk())
    }

    /// The gravity field.
    pub fn gravity(&self) -> &Gravity {
        &self.gravity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kepler::Elements;
    use approx::assert_relative_eq;

    #[test]
    fn kepler_orbit_returns_after_one_period_and_conserves_energy() {
        let mu = 3.986004418e14;
        let el = Elements {
            a_m: 6878137.0,
            e: 0.01,
            i_rad: 0.9,
            raan_rad: 0.1,
            argp_rad: 0.2,
            nu_rad: 0.0,
        };
        let (r0, v0) = el.to_state(mu);
        let mut o = TargetOrbit::new(Gravity::kepler(mu), r0, v0);
        let period = 2.0 * std::f64::consts::PI * (el.a_m.powi(3) / mu).sqrt();
        let n = (period / 1.0).floor() as usize;
        let e0 = v0.norm_squared() / 2.0 - mu / r0.norm();
        for _ in 0..n {
            o.step(1.0);
        }
        o.step(period - n as f64);
        let e1 = o.v().norm_squared() / 2.0 - mu / o.r().norm();
        assert_relative_eq!(e1, e0, max_relative = 1e-12);
        assert!(
            (o.r() - r0).norm() < 1e-3,
            "closure {} m",
            (o.r() - r0).norm()
        );
    }
}
