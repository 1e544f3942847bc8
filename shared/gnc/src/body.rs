//! The system's rigid-body state (`geometry::BodyMotion`) to and from its shared-memory form
//! (`msgs::BodyState`): one mapping for the truth's payloads, the estimates and checkpoints.

use nalgebra::Vector3;
pub use smsnav_geometry::BodyMotion;
use smsnav_geometry::{quat_from_xyzw_exact, quat_to_xyzw};
use smsnav_msgs::BodyState;

/// From the shared-memory form, bit for bit (a checkpoint restores exactly the state it saved).
pub fn body_from_msg(b: &BodyState) -> Result<BodyMotion, smsnav_geometry::GeometryError> {
    Ok(BodyMotion {
        q_lvlh_from_body: quat_from_xyzw_exact(b.q_lvlh_from_body_xyzw)?,
        r_lvlh: Vector3::from(b.r_lvlh_m),
        omega_body: Vector3::from(b.omega_body_rad_s),
        v_lvlh: Vector3::from(b.v_lvlh_m_s),
    })
}

/// The shared-memory form.
pub fn body_to_msg(b: &BodyMotion) -> BodyState {
    BodyState {
        r_lvlh_m: b.r_lvlh.into(),
        v_lvlh_m_s: b.v_lvlh.into(),
        q_lvlh_from_body_xyzw: quat_to_xyzw(&b.q_lvlh_from_body),
        omega_body_rad_s: b.omega_body.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn the_shared_memory_form_round_trips_bit_for_bit() {
        let b = BodyMotion {
            r_lvlh: Vector3::new(-15.0, 2.0, 1.0 / 3.0),
            v_lvlh: Vector3::new(1e-3, -2e-17, 5.0),
            q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9),
            omega_body: Vector3::new(1e-5, 0.0, -7e-3),
        };
        assert_eq!(body_from_msg(&body_to_msg(&b)).unwrap(), b);
        let mut bad = body_to_msg(&b);
        bad.q_lvlh_from_body_xyzw[3] = 2.0;
        assert!(body_from_msg(&bad).is_err());
    }
}
