//! The grasp: a handle on one face of the spinning target, its pose in LVLH (tracked in the
//! target's rotating frame), the capture condition and its monitor.
//!
//! The grasp frame is where the tool frame must be: origin at the handle's grasp point, +z the
//! approach axis (into the face), +x the scenario's `handle_x_body` made orthogonal to it. The
//! pre-grasp pose is the grasp pose backed off along −z by the stand-off. The target's centre is
//! the LVLH origin, so the handle moves with `ω_target × r`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The handle and the capture condition of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// `target_from_grasp`.
    pub target_from_grasp: Isometry3<f64>,
    /// Pre-grasp stand-off, m.
    pub standoff_m: f64,
    /// Mission times: leave the plan, at the pre-grasp pose, on the handle, s.
    pub times_s: [f64; 3],
    /// Position tolerance, m.
    pub position_tolerance_m: f64,
    /// Attitude tolerance, rad.
    pub attitude_tolerance_rad: f64,
    /// Relative speed tolerance, m/s.
    pub speed_tolerance_m_s: f64,
    /// Relative rate tolerance, rad/s.
    pub rate_tolerance_rad_s: f64,
    /// How long the condition must hold, ns.
    pub hold_ns: u64,
}

/// How far the EE is from the grasp pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureErrors {
    /// Position error, m.
    pub position_m: f64,
    /// Attitude error (rotation angle), rad.
    pub attitude_rad: f64,
    /// Speed of the tool origin relative to the handle, m/s.
    pub speed_m_s: f64,
    /// Angular rate of the tool relative to the target, rad/s.
    pub rate_rad_s: f64,
}

pub use smsnav_geometry::BodyMotion;

impl Grasp {
    /// From the scenario's `[control.capture]`.
    pub fn from_config(c: &smsnav_config::Capture) -> Grasp {
        let z = Vector3::from(c.handle_approach_body).normalize();
        let x0 = Vector3::from(c.handle_x_body);
        let x = (x0 - z * x0.dot(&z)).normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Grasp {
            target_from_grasp: Isometry3::from_parts(
                Translation3::from(Vector3::from(c.handle_position_body_m)),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
            standoff_m: c.standoff_m,
            times_s: [c.pregrasp_start_s, c.approach_start_s, c.approach_end_s],
            position_tolerance_m: c.position_tolerance_m,
            attitude_tolerance_rad: c.attitude_tolerance_deg.to_radians(),
            speed_tolerance_m_s: c.speed_tolerance_m_s,
            rate_tolerance_rad_s: c.rate_tolerance_deg_s.to_radians(),
            hold_ns: (c.hold_s * 1e9).round() as u64,
        }
    }

    /// The grasp pose backed off by `standoff_m` along its approach axis, `lvlh_from_tool`,
    /// for the target attitude `q_lvlh_from_target`.
    pub fn pose_lvlh(
        &self,
        q_lvlh_from_target: &UnitQuaternion<f64>,
        standoff_m: f64,
    ) -> Isometry3<f64> {
        let back = Isometry3::translation(0.0, 0.0, -standoff_m);
        Isometry3::from_parts(Translation3::identity(), *q_lvlh_from_target)
            * self.target_from_grasp
            * back
    }

    /// The stand-off at mission time `s`: the pre-grasp stand-off until the final approach,
    /// then minimum-jerk down to zero at its end.
    pub fn standoff_at(&self, s: f64) -> f64 {
        let [_, t1, t2] = self.times_s;
        self.standoff_m * (1.0 - smooth((s - t1) / (t2 - t1)))
    }

    /// The weight of the grasp goal against the plan's tool pose at mission time `s`: 0 until
    /// the pre-grasp start, minimum-jerk to 1 at the final approach's start.
    pub fn weight_at(&self, s: f64) -> f64 {
        let [t0, t1, _] = self.times_s;
        smooth((s - t0) / (t1 - t0))
    }

    /// The EE's errors against the grasp pose (no stand-off), with the target attitude and its
    /// angular velocity relative to LVLH in target axes.
    pub fn errors(
        &self,
        ee: &BodyMotion,
        q_lvlh_from_target: &UnitQuaternion<f64>,
        omega_target_body: &Vector3<f64>,
    ) -> CaptureErrors {
        let g = self.pose_lvlh(q_lvlh_from_target, 0.0);
        let w_t = q_lvlh_from_target * omega_target_body;
        let p = ee.r_lvlh;
        let v_handle = w_t.cross(&g.translation.vector);
        let w_ee = ee.q_lvlh_from_body * ee.omega_body;
        CaptureErrors {
            position_m: (p - g.translation.vector).norm(),
            attitude_rad: (g.rotation.inverse() * ee.q_lvlh_from_body).angle(),
            speed_m_s: (ee.v_lvlh - v_handle).norm(),
            rate_rad_s: (w_ee - w_t).norm(),
        }
    }

    /// Whether `e` meets every capture tolerance.
    pub fn within(&self, e: &CaptureErrors) -> bool {
        e.position_m <= self.position_tolerance_m
            && e.attitude_rad <= self.attitude_tolerance_rad
            && e.speed_m_s <= self.speed_tolerance_m_s
            && e.rate_rad_s <= self.rate_tolerance_rad_s
    }
}

/// `10x³ − 15x⁴ + 6x⁵` on [0, 1], clamped outside.
pub fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// Declares capture once the condition has held, sample after sample, for the hold time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CaptureMonitor {
    hold_ns: u64,
    since_ns: Option<u64>,
    /// Time capture was declared (the end of the held interval), ns.
    pub captured_ns: Option<u64>,
}

impl CaptureMonitor {
    /// A monitor with the hold time `hold_ns`.
    pub fn new(hold_ns: u64) -> CaptureMonitor {
        CaptureMonitor {
            hold_ns,
            since_ns: None,
            captured_ns: None,
        }
    }

    /// Forgets a condition being held (the estimate stopped being trusted meanwhile).
    pub fn reset(&mut self) {
        self.since_ns = None;
    }

    /// One sample at `t_ns`: `ok` when every tolerance is met. Returns true at the sample that
    /// declares capture (once).
    pub fn update(&mut self, t_ns: u64, ok: bool) -> bool {
        if self.captured_ns.is_some() {
            return false;
        }
        if !ok {
            self.since_ns = None;
            return false;
        }
        let since = *self.since_ns.get_or_insert(t_ns);
        if t_ns.saturating_sub(since) >= self.hold_ns {
            self.captured_ns = Some(t_ns);
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grasp() -> Grasp {
        Grasp::from_config(&smsnav_config::Capture {
            handle_position_body_m: [0.2, 0.1, -0.8],
            handle_approach_body: [0.0, 0.0, 1.0],
            handle_x_body: [1.0, 0.3, 0.0],
            pregrasp_start_s: 100.0,
            approach_start_s: 150.0,
            approach_end_s: 200.0,
            standoff_m: 0.4,
            position_tolerance_m: 0.01,
            attitude_tolerance_deg: 1.0,
            speed_tolerance_m_s: 0.005,
            rate_tolerance_deg_s: 0.2,
            hold_s: 2.0,
        })
    }

    #[test]
    fn the_grasp_frame_is_right_handed_and_backs_off_along_its_approach_axis() {
        let g = grasp();
        let r = g.target_from_grasp.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-12);
        assert!((r * Vector3::z() - Vector3::z()).norm() < 1e-12);
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let on = g.pose_lvlh(&q, 0.0);
        let off = g.pose_lvlh(&q, 0.4);
        // backed off by 0.4 m against the approach axis, same attitude
        let d = off.translation.vector - on.translation.vector;
        assert!((d + on.rotation * Vector3::z() * 0.4).norm() < 1e-12);
        assert!(on.rotation.angle_to(&off.rotation) < 1e-12);
        assert_eq!(g.standoff_at(120.0), 0.4);
        assert_eq!(g.standoff_at(200.0), 0.0);
        assert_eq!(g.weight_at(99.0), 0.0);
        assert_eq!(g.weight_at(150.0), 1.0);
    }

    #[test]
    fn an_ee_riding_on_the_handle_has_zero_errors_and_an_offset_one_is_measured() {
        let g = grasp();
        let w_body = Vector3::new(0.001, -0.002, 0.013);
        let q = UnitQuaternion::from_euler_angles(0.2, 0.1, -0.4);
        let pose = g.pose_lvlh(&q, 0.0);
        let w_lvlh = q * w_body;
        // a point fixed on the target moves with ω × r; the tool turns with the target
        let on = BodyMotion {
            r_lvlh: pose.translation.vector,
            q_lvlh_from_body: pose.rotation,
            v_lvlh: w_lvlh.cross(&pose.translation.vector),
            omega_body: pose.rotation.inverse() * w_lvlh,
        };
        let e = g.errors(&on, &q, &w_body);
        assert!(e.position_m < 1e-12 && e.attitude_rad < 1e-7);
        assert!(e.speed_m_s < 1e-12 && e.rate_rad_s < 1e-12);
        assert!(g.within(&e));
        let mut off = on;
        off.r_lvlh += Vector3::new(0.006, 0.0, -0.008);
        off.q_lvlh_from_body *= UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.02, 0.0));
        let e = g.errors(&off, &q, &w_body);
        assert!((e.position_m - 0.01).abs() < 1e-12);
        assert!((e.attitude_rad - 0.02).abs() < 1e-9);
        assert!(!g.within(&e));
    }

    #[test]
    fn capture_is_declared_only_after_the_condition_held_for_the_hold_time() {
        let mut m = CaptureMonitor::new(2_000_000_000);
        let s = 1_000_000_000;
        assert!(!m.update(0, true));
        assert!(!m.update(s, true));
        assert!(!m.update(2 * s, false)); // broken: starts again
        assert!(!m.update(3 * s, true));
        assert!(!m.update(4 * s, true));
        assert!(m.update(5 * s, true));
        assert_eq!(m.captured_ns, Some(5 * s));
        assert!(!m.update(6 * s, true), "declared once");
    }
}
