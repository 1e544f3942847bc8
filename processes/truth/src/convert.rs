//! The plant's outputs as shared-memory payloads (field mapping only).

use smsnav_geometry::quat_to_xyzw;
use smsnav_msgs::{BodyState, Commands, Header, MAX_JOINTS, Source, TruthState};
use smsnav_plant::TruthOut;
use smsnav_plant::plant::BodyOut;

fn body(b: &BodyOut) -> BodyState {
    BodyState {
        r_lvlh_m: b.r_lvlh.into(),
        v_lvlh_m_s: b.v_lvlh.into(),
        q_lvlh_from_body_xyzw: quat_to_xyzw(&b.q_lvlh_from_body),
        omega_body_rad_s: b.omega_body.into(),
    }
}

fn joints(values: &[f64]) -> [f64; MAX_JOINTS] {
    let mut a = [0.0; MAX_JOINTS];
    a[..values.len()].copy_from_slice(values);
    a
}

/// The truth sample `seq`.
pub fn truth_state(o: &TruthOut, seq: u64, flags: u32) -> TruthState {
    let mut header = Header::new(Source::Truth, seq, o.t_ns);
    header.flags = flags;
    TruthState {
        header,
        base: body(&o.base),
        ee: body(&o.ee),
        r_cam_lvlh_m: o.cameras.map(|c| c.translation.vector.into()),
        q_lvlh_from_cam_xyzw: o.cameras.map(|c| quat_to_xyzw(&c.rotation)),
        q_lvlh_from_target_xyzw: quat_to_xyzw(&o.q_lvlh_from_target),
        omega_target_body_rad_s: o.omega_target_body.into(),
        sun_dir_lvlh: o.sun_dir_lvlh.into(),
        in_shadow: o.in_shadow as u32,
        n_joints: o.q_link.len() as u32,
        q_link_rad: joints(&o.q_link),
        qd_link_rad_s: joints(&o.qd_link),
        q_motor_rad: joints(&o.q_motor),
        qd_motor_rad_s: joints(&o.qd_motor),
    }
}

/// The commands in force from sample `seq`.
pub fn commands(o: &TruthOut, seq: u64, flags: u32) -> Commands {
    let c = &o.commands;
    let mut header = Header::new(Source::Truth, seq, c.t_ns);
    header.flags = flags;
    Commands {
        header,
        torque_base_body_nm: c.torque_base_body.into(),
        force_base_lvlh_n: c.force_base_lvlh.into(),
        n_joints: c.tau_joint.len() as u32,
        _pad: 0,
        tau_joint_nm: joints(&c.tau_joint),
    }
}
