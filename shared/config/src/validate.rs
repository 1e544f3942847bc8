//! Validation of a parsed scenario. Runs before any IPC is created and reports every problem at
//! once; each [`Issue`] names the field, the value found and the allowed range.

use crate::schema::*;
use std::collections::BTreeSet;
use std::fmt;
use std::path::Path;

/// Capacity of the joint arrays in shared memory (`smsnav_msgs::MAX_JOINTS`; equality is
/// asserted by a test of the root package, which sees both crates).
pub const MAX_JOINTS: usize = 8;
/// Largest marker id + 1 (`smsnav_msgs::MAX_MARKER_ID`).
pub const MAX_MARKER_ID: u32 = 256;
/// Most markers on the target: both cameras' features fit one frame (`MAX_FEATURES` = 64).
pub const MAX_MARKERS: usize = 32;

/// One problem found in a scenario.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// Dotted path of the field, e.g. `sensors.cameras.base.fx_px`.
    pub field: String,
    /// The value found.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} = {}: allowed {}",
            self.field, self.value, self.allowed
        )
    }
}

/// Collects issues.
#[derive(Default)]
pub(crate) struct Checker {
    pub issues: Vec<Issue>,
}

impl Checker {
    pub fn issue(
        &mut self,
        field: impl Into<String>,
        value: impl fmt::Debug,
        allowed: impl Into<String>,
    ) {
        self.issues.push(Issue {
            field: field.into(),
            value: format!("{value:?}"),
            allowed: allowed.into(),
        });
    }

    /// `lo < v < hi` with open/closed ends as given.
    pub fn range(
        &mut self,
        field: &str,
        v: f64,
        lo: f64,
        hi: f64,
        lo_closed: bool,
        hi_closed: bool,
    ) -> bool {
        let ok = v.is_finite()
            && (if lo_closed { v >= lo } else { v > lo })
            && (if hi_closed { v <= hi } else { v < hi });
        if !ok {
            let l = if lo_closed { '[' } else { '(' };
            let h = if hi_closed { ']' } else { ')' };
            self.issue(field, v, format!("{l}{lo}, {hi}{h}"));
        }
        ok
    }

    pub fn finite_vec(&mut self, field: &str, v: &[f64]) -> bool {
        let ok = v.iter().all(|x| x.is_finite());
        if !ok {
            self.issue(field, v, "finite numbers");
        }
        ok
    }

    pub fn nonzero_vec(&mut self, field: &str, v: &[f64; 3]) -> bool {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let ok = n.is_finite() && n > 1e-9;
        if !ok {
            self.issue(field, v, "a finite, non-zero vector");
        }
        ok
    }

    /// Period of `rate_hz` in whole ns, or an issue.
    pub fn period_ns(&mut self, field: &str, rate_hz: f64) -> Option<u64> {
        if !self.range(field, rate_hz, 0.0, 1e6, false, true) {
            return None;
        }
        let p = 1e9 / rate_hz;
        let r = p.round();
        if (p - r).abs() > 1e-3 {
            self.issue(
                field,
                rate_hz,
                "a rate whose period is a whole number of nanoseconds",
            );
            return None;
        }
        Some(r as u64)
    }
}

/// Whole nanoseconds of `s` seconds (validated finite and non-negative by the caller).
pub(crate) fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// Returns the truth period, ns, when valid.
pub(crate) fn check_run(c: &mut Checker, r: &Run) -> Option<u64> {
    c.range("run.duration_s", r.duration_s, 0.0, 86_400.0, false, true);
    c.range(
        "run.min_free_disk_mib",
        r.min_free_disk_mib,
        0.0,
        1e12,
        true,
        true,
    );
    let truth = c.period_ns("run.truth_rate_hz", r.truth_rate_hz);
    if c.range(
        "run.integration_step_s",
        r.integration_step_s,
        0.0,
        1.0,
        false,
        true,
    ) && let Some(truth) = truth
    {
        let step = ns(r.integration_step_s);
        if step == 0 || truth % step != 0 {
            c.issue(
                "run.integration_step_s",
                r.integration_step_s,
                format!("a step that divides the truth period of {truth} ns"),
            );
        }
    }
    if r.real_time_factor != 0.0
        && !(r.real_time_factor.is_finite() && (1e-3..=1e4).contains(&r.real_time_factor))
    {
        c.issue(
            "run.real_time_factor",
            r.real_time_factor,
            "0 (as fast as possible) or [0.001, 10000]",
        );
    }
    if r.output_dir.trim().is_empty() {
        c.issue("run.output_dir", &r.output_dir, "a non-empty path");
    }
    truth
}

pub(crate) fn check_supervisor(c: &mut Checker, s: &crate::schema::Supervisor) {
    if s.max_restarts > 100 {
        c.issue("supervisor.max_restarts", s.max_restarts, "[0, 100]");
    }
    c.range("supervisor.backoff_s", s.backoff_s, 0.0, 60.0, true, true);
    c.range(
        "supervisor.health_deadline_s",
        s.health_deadline_s,
        0.5,
        600.0,
        true,
        true,
    );
    c.range(
        "supervisor.drain_timeout_s",
        s.drain_timeout_s,
        1.0,
        3600.0,
        true,
        true,
    );
}

pub(crate) fn check_orbit(c: &mut Checker, o: &Orbit) {
    c.range("orbit.eccentricity", o.eccentricity, 0.0, 0.9, true, false);
    c.range(
        "orbit.inclination_deg",
        o.inclination_deg,
        0.0,
        180.0,
        true,
        true,
    );
    for (f, v) in [
        ("orbit.raan_deg", o.raan_deg),
        ("orbit.arg_perigee_deg", o.arg_perigee_deg),
        ("orbit.true_anomaly_deg", o.true_anomaly_deg),
    ] {
        c.range(f, v, -360.0, 360.0, true, true);
    }
    c.range("orbit.mu_m3_s2", o.mu_m3_s2, 1e14, 1e15, false, false);
    c.range(
        "orbit.earth_radius_m",
        o.earth_radius_m,
        6.0e6,
        7.0e6,
        false,
        false,
    );
    c.range("orbit.j2", o.j2, 0.0, 1e-2, true, false);
    if c.range(
        "orbit.semi_major_axis_m",
        o.semi_major_axis_m,
        6.4e6,
        5.0e7,
        false,
        false,
    ) && o.eccentricity.is_finite()
    {
        let perigee = o.semi_major_axis_m * (1.0 - o.eccentricity);
        if perigee < o.earth_radius_m + 150e3 {
            c.issue(
                "orbit.semi_major_axis_m",
                o.semi_major_axis_m,
                format!(
                    "a perigee above 150 km altitude (now {:.1} km)",
                    (perigee - o.earth_radius_m) / 1e3
                ),
            );
        }
    }
}

pub(crate) fn check_target(c: &mut Checker, t: &Target) {
    for (i, s) in t.size_m.iter().enumerate() {
        c.range(&format!("target.size_m[{i}]"), *s, 0.05, 20.0, true, true);
    }
    c.range(
        "target.spin_rate_deg_s",
        t.spin_rate_deg_s,
        -10.0,
        10.0,
        true,
        true,
    );
    if c.finite_vec("target.tilt_deg", &t.tilt_deg) {
        // Spin axis (LVLH Z) in body axes must not be a principal (body) axis of the box.
        let z = spin_axis_in_body(&t.tilt_deg);
        let min_angle_deg = z
            .iter()
            .map(|x| x.abs().min(1.0).acos().to_degrees())
            .fold(f64::INFINITY, f64::min);
        if min_angle_deg < 1.0 {
            c.issue(
                "target.tilt_deg",
                t.tilt_deg,
                format!(
                    "a tilt leaving the spin axis ≥ 1° from every body axis (now {min_angle_deg:.3}°)"
                ),
            );
        }
    }
    c.range(
        "target.initial_spin_angle_deg",
        t.initial_spin_angle_deg,
        -360.0,
        360.0,
        true,
        true,
    );
    if t.markers.is_empty() || t.markers.len() > MAX_MARKERS {
        c.issue(
            "target.markers",
            t.markers.len(),
            format!("1..={MAX_MARKERS} markers"),
        );
    }
    let mut ids = BTreeSet::new();
    for (i, m) in t.markers.iter().enumerate() {
        if m.id >= MAX_MARKER_ID {
            c.issue(
                format!("target.markers[{i}].id"),
                m.id,
                format!("0..{MAX_MARKER_ID}"),
            );
        }
        if !ids.insert(m.id) {
            c.issue(
                format!("target.markers[{i}].id"),
                m.id,
                "an id not used by another marker",
            );
        }
        if c.finite_vec(
            &format!("target.markers[{i}].position_body_m"),
            &m.position_body_m,
        ) {
            let outside = (0..3).any(|k| m.position_body_m[k].abs() > 0.5 * t.size_m[k] + 1e-9);
            if outside {
                c.issue(
                    format!("target.markers[{i}].position_body_m"),
                    m.position_body_m,
                    format!(
                        "a point on or inside the box of half-sizes {:?} m",
                        t.size_m.map(|s| s / 2.0)
                    ),
                );
            }
        }
    }
}

/// LVLH Z expressed in target body axes for a roll-pitch-yaw tilt `R = Rz(yaw) Ry(pitch) Rx(roll)`
/// taking body to spin-frame components: `z_body = Rᵀ e_z`, the third row of `R`.
pub fn spin_axis_in_body(tilt_deg: &[f64; 3]) -> [f64; 3] {
    let (r, p) = (tilt_deg[0].to_radians(), tilt_deg[1].to_radians());
    [-p.sin(), p.cos() * r.sin(), p.cos() * r.cos()]
}

pub(crate) fn check_sun(c: &mut Checker, s: &Sun) {
    c.range(
        "sun.right_ascension_deg",
        s.right_ascension_deg,
        -360.0,
        360.0,
        true,
        true,
    );
    c.range(
        "sun.declination_deg",
        s.declination_deg,
        -90.0,
        90.0,
        true,
        true,
    );
}

/// What the checks need from the URDF.
pub(crate) struct UrdfFacts {
    pub links: BTreeSet<String>,
    pub actuated_joints: usize,
    robot: urdf_rs::Robot,
}

/// `R = Rz(yaw) Ry(pitch) Rx(roll)` applied to `v` (URDF rpy convention).
fn rpy_rotate(rpy: &[f64; 3], v: [f64; 3]) -> [f64; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    let x = [v[0], cr * v[1] - sr * v[2], sr * v[1] + cr * v[2]];
    let y = [cp * x[0] + sp * x[2], x[1], -sp * x[0] + cp * x[2]];
    [cy * y[0] - sy * y[1], sy * y[0] + cy * y[1], y[2]]
}

/// The arm's first actuated joint origin in base-link axes (the shoulder) and an upper bound of
/// its reach to the EE link (the sum of the joint-origin distances after the shoulder), m, or
/// `None` when the EE link does not hang below the base link.
fn arm_reach(robot: &urdf_rs::Robot, base: &str, ee: &str) -> Option<([f64; 3], f64)> {
    // the chain from ee up to base
    let mut chain = Vec::new();
    let mut link = ee.to_string();
    while link != base {
        let j = robot.joints.iter().find(|j| j.child.link == link)?;
        chain.push(j);
        link = j.parent.link.clone();
        if chain.len() > robot.joints.len() {
            return None;
        }
    }
    chain.reverse();
    let first = chain.iter().position(|j| {
        !matches!(
            j.joint_type,
            urdf_rs::JointType::Fixed | urdf_rs::JointType::Floating
        )
    })?;
    // shoulder: compose the fixed transforms down to the first actuated joint's origin
    let (mut p, mut rots): ([f64; 3], Vec<[f64; 3]>) = ([0.0; 3], Vec::new());
    for j in &chain[..=first] {
        let mut d = j.origin.xyz.0;
        for r in rots.iter().rev() {
            d = rpy_rotate(r, d);
        }
        p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
        rots.push(j.origin.rpy.0);
    }
    let reach = chain[first + 1..]
        .iter()
        .map(|j| norm(&j.origin.xyz.0))
        .sum();
    Some((p, reach))
}

pub(crate) fn read_urdf(c: &mut Checker, path: &Path) -> Option<UrdfFacts> {
    match urdf_rs::read_file(path) {
        Ok(robot) => Some(UrdfFacts {
            links: robot.links.iter().map(|l| l.name.clone()).collect(),
            robot: robot.clone(),
            actuated_joints: robot
                .joints
                .iter()
                .filter(|j| {
                    matches!(
                        j.joint_type,
                        urdf_rs::JointType::Revolute
                            | urdf_rs::JointType::Continuous
                            | urdf_rs::JointType::Prismatic
                    )
                })
                .count(),
        }),
        Err(e) => {
            c.issue(
                "chaser.urdf",
                path.display().to_string(),
                format!("a readable URDF file ({e})"),
            );
            None
        }
    }
}

/// The tuning scenario `filter.calibrated_process_noise.tuned_on` names is not the scenario
/// itself (a name, not empty; whether the file is beside this one is a warning:
/// `Scenario::warnings`).
pub(crate) fn check_tuned_on(c: &mut Checker, f: &Filter, dir: &Path, path: &Path) {
    let Some(q) = &f.calibrated_process_noise else {
        return;
    };
    let same = match (dir.join(&q.tuned_on).canonicalize(), path.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if q.tuned_on.trim().is_empty() || same {
        c.issue(
            "filter.calibrated_process_noise.tuned_on",
            &q.tuned_on,
            "the name of a scenario other than this one (never tune on the judged scenario)",
        );
    }
}

pub(crate) fn check_chaser(c: &mut Checker, ch: &Chaser, urdf: Option<&UrdfFacts>) {
    c.range(
        "chaser.link_radius_m",
        ch.link_radius_m,
        0.0,
        1.0,
        false,
        true,
    );
    let Some(u) = urdf else { return };
    for (f, v) in [
        ("chaser.base_link", &ch.base_link),
        ("chaser.ee_link", &ch.ee_link),
        ("chaser.base_camera_link", &ch.base_camera_link),
        ("chaser.ee_camera_link", &ch.ee_camera_link),
    ] {
        if !u.links.contains(v) {
            c.issue(
                f,
                v,
                format!("a link of the URDF ({} links)", u.links.len()),
            );
        }
    }
}

fn check_times(c: &mut Checker, field: &str, times: &[f64]) {
    if times.is_empty() {
        c.issue(field, "[]", "at least one keypoint");
        return;
    }
    if times[0] != 0.0 {
        c.issue(
            format!("{field}[0].t_s"),
            times[0],
            "0 (the first keypoint starts the run)",
        );
    }
    for i in 1..times.len() {
        if !times[i].is_finite() || times[i] <= times[i - 1] {
            c.issue(
                format!("{field}[{i}].t_s"),
                times[i],
                format!("> {} (strictly increasing)", times[i - 1]),
            );
        }
    }
}

pub(crate) fn check_trajectory(c: &mut Checker, t: &Trajectory, duration_s: f64) {
    let b = &t.base;
    if c.finite_vec("trajectory.base.start_lvlh_m", &b.start_lvlh_m) {
        let d = norm(&b.start_lvlh_m);
        c.range(
            "trajectory.base.start_lvlh_m (range from target)",
            d,
            5.0,
            100.0,
            true,
            true,
        );
    }
    if c.finite_vec("trajectory.base.end_lvlh_m", &b.end_lvlh_m) {
        let d = norm(&b.end_lvlh_m);
        // a capture ends within the arm's reach of the box (half-diagonal 1.5 m by default)
        c.range(
            "trajectory.base.end_lvlh_m (range from target)",
            d,
            3.0,
            100.0,
            true,
            true,
        );
    }
    let times: Vec<f64> = b.progress.iter().map(|k| k.t_s).collect();
    check_times(c, "trajectory.base.progress", &times);
    for (i, k) in b.progress.iter().enumerate() {
        c.range(
            &format!("trajectory.base.progress[{i}].fraction"),
            k.fraction,
            0.0,
            1.0,
            true,
            true,
        );
        if i > 0 && k.fraction < b.progress[i - 1].fraction {
            c.issue(
                format!("trajectory.base.progress[{i}].fraction"),
                k.fraction,
                format!(
                    ">= {} (the base never moves backwards)",
                    b.progress[i - 1].fraction
                ),
            );
        }
    }
    if let Some(last) = times.last()
        && *last < duration_s
    {
        c.issue(
            format!("trajectory.base.progress[{}].t_s", times.len() - 1),
            *last,
            format!(">= run.duration_s = {duration_s} (guidance must cover the run)"),
        );
    }
    c.nonzero_vec("trajectory.base.camera_up_lvlh", &b.camera_up_lvlh);
    let times: Vec<f64> = t.ee.keypoints.iter().map(|k| k.t_s).collect();
    check_times(c, "trajectory.ee.keypoints", &times);
    for (i, k) in t.ee.keypoints.iter().enumerate() {
        if c.finite_vec(
            &format!("trajectory.ee.keypoints[{i}].r_base_m"),
            &k.r_base_m,
        ) {
            c.range(
                &format!("trajectory.ee.keypoints[{i}].r_base_m (distance from base CoM)"),
                norm(&k.r_base_m),
                0.5,
                6.0,
                true,
                true,
            );
        }
    }
    c.nonzero_vec("trajectory.ee.camera_up_lvlh", &t.ee.camera_up_lvlh);
}

/// EE keypoints the arm cannot reach are rejected here rather than failing the IK mid-run: a
/// keypoint must lie strictly inside 98 % of the arm's reach from the shoulder (a necessary
/// condition; orientation limits are left to the IK, which reports `IkFailed`).
pub(crate) fn check_reach(c: &mut Checker, t: &Trajectory, ch: &Chaser, urdf: Option<&UrdfFacts>) {
    let Some((shoulder, reach)) =
        urdf.and_then(|u| arm_reach(&u.robot, &ch.base_link, &ch.ee_link))
    else {
        return;
    };
    for (i, k) in t.ee.keypoints.iter().enumerate() {
        let d = [
            k.r_base_m[0] - shoulder[0],
            k.r_base_m[1] - shoulder[1],
            k.r_base_m[2] - shoulder[2],
        ];
        let dist = norm(&d);
        if dist.is_finite() && dist >= 0.98 * reach {
            c.issue(
                format!("trajectory.ee.keypoints[{i}].r_base_m (distance from the shoulder)"),
                format!("{dist:.3} m"),
                format!(
                    "< {:.3} m (98 % of the arm's {reach:.3} m reach from the shoulder at [{:.3}, {:.3}, {:.3}] m)",
                    0.98 * reach,
                    shoulder[0],
                    shoulder[1],
                    shoulder[2]
                ),
            );
        }
    }
}

pub(crate) fn check_joints(c: &mut Checker, j: &Joints, urdf: Option<&UrdfFacts>) {
    let arrays: [(&str, &Vec<f64>, f64, f64, bool); 6] = [
        ("joints.gear_ratio", &j.gear_ratio, 1.0, 1e4, true),
        (
            "joints.motor_inertia_kgm2",
            &j.motor_inertia_kgm2,
            0.0,
            1.0,
            false,
        ),
        (
            "joints.stiffness_nm_rad",
            &j.stiffness_nm_rad,
            0.0,
            1e9,
            false,
        ),
        ("joints.damping_nms_rad", &j.damping_nms_rad, 0.0, 1e7, true),
        ("joints.motor_kp_nm_rad", &j.motor_kp_nm_rad, 0.0, 1e6, true),
        (
            "joints.motor_kd_nms_rad",
            &j.motor_kd_nms_rad,
            0.0,
            1e5,
            true,
        ),
    ];
    let expected = urdf.map(|u| u.actuated_joints);
    for (field, values, lo, hi, lo_closed) in arrays {
        let n = values.len();
        match expected {
            Some(e) if n != e => c.issue(
                field,
                n,
                format!("{e} entries (one per actuated URDF joint)"),
            ),
            _ if n == 0 || n > MAX_JOINTS => c.issue(field, n, format!("1..={MAX_JOINTS} entries")),
            _ => {}
        }
        for (i, v) in values.iter().enumerate() {
            c.range(&format!("{field}[{i}]"), *v, lo, hi, lo_closed, true);
        }
    }
    c.range(
        "joints.zero_offset_sigma_deg",
        j.zero_offset_sigma_deg,
        0.0,
        5.0,
        true,
        true,
    );
    c.range(
        "joints.link_length_sigma_m",
        j.link_length_sigma_m,
        0.0,
        0.05,
        true,
        true,
    );
}

pub(crate) fn check_control(
    c: &mut Checker,
    k: &Control,
    truth_period_ns: Option<u64>,
    duration_s: f64,
) {
    // the former PD on the TRUE base state is gone (flight software sees no truth): the keys
    // stay for old scenario files, and must be 0
    for (field, v) in [
        ("control.base_kp_n_m", k.base_kp_n_m),
        ("control.base_kd_ns_m", k.base_kd_ns_m),
        ("control.base_kp_nm_rad", k.base_kp_nm_rad),
        ("control.base_kd_nms_rad", k.base_kd_nms_rad),
    ] {
        if v != 0.0 {
            c.issue(
                field,
                v,
                "0 (the truth-state base PD is removed; close the loop on the estimate with control.mode = \"closed_loop\")",
            );
        }
    }
    if c.range("control.latency_s", k.latency_s, 0.0, 1.0, true, true)
        && let Some(tp) = truth_period_ns
        && !ns(k.latency_s).is_multiple_of(tp)
    {
        c.issue(
            "control.latency_s",
            k.latency_s,
            format!("a whole number of truth periods ({} s)", tp as f64 * 1e-9),
        );
    } else if k.mode == ControlMode::ClosedLoop
        && let Some(tp) = truth_period_ns
        && ns(k.latency_s) < tp
    {
        // an estimate exists from its frame's truth sample on, and the commands of that sample
        // are computed before the estimator can have processed it
        c.issue(
            "control.latency_s",
            k.latency_s,
            format!(
                "at least one truth period ({} s) in closed loop",
                tp as f64 * 1e-9
            ),
        );
    }
    let g = &k.closed_loop;
    let f = |s: &str| format!("control.closed_loop.{s}");
    c.range(
        &f("base_position_bandwidth_rad_s"),
        g.base_position_bandwidth_rad_s,
        0.0,
        1.0,
        true,
        true,
    );
    c.range(
        &f("base_attitude_bandwidth_rad_s"),
        g.base_attitude_bandwidth_rad_s,
        0.0,
        1.0,
        true,
        true,
    );
    c.range(&f("base_damping"), g.base_damping, 0.0, 5.0, false, true);
    c.range(&f("ee_gain"), g.ee_gain, 0.0, 1.0, true, true);
    c.range(&f("ee_blend_s"), g.ee_blend_s, 0.0, 10.0, false, true);
    let h = &k.hold;
    let f = |s: &str| format!("control.hold.{s}");
    c.range(
        &f("estimate_silence_s"),
        h.estimate_silence_s,
        0.0,
        600.0,
        false,
        true,
    );
    c.range(
        &f("max_position_sigma3_m"),
        h.max_position_sigma3_m,
        0.0,
        100.0,
        false,
        true,
    );
    if !(1..=100).contains(&h.healthy_updates_to_resume) {
        c.issue(
            "control.hold.healthy_updates_to_resume",
            h.healthy_updates_to_resume,
            "1..=100",
        );
    }
    c.range(&f("ramp_s"), h.ramp_s, 0.0, 60.0, false, true);
    match (&k.capture, k.mode) {
        (None, ControlMode::ClosedLoop) => c.issue(
            "control.capture",
            "missing",
            "a [control.capture] section (the handle and the approach) with mode = \"closed_loop\"",
        ),
        (Some(cap), _) => {
            let f = |s: &str| format!("control.capture.{s}");
            c.finite_vec(&f("handle_position_body_m"), &cap.handle_position_body_m);
            if c.nonzero_vec(&f("handle_approach_body"), &cap.handle_approach_body)
                && c.nonzero_vec(&f("handle_x_body"), &cap.handle_x_body)
            {
                let (a, x) = (cap.handle_approach_body, cap.handle_x_body);
                let cross = [
                    a[1] * x[2] - a[2] * x[1],
                    a[2] * x[0] - a[0] * x[2],
                    a[0] * x[1] - a[1] * x[0],
                ];
                if norm(&cross) < 1e-3 * norm(&a) * norm(&x) {
                    c.issue(
                        f("handle_x_body"),
                        x,
                        "not parallel to handle_approach_body",
                    );
                }
            }
            let times = [
                ("pregrasp_start_s", cap.pregrasp_start_s),
                ("approach_start_s", cap.approach_start_s),
                ("approach_end_s", cap.approach_end_s),
            ];
            let mut prev = 0.0;
            for (name, t) in times {
                if c.range(&f(name), t, prev, duration_s, true, true) {
                    prev = t;
                }
            }
            if cap.approach_start_s <= cap.pregrasp_start_s
                || cap.approach_end_s <= cap.approach_start_s
            {
                c.issue(
                    f("approach_end_s"),
                    [
                        cap.pregrasp_start_s,
                        cap.approach_start_s,
                        cap.approach_end_s,
                    ],
                    "pregrasp_start_s < approach_start_s < approach_end_s ≤ run.duration_s",
                );
            }
            c.range(&f("standoff_m"), cap.standoff_m, 0.0, 5.0, true, true);
            c.range(
                &f("position_tolerance_m"),
                cap.position_tolerance_m,
                0.0,
                1.0,
                false,
                true,
            );
            c.range(
                &f("attitude_tolerance_deg"),
                cap.attitude_tolerance_deg,
                0.0,
                90.0,
                false,
                true,
            );
            c.range(
                &f("speed_tolerance_m_s"),
                cap.speed_tolerance_m_s,
                0.0,
                1.0,
                false,
                true,
            );
            c.range(
                &f("rate_tolerance_deg_s"),
                cap.rate_tolerance_deg_s,
                0.0,
                90.0,
                false,
                true,
            );
            c.range(&f("hold_s"), cap.hold_s, 0.0, 600.0, true, true);
        }
        _ => {}
    }
}

/// A closed loop's timing: its base correction has knots on the filter steps, so a step must
/// be whole truth periods; and silence must outlast the estimates' spacing (one camera period)
/// plus the compute latency, or it would hold between every two estimates.
pub(crate) fn check_closed_loop_timing(
    c: &mut Checker,
    k: &Control,
    truth_period_ns: Option<u64>,
    filter_timing: Option<(u64, u64)>,
    camera_period_ns: [Option<u64>; 2],
    encoder_period_ns: Option<u64>,
) {
    if k.mode != ControlMode::ClosedLoop {
        return;
    }
    // a frame's estimates exist from its sample on only if the encoders read at that sample
    // too (otherwise the frame waits for the next reading, whose truth sample waits for the
    // commands that wait for the frame)
    for (cam, p) in ["base", "ee"].iter().zip(camera_period_ns) {
        if let (Some(p), Some(e)) = (p, encoder_period_ns)
            && !p.is_multiple_of(e)
        {
            c.issue(
                format!("sensors.cameras.{cam}.rate_hz"),
                1e9 / p as f64,
                format!(
                    "a period that is a multiple of the encoders' ({} s) in closed loop",
                    e as f64 * 1e-9
                ),
            );
        }
    }
    if let (Some(tp), Some((step, _))) = (truth_period_ns, filter_timing)
        && !step.is_multiple_of(tp)
    {
        c.issue(
            "filter.integration_step_s",
            step as f64 * 1e-9,
            format!(
                "a whole number of truth periods ({} s) in closed loop",
                tp as f64 * 1e-9
            ),
        );
    }
    let spacing = camera_period_ns
        .iter()
        .flatten()
        .max()
        .copied()
        .unwrap_or(0) as f64
        * 1e-9;
    if k.hold.estimate_silence_s <= spacing + k.latency_s {
        c.issue(
            "control.hold.estimate_silence_s",
            k.hold.estimate_silence_s,
            format!(
                "> {:.3} s in closed loop (the longest camera period plus control.latency_s)",
                spacing + k.latency_s
            ),
        );
    }
}

fn check_camera(
    c: &mut Checker,
    name: &str,
    cam: &Camera,
    truth_period_ns: Option<u64>,
) -> Option<u64> {
    let f = |s: &str| format!("sensors.cameras.{name}.{s}");
    let [w, h] = cam.resolution_px;
    if !(16..=20_000).contains(&w) || !(16..=20_000).contains(&h) {
        c.issue(
            f("resolution_px"),
            cam.resolution_px,
            "[16..=20000, 16..=20000]",
        );
    }
    c.range(&f("fx_px"), cam.fx_px, 1.0, 1e6, true, true);
    c.range(&f("fy_px"), cam.fy_px, 1.0, 1e6, true, true);
    c.range(&f("cx_px"), cam.cx_px, 0.0, w as f64, true, true);
    c.range(&f("cy_px"), cam.cy_px, 0.0, h as f64, true, true);
    c.finite_vec(&f("distortion"), &cam.distortion);
    c.range(
        &f("pixel_sigma_px"),
        cam.pixel_sigma_px,
        0.0,
        50.0,
        true,
        true,
    );
    c.range(
        &f("image_margin_px"),
        cam.image_margin_px,
        0.0,
        (w.min(h) as f64) / 2.0,
        true,
        false,
    );
    c.range(
        &f("mount_attitude_sigma_deg"),
        cam.mount_attitude_sigma_deg,
        0.0,
        5.0,
        true,
        true,
    );
    c.range(
        &f("mount_position_sigma_m"),
        cam.mount_position_sigma_m,
        0.0,
        0.1,
        true,
        true,
    );
    if !c.range(&f("rate_hz"), cam.rate_hz, 0.0, 1.0, false, true) {
        return None;
    }
    let period = c.period_ns(&f("rate_hz"), cam.rate_hz)?;
    if let Some(tp) = truth_period_ns
        && period % tp != 0
    {
        c.issue(
            f("rate_hz"),
            cam.rate_hz,
            format!("a period that is a multiple of the truth period ({tp} ns)"),
        );
    }
    Some(period)
}

pub(crate) fn check_sensors(
    c: &mut Checker,
    s: &Sensors,
    truth_period_ns: Option<u64>,
) -> (Option<u64>, Option<u64>, Option<u64>) {
    let b = check_camera(c, "base", &s.cameras.base, truth_period_ns);
    let e = check_camera(c, "ee", &s.cameras.ee, truth_period_ns);
    let enc = c.period_ns("sensors.encoders.rate_hz", s.encoders.rate_hz);
    if let (Some(p), Some(tp)) = (enc, truth_period_ns)
        && p % tp != 0
    {
        c.issue(
            "sensors.encoders.rate_hz",
            s.encoders.rate_hz,
            format!("a period that is a multiple of the truth period ({tp} ns)"),
        );
    }
    if !(16..=1 << 30).contains(&s.encoders.counts_per_rev) {
        c.issue(
            "sensors.encoders.counts_per_rev",
            s.encoders.counts_per_rev,
            "16..=2^30",
        );
    }
    c.range(
        "sensors.encoders.noise_sigma_counts",
        s.encoders.noise_sigma_counts,
        0.0,
        1e4,
        true,
        true,
    );
    check_images(c, &s.images);
    (b, e, enc)
}

/// Image faults need images to act on, and a crash needs its process in the run (the camera
/// with projected features, the renderer and the extractor with images).
pub(crate) fn check_image_faults(c: &mut Checker, faults: &[Fault], s: &Sensors) {
    let images = s.pipeline == SensorPipeline::Images;
    for (i, fault) in faults.iter().enumerate() {
        if matches!(fault.effect, FaultEffect::Image(_)) && !images {
            c.issue(
                format!("faults[{i}].kind"),
                fault.describe(),
                "an image fault with sensors.pipeline = \"images\"",
            );
        }
        match fault.target {
            FaultTarget::Process(ProcessId::Camera) if images => c.issue(
                format!("faults[{i}].process"),
                "camera",
                "a process of the run: with sensors.pipeline = \"images\" the camera is render and features",
            ),
            FaultTarget::Process(p @ (ProcessId::Render | ProcessId::Features)) if !images => {
                c.issue(
                    format!("faults[{i}].process"),
                    format!("{p:?}").to_lowercase(),
                    "a process of the run: render and features run with sensors.pipeline = \"images\"",
                )
            }
            _ => {}
        }
    }
}

/// With rendered images, every marker is a box corner carrying a tag on each of its faces, and
/// two tags fit side by side along every edge.
pub(crate) fn check_fiducials(c: &mut Checker, s: &Sensors, t: &Target) {
    if s.pipeline != SensorPipeline::Images {
        return;
    }
    let shortest = t.size_m.iter().copied().fold(f64::INFINITY, f64::min);
    if 2.0 * s.images.tag_size_m > shortest {
        c.issue(
            "sensors.images.tag_size_m",
            s.images.tag_size_m,
            format!(
                "at most half the target's shortest edge ({shortest} m) with pipeline = \"images\""
            ),
        );
    }
    for (k, m) in t.markers.iter().enumerate() {
        let corner = (0..3).all(|a| (m.position_body_m[a].abs() - t.size_m[a] / 2.0).abs() < 1e-9);
        if !corner {
            c.issue(
                format!("target.markers[{k}].position_body_m"),
                m.position_body_m,
                "a corner of the box (±size_m/2 on every axis) with pipeline = \"images\"",
            );
        }
    }
}

fn check_images(c: &mut Checker, i: &Images) {
    let f = |s: &str| format!("sensors.images.{s}");
    c.range(&f("tag_size_m"), i.tag_size_m, 0.0, 10.0, false, true);
    for (name, v) in [
        ("face_albedo", i.face_albedo),
        ("tag_white_albedo", i.tag_white_albedo),
        ("tag_black_albedo", i.tag_black_albedo),
        ("arm_albedo", i.arm_albedo),
        ("ambient_fraction", i.ambient_fraction),
    ] {
        c.range(&f(name), v, 0.0, 1.0, true, true);
    }
    if i.tag_white_albedo <= i.tag_black_albedo {
        c.issue(
            f("tag_white_albedo"),
            i.tag_white_albedo,
            format!("above tag_black_albedo ({})", i.tag_black_albedo),
        );
    }
    c.range(&f("sun_signal_dn"), i.sun_signal_dn, 0.0, 1e5, false, true);
    c.range(&f("exposure_s"), i.exposure_s, 0.0, 1.0, false, true);
    c.range(
        &f("electrons_per_dn"),
        i.electrons_per_dn,
        0.0,
        1e6,
        false,
        true,
    );
    c.range(&f("read_noise_e"), i.read_noise_e, 0.0, 1e4, true, true);
    c.range(
        &f("black_level_dn"),
        i.black_level_dn,
        0.0,
        255.0,
        true,
        false,
    );
    c.range(&f("psf_sigma_px"), i.psf_sigma_px, 0.0, 10.0, true, true);
    if !(1..=8).contains(&i.supersampling) {
        c.issue(f("supersampling"), i.supersampling, "1..=8");
    }
}

/// Error-state dimension of the filter (two attitudes, positions, rates, velocities).
pub const FILTER_STATE_DIM: f64 = 24.0;

/// The filter's integration step and output period (ns), checked against the camera periods.
pub(crate) fn check_filter_timing(
    c: &mut Checker,
    f: &Filter,
    camera_periods_ns: [Option<u64>; 2],
) -> Option<(u64, u64)> {
    if !c.range(
        "filter.integration_step_s",
        f.integration_step_s,
        1e-3,
        1.0,
        true,
        true,
    ) {
        return None;
    }
    let step = ns(f.integration_step_s);
    if (step as f64 * 1e-9 - f.integration_step_s).abs() > 1e-12 || !step.is_multiple_of(2) {
        c.issue(
            "filter.integration_step_s",
            f.integration_step_s,
            "a whole, even number of nanoseconds",
        );
        return None;
    }
    for (name, p) in ["base", "ee"].iter().zip(camera_periods_ns) {
        if let Some(p) = p
            && p % step != 0
        {
            c.issue(
                "filter.integration_step_s",
                f.integration_step_s,
                format!("a step that divides the {name} camera period ({p} ns)"),
            );
        }
    }
    let out = if f.output_rate_hz == 0.0 {
        0
    } else {
        // any whole-ns period: an output inside an RK4 step comes from the step's stages
        c.period_ns("filter.output_rate_hz", f.output_rate_hz)?
    };
    Some((step, out))
}

/// Dimension of the filter's error state: 24 (USQUE), 26 (UKF), or the base's 12, four
/// calibration parameters per joint and six per camera mount with `camera_mount_states`
/// (calibrated filter).
pub fn filter_state_dim(f: &Filter, n_joints: usize) -> f64 {
    match (f.calibration, f.variant) {
        (crate::schema::CalibrationMode::None, crate::schema::FilterVariant::Ukf) => 26.0,
        (crate::schema::CalibrationMode::None, _) => FILTER_STATE_DIM,
        _ => 12.0 + 4.0 * n_joints as f64 + if f.camera_mount_states { 12.0 } else { 0.0 },
    }
}

pub(crate) fn check_filter(c: &mut Checker, f: &Filter, n_joints: usize) {
    if f.calibration != crate::schema::CalibrationMode::None
        && f.variant != crate::schema::FilterVariant::Usque
    {
        c.issue(
            "filter.calibration",
            f.calibration,
            "\"none\" with variant = \"ukf\" (the calibrated filter is USQUE's)",
        );
    }
    c.range("filter.grp_a", f.grp_a, 0.0, 1.0, true, true);
    c.range("filter.grp_f", f.grp_f, 0.0, 100.0, false, true);
    let alpha_ok = c.range("filter.ut_alpha", f.ut_alpha, 0.0, 1.0, false, true);
    c.range("filter.ut_beta", f.ut_beta, 0.0, 10.0, true, true);
    // λ depends on α: judge κ only against a valid α, so one mistake gives one message
    if c.range("filter.ut_kappa", f.ut_kappa, -100.0, 100.0, true, true) && alpha_ok {
        let n = filter_state_dim(f, n_joints);
        let lambda = f.ut_alpha * f.ut_alpha * (n + f.ut_kappa) - n;
        if n + lambda <= 0.0 {
            c.issue(
                "filter.ut_kappa",
                f.ut_kappa,
                format!("a value with n + λ > 0 (n = {n}, λ = {lambda})"),
            );
        }
    }
    let s = &f.initial_sigma;
    c.range(
        "filter.initial_sigma.position_m",
        s.position_m,
        0.0,
        10.0,
        false,
        true,
    );
    c.range(
        "filter.initial_sigma.velocity_m_s",
        s.velocity_m_s,
        0.0,
        1.0,
        false,
        true,
    );
    c.range(
        "filter.initial_sigma.attitude_deg",
        s.attitude_deg,
        0.0,
        30.0,
        false,
        true,
    );
    c.range(
        "filter.initial_sigma.rate_deg_s",
        s.rate_deg_s,
        0.0,
        10.0,
        false,
        true,
    );
    let q = &f.process_noise;
    for (field, v) in [
        ("base_linear_accel_psd_m2_s3", q.base_linear_accel_psd_m2_s3),
        (
            "base_angular_accel_psd_rad2_s3",
            q.base_angular_accel_psd_rad2_s3,
        ),
        ("ee_linear_accel_psd_m2_s3", q.ee_linear_accel_psd_m2_s3),
        (
            "ee_angular_accel_psd_rad2_s3",
            q.ee_angular_accel_psd_rad2_s3,
        ),
    ] {
        // strictly positive: the posterior bound needs an invertible process noise
        c.range(
            &format!("filter.process_noise.{field}"),
            v,
            0.0,
            1.0,
            false,
            true,
        );
    }
    if f.camera_mount_states && f.calibration == crate::schema::CalibrationMode::None {
        c.issue(
            "filter.camera_mount_states",
            true,
            "false unless filter.calibration is \"consider\" or \"estimate\"",
        );
    }
    if let Some(q) = &f.calibrated_process_noise {
        for (field, values, max) in [
            ("joint_rate_floor_rad_s", &q.joint_rate_floor_rad_s, 1e-3),
            ("joint_rate_per_accel_s", &q.joint_rate_per_accel_s, 1.0),
        ] {
            let name = format!("filter.calibrated_process_noise.{field}");
            if !values.is_empty() && values.len() != n_joints {
                c.issue(
                    &name,
                    format!("{} values", values.len()),
                    format!("one per actuated joint ({n_joints}), or none"),
                );
            }
            for (k, v) in values.iter().enumerate() {
                c.range(&format!("{name}[{k}]"), *v, 0.0, max, true, true);
            }
        }
        c.range(
            "filter.calibrated_process_noise.joint_rate_per_accel_change_s",
            q.joint_rate_per_accel_change_s,
            0.0,
            1.0,
            true,
            true,
        );
        for (field, v) in [
            ("base_linear_accel_psd_m2_s3", q.base_linear_accel_psd_m2_s3),
            (
                "base_angular_accel_psd_rad2_s3",
                q.base_angular_accel_psd_rad2_s3,
            ),
        ] {
            c.range(
                &format!("filter.calibrated_process_noise.{field}"),
                v,
                0.0,
                1.0,
                false,
                true,
            );
        }
    }
    if f.feature_gate_chi2 != 0.0 {
        c.range(
            "filter.feature_gate_chi2",
            f.feature_gate_chi2,
            1.0,
            1000.0,
            true,
            true,
        );
    }
}

pub(crate) fn check_faults(
    c: &mut Checker,
    faults: &[Fault],
    duration_s: f64,
    n_joints: Option<usize>,
) {
    for (i, fault) in faults.iter().enumerate() {
        let f = |s: &str| format!("faults[{i}].{s}");
        let window = |c: &mut Checker, start: f64, end: f64| {
            c.range(&f("start_s"), start, 0.0, duration_s, true, true);
            if !end.is_finite() || end <= start {
                c.issue(f("end_s"), end, format!("> start_s = {start}"));
            }
        };
        let (start_s, end_s) = fault.window_s();
        match fault.effect {
            FaultEffect::Crash => {
                c.range(&f("at_s"), start_s, 0.0, duration_s, false, false);
            }
            _ => window(c, start_s, end_s),
        }
        match fault.effect {
            FaultEffect::PixelOutliers {
                probability,
                size_px,
            } => {
                c.range(&f("probability"), probability, 0.0, 1.0, true, true);
                c.range(&f("size_px"), size_px, 0.0, 1e4, false, true);
            }
            FaultEffect::NanPixels { probability }
            | FaultEffect::WrongMarkerIds { probability } => {
                c.range(&f("probability"), probability, 0.0, 1.0, true, true);
            }
            FaultEffect::EncoderBias { bias_deg } => {
                c.range(&f("bias_deg"), bias_deg, -180.0, 180.0, true, true);
            }
            FaultEffect::Image(ImageFault::Blur { blur_px }) => {
                c.range(&f("blur_px"), blur_px, 0.0, 50.0, false, true);
            }
            FaultEffect::Image(ImageFault::BrightBlob { radius_px }) => {
                c.range(&f("radius_px"), radius_px, 0.0, 500.0, false, true);
            }
            FaultEffect::Outage
            | FaultEffect::EncoderStuck
            | FaultEffect::Crash
            | FaultEffect::Image(_) => {}
        }
        if let FaultTarget::Joint(joint) = fault.target {
            let n = n_joints.unwrap_or(MAX_JOINTS);
            if joint as usize >= n {
                c.issue(f("joint"), joint, format!("0..{n}"));
            }
        }
    }
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
