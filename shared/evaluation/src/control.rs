//! The closed loop judged on its truth, from the truth and commands streams (the same
//! in-process and in the logger): the controller's mode transitions with the hold's reason, its
//! capture, and the true EE against the grasp ([`ControlJudge`]).

use crate::output::ControlTrack;
use nalgebra::Vector3;
use smsnav_gnc::{BodyMotion, CaptureMonitor, ControlEvent, Grasp};
use smsnav_msgs::{
    CONTROL_FLAG_CAPTURED, CONTROL_MODE_HOLD, Commands, TruthState, hold_reason_text,
};
use std::collections::VecDeque;

/// The closed loop's track, built from each truth sample and the commands of its tick.
pub struct ControlJudge {
    grasp: Grasp,
    monitor: CaptureMonitor,
    track: ControlTrack,
    last: Option<Commands>,
    truth: VecDeque<TruthState>,
    commands: VecDeque<Commands>,
}

impl ControlJudge {
    /// The judge of a closed-loop scenario (`None` in open loop).
    pub fn new(s: &smsnav_config::Scenario) -> Option<ControlJudge> {
        if s.file.control.mode != smsnav_config::ControlMode::ClosedLoop {
            return None;
        }
        let grasp = Grasp::from_config(s.file.control.capture.as_ref()?);
        Some(ControlJudge {
            monitor: CaptureMonitor::new(grasp.hold_ns),
            track: ControlTrack {
                grasp_times_s: grasp.times_s,
                truth_period_s: s.truth_period_ns as f64 * 1e-9,
                ..ControlTrack::default()
            },
            grasp,
            last: None,
            truth: VecDeque::new(),
            commands: VecDeque::new(),
        })
    }

    /// A truth sample (in order).
    pub fn on_truth(&mut self, t: &TruthState) {
        self.truth.push_back(*t);
        self.pair();
    }

    /// A tick's commands (in order).
    pub fn on_commands(&mut self, c: &Commands) {
        self.commands.push_back(*c);
        self.pair();
    }

    /// The track so far.
    pub fn track(&self) -> &ControlTrack {
        &self.track
    }

    fn pair(&mut self) {
        while let (Some(t), Some(c)) = (self.truth.front(), self.commands.front()) {
            match t.header.seq.cmp(&c.header.seq) {
                std::cmp::Ordering::Less => {
                    self.truth.pop_front();
                }
                std::cmp::Ordering::Greater => {
                    self.commands.pop_front();
                }
                std::cmp::Ordering::Equal => {
                    let (t, c) = (*t, *c);
                    self.truth.pop_front();
                    self.commands.pop_front();
                    self.judge(&t, &c);
                }
            }
        }
    }

    fn judge(&mut self, o: &TruthState, d: &Commands) {
        let quat = |q: [f64; 4]| {
            smsnav_geometry::quat_from_xyzw(q)
                .unwrap_or_else(|_| nalgebra::UnitQuaternion::identity())
        };
        let ee = BodyMotion {
            r_lvlh: Vector3::from(o.ee.r_lvlh_m),
            q_lvlh_from_body: quat(o.ee.q_lvlh_from_body_xyzw),
            v_lvlh: Vector3::from(o.ee.v_lvlh_m_s),
            omega_body: Vector3::from(o.ee.omega_body_rad_s),
        };
        let q_t = quat(o.q_lvlh_from_target_xyzw);
        let e = self
            .grasp
            .errors(&ee, &q_t, &Vector3::from(o.omega_target_body_rad_s));
        let errs = [e.position_m, e.attitude_rad, e.speed_m_s, e.rate_rad_s];
        let t_ns = o.header.t_sim_ns;
        let t_s = t_ns as f64 * 1e-9;
        // the goal of the controller's mission time (behind real time after a hold)
        let tau = d.mission_time_s;
        let goal = self.grasp.pose_lvlh(&q_t, self.grasp.standoff_at(tau));
        let goal_errs = [
            (ee.r_lvlh - goal.translation.vector).norm(),
            goal.rotation.angle_to(&ee.q_lvlh_from_body),
        ];
        let t = &mut self.track;
        t.base_impulse[0] += Vector3::from(d.force_base_body_n).norm() * t.truth_period_s;
        t.base_impulse[1] += Vector3::from(d.torque_base_body_nm).norm() * t.truth_period_s;
        if d.mode == CONTROL_MODE_HOLD {
            t.hold_samples += 1;
        }
        if t_ns.is_multiple_of(1_000_000_000) {
            t.rows.push((t_s, d.mode, goal_errs, errs));
        }
        let on_handle = tau >= self.grasp.times_s[2] && self.grasp.within(&e);
        if self.monitor.update(t_ns, on_handle) {
            t.truth_captured_ns = Some(t_ns);
        }
        for (_, text) in control_events(self.last.as_ref(), d) {
            t.events.push(ControlEvent { t_ns, text });
        }
        if t.captured_ns.is_none() && d.control_flags & CONTROL_FLAG_CAPTURED != 0 {
            t.captured_ns = Some(d.captured_t_ns);
            t.truth_at_capture = Some(errs);
        }
        self.last = Some(*d);
    }
}

/// Level (`INFO`, `WARN`) and text of each event the command `c` makes after `prev` (the
/// previous tick's; `None` for the first): entering or leaving hold, the capture declared.
pub fn control_events(prev: Option<&Commands>, c: &Commands) -> Vec<(&'static str, String)> {
    let mut out = Vec::new();
    let was_mode = prev.map(|p| p.mode);
    if c.mode == CONTROL_MODE_HOLD && was_mode != Some(CONTROL_MODE_HOLD) {
        out.push((
            "WARN",
            format!("control: hold ({})", hold_reason_text(c.hold_reason)),
        ));
    } else if was_mode == Some(CONTROL_MODE_HOLD) && c.mode != CONTROL_MODE_HOLD {
        out.push(("INFO", "control: resume".to_string()));
    }
    let captured = |x: &Commands| x.control_flags & CONTROL_FLAG_CAPTURED != 0;
    if captured(c) && !prev.is_some_and(captured) {
        out.push((
            "INFO",
            format!(
                "control: capture (declared on the estimate of {:.2} s)",
                c.captured_t_ns as f64 * 1e-9
            ),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use smsnav_msgs::{CONTROL_MODE_CLOSED_LOOP, HOLD_REASON_SILENCE};

    #[test]
    fn hold_resume_and_capture_make_one_event_each() {
        let fly = Commands {
            mode: CONTROL_MODE_CLOSED_LOOP,
            ..Commands::default()
        };
        let hold = Commands {
            mode: CONTROL_MODE_HOLD,
            hold_reason: HOLD_REASON_SILENCE,
            ..Commands::default()
        };
        let caught = Commands {
            control_flags: CONTROL_FLAG_CAPTURED,
            captured_t_ns: 5_000_000_000,
            ..fly
        };
        assert!(control_events(None, &fly).is_empty());
        assert!(control_events(Some(&fly), &fly).is_empty());
        let e = control_events(Some(&fly), &hold);
        assert_eq!(e, vec![("WARN", "control: hold (estimator silent)".into())]);
        assert!(control_events(Some(&hold), &hold).is_empty());
        assert_eq!(control_events(Some(&hold), &fly)[0].1, "control: resume");
        let e = control_events(Some(&fly), &caught);
        assert!(
            e[0].1.contains("capture") && e[0].1.contains("5.00 s"),
            "{e:?}"
        );
        assert!(control_events(Some(&caught), &caught).is_empty());
    }
}
