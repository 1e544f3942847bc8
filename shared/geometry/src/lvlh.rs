//! LVLH frame axes (CCSDS / Fehse; Franzini & Innocenti 2020), domain-notes §3:
//!
//! * `k̂ = −r/|r|` — z towards the Earth centre (R-bar, radial inwards);
//! * `ĵ = −h/|h|` — y opposite the orbit normal (−H-bar), `h = r × v`;
//! * `î = ĵ × k̂` — x completes the right-handed triad, ≈ along-track (V-bar) for near-circular orbits.
//!
//! `r`, `v` are the target's inertial position (m) and velocity (m/s). The frame's angular velocity
//! and acceleration belong to the orbit crate.

use crate::GeometryError;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Rotation taking LVLH components to inertial components (columns `î, ĵ, k̂` in inertial axes).
pub fn inertial_from_lvlh(
    r_inertial_m: &Vector3<f64>,
    v_inertial_m_s: &Vector3<f64>,
) -> Result<Rotation3<f64>, GeometryError> {
    let rn = r_inertial_m.norm();
    let h = r_inertial_m.cross(v_inertial_m_s);
    let hn = h.norm();
    if !(rn.is_finite() && rn > 0.0) {
        return Err(GeometryError::DegenerateOrbit(
            "zero or non-finite position",
        ));
    }
    if !(hn.is_finite() && hn > 0.0) {
        return Err(GeometryError::DegenerateOrbit(
            "zero angular momentum (rectilinear motion)",
        ));
    }
    let k = -r_inertial_m / rn;
    let j = -h / hn;
    let i = j.cross(&k);
    Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        i, j, k,
    ])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn circular_orbit_axes_are_along_track_minus_normal_nadir() {
        // equatorial circular orbit: r along X, v along Y → h along +Z
        let r = Vector3::new(6.878e6, 0.0, 0.0);
        let v = Vector3::new(0.0, 7612.0, 0.0);
        let c = inertial_from_lvlh(&r, &v).unwrap();
        assert_relative_eq!(c * Vector3::x(), Vector3::y(), epsilon = 1e-15); // along-track
        assert_relative_eq!(c * Vector3::y(), -Vector3::z(), epsilon = 1e-15); // −normal
        assert_relative_eq!(c * Vector3::z(), -Vector3::x(), epsilon = 1e-15); // nadir
    }

    #[test]
    fn frame_is_orthonormal_and_right_handed_for_an_eccentric_inclined_orbit() {
        let r = Vector3::new(5.1e6, -3.3e6, 2.9e6);
        let v = Vector3::new(2.1e3, 5.9e3, -3.0e3);
        let c = inertial_from_lvlh(&r, &v).unwrap();
        let m = c.matrix();
        assert_relative_eq!(m.transpose() * m, Matrix3::identity(), epsilon = 1e-15);
        assert_relative_eq!(m.determinant(), 1.0, epsilon = 1e-15);
        // velocity has no component along the LVLH y axis (it lies in the orbit plane)
        assert_relative_eq!((c.inverse() * v).y, 0.0, epsilon = 1e-9);
    }

    #[test]
    fn degenerate_states_are_rejected() {
        let z = Vector3::zeros();
        assert!(inertial_from_lvlh(&z, &Vector3::x()).is_err());
        assert!(inertial_from_lvlh(&Vector3::x(), &(Vector3::x() * 3.0)).is_err());
    }
}
