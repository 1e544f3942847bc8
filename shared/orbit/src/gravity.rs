//! Earth gravity (point mass + optional J2) in Earth-centred inertial axes, its time derivative
//! along a trajectory, the cancellation-free differential gravity and the gravity-gradient
//! wrench on a rigid body.

use nalgebra::{Matrix3, Vector3};

/// Gravity field parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity {
    /// Gravitational parameter, m³/s².
    pub mu_m3_s2: f64,
    /// Equatorial radius, m.
    pub radius_m: f64,
    /// J2 coefficient; 0 gives the Kepler field.
    pub j2: f64,
}

impl Gravity {
    /// Point-mass field.
    pub fn kepler(mu_m3_s2: f64) -> Gravity {
        Gravity {
            mu_m3_s2,
            radius_m: 0.0,
            j2: 0.0,
        }
    }

    /// Acceleration at inertial position `r`, m/s².
    pub fn accel(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let r2 = r.norm_squared();
        let rn = r2.sqrt();
        let kepler = -r * (self.mu_m3_s2 / (r2 * rn));
        kepler + self.accel_j2(r)
    }

    /// J2 part of the acceleration (domain-notes §3):
    /// `a_J2 = −(3/2) J2 μ R² / r⁵ · [x(1 − 5z²/r²), y(1 − 5z²/r²), z(3 − 5z²/r²)]`.
    pub fn accel_j2(&self, r: &Vector3<f64>) -> Vector3<f64> {
        if self.j2 == 0.0 {
            return Vector3::zeros();
        }
        let r2 = r.norm_squared();
        let k =
            -1.5 * self.j2 * self.mu_m3_s2 * self.radius_m * self.radius_m / (r2 * r2 * r2.sqrt());
        let w = 5.0 * r.z * r.z / r2;
        Vector3::new(r.x * (1.0 - w), r.y * (1.0 - w), r.z * (3.0 - w)) * k
    }

    /// Time derivative of the gravity acceleration along a trajectory through `r` with velocity
    /// `v` (the jerk `j = (∂a/∂r)·v`), m/s³.
    pub fn jerk(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let r2 = r.norm_squared();
        let rn = r2.sqrt();
        let rdot = r.dot(v) / rn;
        // d/dt(−μ r / r³) = −μ (v / r³ − 3 r ṙ / r⁴)
        let mut j = -(v / (r2 * rn) - r * (3.0 * rdot / (r2 * r2))) * self.mu_m3_s2;
        if self.j2 != 0.0 {
            let k = -1.5 * self.j2 * self.mu_m3_s2 * self.radius_m * self.radius_m;
            let r5 = r2 * r2 * rn;
            let w = 5.0 * r.z * r.z / r2;
            // ẇ = 10 z ż / r² − 10 z² ṙ / r³
            let wdot = 10.0 * r.z * v.z / r2 - 10.0 * r.z * r.z * rdot / (r2 * rn);
            let f = Vector3::new(r.x * (1.0 - w), r.y * (1.0 - w), r.z * (3.0 - w));
            let fdot = Vector3::new(
                v.x * (1.0 - w) - r.x * wdot,
                v.y * (1.0 - w) - r.y * wdot,
                v.z * (3.0 - w) - r.z * wdot,
            );
            // d/dt(k f / r⁵) = k (ḟ / r⁵ − 5 f ṙ / r⁶)
            j += (fdot / r5 - f * (5.0 * rdot / (r5 * rn))) * k;
        }
        j
    }

    /// `g(r + δ) − g(r)` without catastrophic cancellation, m/s².
    ///
    /// Kepler part (Battin, *An Introduction to the Mathematics and Methods of Astrodynamics*,
    /// §8.4): with `q = δ·(2r + δ)/|r|²` (so `|r+δ|²/|r|² = 1 + q`, computed without
    /// subtracting large numbers) and `f(q) = (1+q)^{3/2} − 1 = q(3 + 3q + q²)/(1 + (1+q)^{3/2})`,
    /// `g(r+δ) − g(r) = −μ/|r+δ|³ · (δ − f(q) r)`.
    ///
    /// J2 part: the plain difference. At |δ| = 20 m, |r| = 6.9e6 m it keeps ≈ 10 of its 16
    /// digits, and the term itself is ≈ 3e-8 m/s², so the absolute error is ≈ 1e-18 m/s²: far
    /// below anything the simulation can see, and the test against double-double arithmetic
    /// bounds it.
    pub fn differential(&self, r: &Vector3<f64>, delta: &Vector3<f64>) -> Vector3<f64> {
        let r2 = r.norm_squared();
        let q = delta.dot(&(r * 2.0 + delta)) / r2;
        let s = (1.0 + q).sqrt() * (1.0 + q); // (1+q)^{3/2}
        let fq = q * (3.0 + 3.0 * q + q * q) / (1.0 + s);
        let rd = r + delta;
        let rd3 = {
            let n2 = rd.norm_squared();
            n2 * n2.sqrt()
        };
        let kepler = -(delta - r * fq) * (self.mu_m3_s2 / rd3);
        if self.j2 == 0.0 {
            kepler
        } else {
            kepler + (self.accel_j2(&rd) - self.accel_j2(r))
        }
    }

    /// Gravity-gradient wrench about the CoM of a rigid body (point-mass field):
    /// `τ = 3μ/|R|⁵ · R × (I R)`, with `R` the body CoM's Earth-centred position and `I` its
    /// inertia about the CoM, both in the same (inertial) axes (Hughes, *Spacecraft Attitude
    /// Dynamics*, §8.2). N·m per the inertia's kg·m².
    pub fn gravity_gradient_torque(
        &self,
        r_cm: &Vector3<f64>,
        inertia: &Matrix3<f64>,
    ) -> Vector3<f64> {
        let r2 = r_cm.norm_squared();
        let r5 = r2 * r2 * r2.sqrt();
        r_cm.cross(&(inertia * r_cm)) * (3.0 * self.mu_m3_s2 / r5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn earth() -> Gravity {
        Gravity {
            mu_m3_s2: 3.986004418e14,
            radius_m: 6378137.0,
            j2: 1.08262668e-3,
        }
    }

    #[test]
    fn jerk_matches_finite_difference_along_the_trajectory() {
        let g = earth();
        let r = Vector3::new(4.1e6, -3.9e6, 4.2e6);
        let v = Vector3::new(4.5e3, 5.1e3, 0.6e3);
        let h = 1e-2;
        let fd = (g.accel(&(r + v * h)) - g.accel(&(r - v * h))) / (2.0 * h);
        assert_relative_eq!(g.jerk(&r, &v), fd, max_relative = 1e-7);
        let gk = Gravity::kepler(g.mu_m3_s2);
        let fd = (gk.accel(&(r + v * h)) - gk.accel(&(r - v * h))) / (2.0 * h);
        assert_relative_eq!(gk.jerk(&r, &v), fd, max_relative = 1e-7);
    }

    #[test]
    fn j2_pulls_towards_the_equator_and_is_small() {
        let g = earth();
        let r = Vector3::new(5.0e6, 0.0, 4.0e6); // northern hemisphere
        let aj = g.accel_j2(&r);
        assert!(
            aj.z < 0.0,
            "J2 pushes a northern point towards the equatorial plane"
        );
        assert!(aj.norm() / g.accel(&r).norm() < 2e-3);
        // on the equator J2 strengthens radial gravity
        let re = Vector3::new(6.9e6, 0.0, 0.0);
        assert!(g.accel_j2(&re).x < 0.0 && g.accel_j2(&re).z == 0.0);
    }

    #[test]
    fn gravity_gradient_torque_vanishes_for_a_sphere_and_about_the_radial_axis() {
        let g = earth();
        let r = Vector3::new(0.0, 0.0, 6.9e6);
        assert_eq!(
            g.gravity_gradient_torque(&r, &(Matrix3::identity() * 10.0)),
            Vector3::zeros()
        );
        let i = Matrix3::from_diagonal(&Vector3::new(10.0, 20.0, 30.0));
        assert_relative_eq!(
            g.gravity_gradient_torque(&r, &i).norm(),
            0.0,
            epsilon = 1e-30
        );
    }
}
