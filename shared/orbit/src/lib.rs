//! The orbital environment of the target: its orbit (Kepler or Kepler + J2), the LVLH frame and
//! its motion, the fully relative gravity of any point or rigid body near the target
//! (Franzini & Innocenti 2020), the target's spinning attitude and markers, and the Sun.
//!
//! Frames: inertial = Earth-centred inertial axes of the scenario's orbital elements; LVLH as in
//! [`lvlh`]. Chaser quantities are always relative to the target in LVLH: no 7000-km positions
//! are ever differenced.

pub mod gravity;
pub mod kepler;
pub mod lvlh;
pub mod propagate;
pub mod relative;
pub mod sun;
pub mod target;

pub use gravity::Gravity;
pub use kepler::Elements;
pub use lvlh::LvlhFrame;
pub use propagate::TargetOrbit;
pub use relative::{gravity_wrench, relative_accel};
pub use sun::Sun;
pub use target::TargetAttitude;

use nalgebra::Vector3;
use smsnav_config::{GravityModel, Scenario};

/// Everything the environment needs, from a validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// Gravity field of the truth model.
    pub gravity: Gravity,
    /// Target inertial position at t = 0, m.
    pub r0_inertial_m: Vector3<f64>,
    /// Target inertial velocity at t = 0, m/s.
    pub v0_inertial_m_s: Vector3<f64>,
    /// Target attitude and markers.
    pub target: TargetAttitude,
    /// The Sun.
    pub sun: Sun,
}

impl Environment {
    /// Builds the environment of `scenario`.
    pub fn from_scenario(scenario: &Scenario) -> Environment {
        let o = &scenario.file.orbit;
        let gravity = Gravity {
            mu_m3_s2: o.mu_m3_s2,
            radius_m: o.earth_radius_m,
            j2: match o.gravity {
                GravityModel::Kepler => 0.0,
                GravityModel::J2 => o.j2,
            },
        };
        let el = Elements {
            a_m: o.semi_major_axis_m,
            e: o.eccentricity,
            i_rad: o.inclination_deg.to_radians(),
            raan_rad: o.raan_deg.to_radians(),
            argp_rad: o.arg_perigee_deg.to_radians(),
            nu_rad: o.true_anomaly_deg.to_radians(),
        };
        let (r0, v0) = el.to_state(o.mu_m3_s2);
        Environment {
            gravity,
            r0_inertial_m: r0,
            v0_inertial_m_s: v0,
            target: TargetAttitude::from_config(&scenario.file.target),
            sun: Sun::from_config(&scenario.file.sun, o.earth_radius_m),
        }
    }
}

/// Unit vector towards the Sun in LVLH components.
pub fn sun_dir_lvlh(sun: &Sun, frame: &LvlhFrame) -> Vector3<f64> {
    frame.inertial_from_lvlh.inverse() * sun.dir_inertial
}

#[cfg(test)]
mod tests;
