//! What a run produces, as data: the evaluated rows, the run's output (innovations, visible
//! markers, bounds, NEES, calibration and control tracks) and their CSV writers. Shared by the
//! in-process runner, the campaigns and the logger, none of which it depends on.

use crate::RunError;
use nalgebra::Isometry3;
use smsnav_msgs::Innovation;
use smsnav_nav::NavState;
use smsnav_nav::estimator::InputCounters;
use std::io::Write;

/// One published estimate with the truth of its time.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time, ns.
    pub t_ns: u64,
    /// Sequence number of the estimate.
    pub seq: u64,
    /// The truth (base frame, tool frame).
    pub truth: NavState,
    /// The estimate.
    pub est: NavState,
    /// 3σ of each error state (the `msgs::error_state` order; the filter's units).
    pub sigma3: [f64; 24],
    /// NIS (0 for propagated estimates).
    pub nis: f64,
    /// Scalar measurements used.
    pub n_measurements: u32,
    /// Features rejected.
    pub n_rejected: u32,
    /// `EST_FLAG_*`.
    pub flags: u32,
    /// The kinematic reconstruction of the EE: estimated base ∘ nominal FK of the encoders.
    pub kin_ee: Isometry3<f64>,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// One row per published estimate.
    pub rows: Vec<Row>,
    /// Innovations per update time.
    pub innovations: Vec<(u64, Vec<Innovation>)>,
    /// Features per frame and camera.
    pub visible: Vec<(u64, [u32; 2])>,
    /// Refused inputs (`None` where not known: a recording has only what was published).
    pub counters: Option<InputCounters>,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
    /// Wall time inside the estimator, s.
    pub filter_wall_s: f64,
    /// Filter cycles (frames processed).
    pub cycles: u64,
    /// Longest filter cycle, s.
    pub max_cycle_s: f64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// The bounds at every frame (when asked for).
    pub bounds: Option<smsnav_nav::bound::Bounds>,
    /// NEES of every row (`eᵀ P⁻¹ e`, the error in the filter's own coordinates, GRP for
    /// attitude, with the full published covariance; NaN where P is not positive definite).
    pub nees: Vec<f64>,
    /// Per row, the NEES of each body's 12 error states alone (base, EE; their blocks of the
    /// published covariance): what `nees` holds beyond their sum is the bodies'
    /// cross-correlation.
    pub nees_bodies: Vec<[f64; 2]>,
    /// A calibrated filter's calibration against the truth's (`None` without calibration).
    pub calibration: Option<CalibrationTrack>,
    /// The image chain's extraction against the truth (`sensors.pipeline = "images"`).
    pub images: Option<crate::images::ImageAudit>,
    /// The closed loop's track (`None` in open loop).
    pub control: Option<ControlTrack>,
}

/// A closed-loop run's control, judged against the truth.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControlTrack {
    /// The grasp's mission times (pre-grasp start, approach start, approach end), s.
    pub grasp_times_s: [f64; 3],
    /// Once per second: time (s), `MODE_*`, the true EE's errors against the approach goal
    /// (the grasp pose backed off by the stand-off of that time: position m, attitude rad) and
    /// against the grasp pose itself (position m, attitude rad, speed m/s, rate rad/s).
    pub rows: Vec<(f64, u32, [f64; 2], [f64; 4])>,
    /// Mode transitions and capture, from the controller.
    pub events: Vec<smsnav_gnc::ControlEvent>,
    /// Time the controller declared capture (on its estimate), ns.
    pub captured_ns: Option<u64>,
    /// The true EE's errors against the grasp pose at that time.
    pub truth_at_capture: Option<[f64; 4]>,
    /// First time the true EE met every tolerance for the hold time, ns.
    pub truth_captured_ns: Option<u64>,
    /// ∫|F| dt of the base's commanded force, N·s, and ∫|τ| dt of its torque, N·m·s.
    pub base_impulse: [f64; 2],
    /// Truth samples in hold.
    pub hold_samples: u64,
    /// The truth period, s.
    pub truth_period_s: f64,
}

/// A calibrated filter's calibration estimate over a run, against the truth's calibration.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CalibrationTrack {
    /// Joints of the arm (its parameters: `nav::arm` layout, 4 per joint; then the camera
    /// mounts' if any).
    pub n_joints: usize,
    /// The truth's parameters (`nav::arm` layout: zero offsets, rad; origin offsets, m).
    pub truth: Vec<f64>,
    /// The filter's prior 1σ.
    pub prior_sigma: Vec<f64>,
    /// Per update: time, estimate, 1σ.
    pub rows: Vec<(u64, Vec<f64>, Vec<f64>)>,
}

impl CalibrationTrack {
    /// Parameter names (`nav::arm` layout, then the camera mounts' when there are `n` > 4 per
    /// joint), for tables.
    pub fn names(n_joints: usize, n: usize) -> Vec<String> {
        let mut v: Vec<String> = (0..n_joints)
            .map(|i| format!("zero_offset_{i}_rad"))
            .collect();
        for i in 0..n_joints {
            for a in ["x", "y", "z"] {
                v.push(format!("origin_offset_{i}_{a}_m"));
            }
        }
        if n > v.len() {
            for cam in ["base", "ee"] {
                for a in ["x", "y", "z"] {
                    v.push(format!("{cam}_mount_rotation_{a}_rad"));
                }
                for a in ["x", "y", "z"] {
                    v.push(format!("{cam}_mount_position_{a}_m"));
                }
            }
        }
        v
    }
}

/// `eᵀ P⁻¹ e` (NaN where `p` is not positive definite).
pub fn nees(e: &[f64; 24], p: &smsnav_nav::usque::Mat24) -> f64 {
    let e = nalgebra::SVector::<f64, 24>::from_column_slice(e);
    match p.cholesky() {
        Some(c) => e.dot(&c.solve(&e)),
        None => f64::NAN,
    }
}

/// The NEES of each body's 12 error states alone, base then EE (`eᵀ P⁻¹ e` on its diagonal
/// block of `p`; NaN where that block is not positive definite).
pub fn nees_bodies(e: &[f64; 24], p: &smsnav_nav::usque::Mat24) -> [f64; 2] {
    [0usize, 12].map(|k| {
        let eb = nalgebra::SVector::<f64, 12>::from_column_slice(&e[k..k + 12]);
        let pb: nalgebra::SMatrix<f64, 12, 12> = p.fixed_view::<12, 12>(k, k).into_owned();
        match pb.cholesky() {
            Some(c) => eb.dot(&c.solve(&eb)),
            None => f64::NAN,
        }
    })
}

/// Writes `calibration.csv`: per update, each calibration parameter's error against the truth
/// and its 1σ (`nav::arm` layout; rad and m).
pub fn write_calibration_csv(
    path: &std::path::Path,
    c: &CalibrationTrack,
    n_joints: usize,
) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let names = CalibrationTrack::names(n_joints, c.truth.len());
    let head: Vec<String> = names
        .iter()
        .flat_map(|n| [format!("{n}_err"), format!("{n}_sigma")])
        .collect();
    writeln!(w, "t_s,{}", head.join(","))?;
    for (t, x, sd) in &c.rows {
        write!(w, "{}", *t as f64 * 1e-9)?;
        for k in 0..x.len() {
            write!(w, ",{:e},{:e}", x[k] - c.truth[k], sd[k])?;
        }
        writeln!(w)?;
    }
    Ok(())
}

/// Writes `control.csv` (closed loop): once per second the mode and the true EE's errors
/// against the approach goal and the grasp pose.
pub fn write_control_csv(path: &std::path::Path, c: &ControlTrack) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "t_s,mode,goal_pos_m,goal_att_rad,grasp_pos_m,grasp_att_rad,grasp_speed_m_s,grasp_rate_rad_s"
    )?;
    for (t, mode, g, e) in &c.rows {
        writeln!(
            w,
            "{t},{mode},{:e},{:e},{:e},{:e},{:e},{:e}",
            g[0], g[1], e[0], e[1], e[2], e[3]
        )?;
    }
    Ok(())
}

/// Writes `innovations.csv`: one row per feature of every update.
pub fn write_innovations_csv(path: &std::path::Path, out: &RunOutput) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "t_s,camera,marker_id,nu_u_px,nu_v_px,s_uu_px2,s_uv_px2,s_vv_px2,d2,accepted"
    )?;
    for (t, items) in &out.innovations {
        for i in items {
            writeln!(
                w,
                "{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{}",
                *t as f64 * 1e-9,
                i.camera,
                i.marker_id,
                i.nu_px[0],
                i.nu_px[1],
                i.s_px2[0],
                i.s_px2[1],
                i.s_px2[2],
                i.d2,
                i.accepted
            )?;
        }
    }
    Ok(())
}

/// Writes `bound.csv`: per frame, √trace of the position (m) and attitude (rad) blocks of
/// both bodies for the information limit, the learn-the-robot limit and the bound of the
/// filter's assumed noise (for a calibrated filter then its own structure's limits, calibration
/// known and unknown), then the constant-offset bounds.
pub fn write_bound_csv(
    path: &std::path::Path,
    b: &smsnav_nav::bound::Bounds,
    grp: &smsnav_geometry::Grp,
) -> Result<(), RunError> {
    let g = grp.per_radian();
    use smsnav_nav::bound::{body_sigma, pose_bound};
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(w, "t_s")?;
    let mut kinds = vec!["limit", "learn", "noise"];
    let mut sets = vec![&b.limit, &b.learn, &b.filter_noise];
    if let Some(k) = &b.kinematic {
        kinds.extend(["kin_known", "kin_learn"]);
        sets.extend([&k.known, &k.learn]);
    }
    for kind in &kinds {
        for body in ["base", "ee"] {
            write!(w, ",{body}_{kind}_pos_m,{body}_{kind}_att_rad")?;
        }
    }
    write!(
        w,
        ",base_offset_pos_m,base_offset_att_rad,ee_offset_pos_m,ee_offset_att_rad"
    )?;
    let realized = b.kinematic.as_ref().and_then(|k| k.realized.as_ref());
    if realized.is_some() {
        for body in ["base", "ee"] {
            write!(w, ",{body}_draw_pos_err_m,{body}_draw_att_err_rad")?;
        }
    }
    writeln!(w)?;
    for (k, o) in b.offsets.iter().enumerate() {
        write!(w, "{}", o.t_ns as f64 * 1e-9)?;
        for rows in &sets {
            for body in [0, 1] {
                let (p, a) = rows
                    .get(k)
                    .map_or((f64::NAN, f64::NAN), |r| body_sigma(&r.p, body));
                write!(w, ",{p:e},{a:e}")?;
            }
        }
        for body in [0, 1] {
            let (p, a) = pose_bound(&o.offset_info[body]).unwrap_or((f64::NAN, f64::NAN));
            write!(w, ",{p:e},{:e}", a / g)?;
        }
        if let Some(r) = realized {
            for body in [0, 1] {
                let (p, a) = r.learn.get(k).map_or((f64::NAN, f64::NAN), |(_, e)| {
                    (
                        e.fixed_rows::<3>(12 * body + 3).norm(),
                        e.fixed_rows::<3>(12 * body).norm() / g,
                    )
                });
                write!(w, ",{p:e},{a:e}")?;
            }
        }
        writeln!(w)?;
    }
    Ok(())
}

/// Writes `estimates.csv` (header row; see `smsnav estimate --help` for the columns).
pub fn write_csv(path: &std::path::Path, rows: &[Row]) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut head = vec!["t_s".to_string()];
    for b in ["base", "ee"] {
        for s in ["true", "est"] {
            for c in [
                "rx", "ry", "rz", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz",
            ] {
                head.push(format!("{b}_{s}_{c}"));
            }
        }
    }
    head.extend((0..24).map(|i| format!("sigma3_{i}")));
    head.extend(["nis", "n_measurements", "n_rejected", "flags"].map(String::from));
    head.extend(
        [
            "kin_ee_rx",
            "kin_ee_ry",
            "kin_ee_rz",
            "kin_ee_qx",
            "kin_ee_qy",
            "kin_ee_qz",
            "kin_ee_qw",
        ]
        .map(String::from),
    );
    writeln!(w, "{}", head.join(","))?;
    let mut line = String::new();
    for r in rows {
        use std::fmt::Write as _;
        line.clear();
        let _ = write!(line, "{}", r.t_ns as f64 * 1e-9);
        for (b_true, b_est) in [(&r.truth.base, &r.est.base), (&r.truth.ee, &r.est.ee)] {
            for b in [b_true, b_est] {
                let q = b.q_lvlh_from_body.coords;
                for x in b
                    .r_lvlh
                    .iter()
                    .chain(b.v_lvlh.iter())
                    .chain(q.iter())
                    .chain(b.omega_body.iter())
                {
                    let _ = write!(line, ",{x:e}");
                }
            }
        }
        for x in r.sigma3 {
            let _ = write!(line, ",{x:e}");
        }
        let _ = write!(
            line,
            ",{:e},{},{},{}",
            r.nis, r.n_measurements, r.n_rejected, r.flags
        );
        let kt = r.kin_ee.translation.vector;
        let kq = r.kin_ee.rotation.coords;
        for x in kt.iter().chain(kq.iter()) {
            let _ = write!(line, ",{x:e}");
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}
