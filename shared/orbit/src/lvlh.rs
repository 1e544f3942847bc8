//! The target's LVLH frame and its motion (Franzini & Innocenti, J. Astronaut. Sci. 2020;
//! domain-notes §3). Axes (CCSDS / Fehse): `k̂ = −r/|r|` (nadir), `ĵ = −h/|h|` (minus orbit
//! normal), `î = ĵ × k̂` (≈ along-track); see `smsnav_geometry::lvlh`.

use crate::gravity::Gravity;
use nalgebra::{Rotation3, Vector3};
use smsnav_geometry::GeometryError;

/// The LVLH frame at one instant, from the target's inertial state and acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LvlhFrame {
    /// Rotation taking LVLH components to inertial components.
    pub inertial_from_lvlh: Rotation3<f64>,
    /// Angular velocity of LVLH relative to inertial, LVLH components, rad/s:
    /// `ω = [0; −|h|/|r|²; −(|r|/|h|²)(h·a)]`.
    pub omega_lvlh: Vector3<f64>,
    /// Its time derivative (identical in both frames), LVLH components, rad/s²:
    /// `ω̇_y = −(ḣ/|r| + 2ṙω_y)/|r|`, `ω̇_z = (ṙ/|r| − 2ḣ/|h|)ω_z − (|r|/|h|²)(h·j)`.
    pub omega_dot_lvlh: Vector3<f64>,
}

impl LvlhFrame {
    /// Frame of a target at inertial `r`, `v` with total acceleration `a` and jerk `j`.
    pub fn new(
        r: &Vector3<f64>,
        v: &Vector3<f64>,
        a: &Vector3<f64>,
        j: &Vector3<f64>,
    ) -> Result<LvlhFrame, GeometryError> {
        let c = smsnav_geometry::lvlh::inertial_from_lvlh(r, v)?;
        let h_vec = r.cross(v);
        let (rn, hn) = (r.norm(), h_vec.norm());
        let rdot = r.dot(v) / rn;
        let hdot = r.cross(a).dot(&h_vec) / hn;
        let wy = -hn / (rn * rn);
        let wz = -(rn / (hn * hn)) * h_vec.dot(a);
        let wy_dot = -(hdot / rn + 2.0 * rdot * wy) / rn;
        let wz_dot = (rdot / rn - 2.0 * hdot / hn) * wz - (rn / (hn * hn)) * h_vec.dot(j);
        Ok(LvlhFrame {
            inertial_from_lvlh: c,
            omega_lvlh: Vector3::new(0.0, wy, wz),
            omega_dot_lvlh: Vector3::new(0.0, wy_dot, wz_dot),
        })
    }

    /// Frame of a target moving in `gravity` only (its acceleration and jerk from the field).
    pub fn from_gravity(
        gravity: &Gravity,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> Result<LvlhFrame, GeometryError> {
        LvlhFrame::new(r, v, &gravity.accel(r), &gravity.jerk(r, v))
    }
}
