//! The scenario: schema ([`schema`]), validation ([`validate`]) and the resolved [`Scenario`]
//! every process and the in-process runner start from.
//!
//! Loading parses the TOML (unknown fields are errors), then validates everything and reports
//! **all** problems at once, each naming the field, the value and the allowed range. Processes
//! exit with code 2 on a [`ConfigError`] (CONVENTIONS: 2 = bad input or config).

pub mod random;
pub mod schema;
pub mod validate;

pub use schema::*;
pub use validate::Issue;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Exit code of every process for a bad configuration.
pub const EXIT_BAD_CONFIG: i32 = 2;

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Read {
        /// Path.
        path: String,
        /// Error.
        source: std::io::Error,
    },
    /// TOML syntax error, wrong type or unknown field.
    #[error("scenario {path} does not parse:\n{message}")]
    Parse {
        /// Path.
        path: String,
        /// The parser's message (names the field and shows the line).
        message: String,
    },
    /// The scenario parsed but some values are out of range.
    #[error("scenario {path} has {} problem(s):\n{}", issues.len(), issues.iter().map(|i| format!("  - {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid {
        /// Path.
        path: String,
        /// Every problem found.
        issues: Vec<Issue>,
    },
}

/// A validated scenario with its derived quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file as written (all values validated).
    pub file: ScenarioFile,
    /// The scenario file's path.
    pub source_path: PathBuf,
    /// The URDF, resolved against the scenario file's directory.
    pub urdf_path: PathBuf,
    /// Run duration, ns.
    pub duration_ns: u64,
    /// Truth sample period, ns.
    pub truth_period_ns: u64,
    /// Plant integration step, ns.
    pub integration_step_ns: u64,
    /// Camera frame periods (base, EE), ns.
    pub camera_period_ns: [u64; 2],
    /// Encoder sample period, ns.
    pub encoder_period_ns: u64,
    /// Number of actuated joints of the URDF.
    pub n_joints: usize,
    /// The filter's RK4 step, ns.
    pub filter_step_ns: u64,
    /// Period of propagated estimates between updates, ns (0 = only at updates).
    pub filter_output_period_ns: u64,
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Scenario::from_toml(&text, path)
    }

    /// Parses and validates `text` as if read from `path` (relative paths resolve against
    /// `path`'s directory).
    pub fn from_toml(text: &str, path: &Path) -> Result<Scenario, ConfigError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Scenario::resolve(file, path)
    }

    /// Validates a parsed file.
    pub fn resolve(file: ScenarioFile, path: &Path) -> Result<Scenario, ConfigError> {
        use validate::*;
        let mut c = Checker::default();
        let dir = path.parent().unwrap_or(Path::new("."));
        let urdf_path = dir.join(&file.chaser.urdf);
        let truth_period = check_run(&mut c, &file.run);
        check_orbit(&mut c, &file.orbit);
        check_target(&mut c, &file.target);
        check_sun(&mut c, &file.sun);
        let urdf = read_urdf(&mut c, &urdf_path);
        check_chaser(&mut c, &file.chaser, urdf.as_ref());
        check_trajectory(&mut c, &file.trajectory, file.run.duration_s);
        check_reach(&mut c, &file.trajectory, &file.chaser, urdf.as_ref());
        check_joints(&mut c, &file.joints, urdf.as_ref());
        check_control(&mut c, &file.control, truth_period, file.run.duration_s);
        let (cam_b, cam_e, enc) = check_sensors(&mut c, &file.sensors, truth_period);
        check_fiducials(&mut c, &file.sensors, &file.target);
        check_image_faults(&mut c, &file.faults, &file.sensors);
        check_filter(&mut c, &file.filter, file.joints.gear_ratio.len());
        check_tuned_on(&mut c, &file.filter, dir, path);
        let filter_timing = check_filter_timing(&mut c, &file.filter, [cam_b, cam_e]);
        check_closed_loop_timing(
            &mut c,
            &file.control,
            truth_period,
            filter_timing,
            [cam_b, cam_e],
            enc,
        );
        let n_joints = urdf.as_ref().map(|u| u.actuated_joints);
        check_faults(&mut c, &file.faults, file.run.duration_s, n_joints);
        check_supervisor(&mut c, &file.supervisor);
        match (
            c.issues.is_empty(),
            truth_period,
            cam_b,
            cam_e,
            enc,
            n_joints,
            filter_timing,
        ) {
            (true, Some(tp), Some(b), Some(e), Some(enc), Some(n), Some((fs, fo))) => {
                Ok(Scenario {
                    filter_step_ns: fs,
                    filter_output_period_ns: fo,
                    urdf_path,
                    source_path: path.to_path_buf(),
                    duration_ns: ns(file.run.duration_s),
                    truth_period_ns: tp,
                    integration_step_ns: ns(file.run.integration_step_s),
                    camera_period_ns: [b, e],
                    encoder_period_ns: enc,
                    n_joints: n,
                    file,
                })
            }
            _ => Err(ConfigError::Invalid {
                path: path.display().to_string(),
                issues: c.issues,
            }),
        }
    }

    /// Valid but questionable choices, one sentence each (printed by `check-config`).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let Some(q) = &self.file.filter.calibrated_process_noise {
            let dir = self.source_path.parent().unwrap_or(Path::new("."));
            if !dir.join(&q.tuned_on).is_file() {
                w.push(format!(
                    "filter.calibrated_process_noise.tuned_on = {:?} is not beside this scenario: its PSDs cannot be re-derived from here",
                    q.tuned_on
                ));
            }
        }
        w
    }

    /// Orbital period of the target's osculating orbit, s.
    pub fn orbit_period_s(&self) -> f64 {
        let a = self.file.orbit.semi_major_axis_m;
        2.0 * std::f64::consts::PI * (a * a * a / self.file.orbit.mu_m3_s2).sqrt()
    }

    /// The resolved scenario as text: every value with its unit (the TOML keys carry the units),
    /// followed by the derived quantities.
    pub fn report(&self) -> String {
        let mut out = String::new();
        let f = &self.file;
        let toml =
            toml::to_string_pretty(f).unwrap_or_else(|e| format!("# (cannot render: {e})\n"));
        let _ = writeln!(out, "# Resolved scenario: {}", self.source_path.display());
        let _ = writeln!(out, "{toml}");
        let _ = writeln!(out, "# Derived");
        let _ = writeln!(
            out,
            "urdf (resolved)            {}",
            self.urdf_path.display()
        );
        let _ = writeln!(out, "actuated joints            {}", self.n_joints);
        let o = &f.orbit;
        let _ = writeln!(
            out,
            "orbit                      perigee altitude {:.1} km, period {:.1} s ({:.2} min), gravity {:?}",
            (o.semi_major_axis_m * (1.0 - o.eccentricity) - o.earth_radius_m) / 1e3,
            self.orbit_period_s(),
            self.orbit_period_s() / 60.0,
            o.gravity
        );
        let _ = writeln!(
            out,
            "time                       duration {} ns, truth period {} ns, integration step {} ns ({} steps/sample)",
            self.duration_ns,
            self.truth_period_ns,
            self.integration_step_ns,
            self.truth_period_ns / self.integration_step_ns
        );
        let _ = writeln!(
            out,
            "sensor periods             base camera {} ns, EE camera {} ns, encoders {} ns",
            self.camera_period_ns[0], self.camera_period_ns[1], self.encoder_period_ns
        );
        let b = &f.trajectory.base;
        let range = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let _ = writeln!(
            out,
            "base line                  {:.2} m → {:.2} m from the target",
            range(&b.start_lvlh_m),
            range(&b.end_lvlh_m)
        );
        for (name, cam) in [
            ("base", &f.sensors.cameras.base),
            ("EE", &f.sensors.cameras.ee),
        ] {
            let [w, h] = cam.resolution_px;
            let _ = writeln!(
                out,
                "{name:<4} camera field of view   {:.1}° × {:.1}° ({w} × {h} px)",
                2.0 * (w as f64 / (2.0 * cam.fx_px)).atan().to_degrees(),
                2.0 * (h as f64 / (2.0 * cam.fy_px)).atan().to_degrees(),
            );
        }
        let fl = &f.filter;
        let n = validate::filter_state_dim(fl, f.joints.gear_ratio.len());
        let lambda = fl.ut_alpha * fl.ut_alpha * (n + fl.ut_kappa) - n;
        let _ = writeln!(
            out,
            "unscented transform        n = {n}, λ = {lambda}, {} sigma points",
            2.0 * n + 1.0
        );
        let s = fl.initial_sigma.attitude_deg.to_radians();
        let small_angle_scale = fl.grp_f / (2.0 * (fl.grp_a + 1.0));
        let _ = writeln!(
            out,
            "initial attitude σ         {:.3}° per axis = GRP σ {:.3e} (variance {:.3e}; |δp| ≈ {:.3}·θ)",
            fl.initial_sigma.attitude_deg,
            s * small_angle_scale,
            (s * small_angle_scale).powi(2),
            small_angle_scale
        );
        let _ = writeln!(
            out,
            "filter                     {:?} with the {:?} model, calibration {:?}, RK4 step {} ns, estimates every {} ns between updates",
            fl.variant,
            fl.process_model,
            fl.calibration,
            self.filter_step_ns,
            self.filter_output_period_ns
        );
        let _ = writeln!(out, "markers                    {}", f.target.markers.len());
        for warning in self.warnings() {
            let _ = writeln!(out, "WARNING                    {warning}");
        }
        let _ = writeln!(out, "faults                     {}", f.faults.len());
        out
    }
}

#[cfg(test)]
mod tests;
