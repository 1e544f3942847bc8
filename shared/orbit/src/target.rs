//! The target's attitude: axis-stabilized spin at a constant rate about LVLH Z, with the body axes
//! tilted by a fixed rotation so that the spin axis is no principal axis (paper, "Methodology").
//!
//! `q_lvlh_from_target(t) = Rz(θ0 + Ω t) · q_tilt`, `q_tilt = Rz(yaw) Ry(pitch) Rx(roll)` from the
//! scenario's `tilt_deg`. The target CoM (box centre) is the LVLH origin.

use nalgebra::{UnitQuaternion, Vector3};

/// Spinning target.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetAttitude {
    spin_rate_rad_s: f64,
    initial_angle_rad: f64,
    q_spin_from_body: UnitQuaternion<f64>,
    markers_body_m: Vec<(u32, Vector3<f64>)>,
}

impl TargetAttitude {
    /// From the scenario's target section.
    pub fn from_config(t: &smsnav_config::Target) -> TargetAttitude {
        let [r, p, y] = t.tilt_deg.map(f64::to_radians);
        TargetAttitude {
            spin_rate_rad_s: t.spin_rate_deg_s.to_radians(),
            initial_angle_rad: t.initial_spin_angle_deg.to_radians(),
            q_spin_from_body: UnitQuaternion::from_euler_angles(r, p, y),
            markers_body_m: t
                .markers
                .iter()
                .map(|m| (m.id, Vector3::from(m.position_body_m)))
                .collect(),
        }
    }

    /// Attitude `q_lvlh_from_target` at `t_s` seconds.
    pub fn q_lvlh_from_target(&self, t_s: f64) -> UnitQuaternion<f64> {
        let angle = self.initial_angle_rad + self.spin_rate_rad_s * t_s;
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle) * self.q_spin_from_body
    }

    /// Angular velocity relative to LVLH, target body axes, rad/s (constant in LVLH: Ω ẑ).
    pub fn omega_body_rad_s(&self, t_s: f64) -> Vector3<f64> {
        self.q_lvlh_from_target(t_s).inverse() * Vector3::new(0.0, 0.0, self.spin_rate_rad_s)
    }

    /// Markers `(id, position in LVLH, m)` at `t_s`.
    pub fn markers_lvlh(&self, t_s: f64) -> impl Iterator<Item = (u32, Vector3<f64>)> + '_ {
        let q = self.q_lvlh_from_target(t_s);
        self.markers_body_m.iter().map(move |(id, p)| (*id, q * p))
    }
}
