//! Keplerian elements → Earth-centred inertial state.

use nalgebra::{Rotation3, Vector3};

/// Osculating Keplerian elements (angles in rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elements {
    /// Semi-major axis, m.
    pub a_m: f64,
    /// Eccentricity, [0, 1).
    pub e: f64,
    /// Inclination, rad.
    pub i_rad: f64,
    /// Right ascension of the ascending node, rad.
    pub raan_rad: f64,
    /// Argument of perigee, rad.
    pub argp_rad: f64,
    /// True anomaly, rad.
    pub nu_rad: f64,
}

impl Elements {
    /// Position (m) and velocity (m/s) in inertial axes for gravitational parameter `mu`
    /// (Vallado, *Fundamentals of Astrodynamics*, alg. 10 "COE2RV").
    pub fn to_state(&self, mu_m3_s2: f64) -> (Vector3<f64>, Vector3<f64>) {
        let p = self.a_m * (1.0 - self.e * self.e);
        let (s, c) = self.nu_rad.sin_cos();
        let r_pqw = Vector3::new(p * c / (1.0 + self.e * c), p * s / (1.0 + self.e * c), 0.0);
        let k = (mu_m3_s2 / p).sqrt();
        let v_pqw = Vector3::new(-k * s, k * (self.e + c), 0.0);
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), self.raan_rad)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), self.i_rad)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), self.argp_rad);
        (rot * r_pqw, rot * v_pqw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn state_reproduces_energy_momentum_and_inclination() {
        let mu = 3.986004418e14;
        let el = Elements {
            a_m: 7.2e6,
            e: 0.05,
            i_rad: 0.9,
            raan_rad: 0.4,
            argp_rad: 1.1,
            nu_rad: 2.0,
        };
        let (r, v) = el.to_state(mu);
        let energy = v.norm_squared() / 2.0 - mu / r.norm();
        assert_relative_eq!(-mu / (2.0 * energy), el.a_m, max_relative = 1e-12);
        let h = r.cross(&v);
        assert_relative_eq!(
            h.norm(),
            (mu * el.a_m * (1.0 - el.e * el.e)).sqrt(),
            max_relative = 1e-12
        );
        assert_relative_eq!((h.z / h.norm()).acos(), el.i_rad, epsilon = 1e-12);
        let ecc = (v.cross(&h) / mu - r / r.norm()).norm();
        assert_relative_eq!(ecc, el.e, epsilon = 1e-12);
    }
}
