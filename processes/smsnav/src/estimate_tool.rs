//! `smsnav estimate`: truth, sensors and the estimator in one process (the library code the
//! pipeline processes run), with `estimates.csv` and `summary.json` written to `--out`.

use anyhow::Context as _;
use smsnav_config::{CalibrationMode, FilterVariant, ProcessModel, SensorPipeline};
use smsnav_runner::{RunOptions, run, summarize};
use smsnav_runtime::ProcessError;
use std::path::PathBuf;

/// Columns of estimates.csv (shown in --help).
pub const COLUMNS: &str = "\
estimates.csv: one row per published estimate (updates and propagated ones), with a header row:
  t_s;
  for B in base, ee and S in true, est:
    B_S_rx, B_S_ry, B_S_rz       position of the frame origin, m, LVLH
    B_S_vx, B_S_vy, B_S_vz       velocity relative to LVLH, m/s, LVLH axes
    B_S_qx, B_S_qy, B_S_qz, B_S_qw   q_lvlh_from_body (Hamilton, scalar last)
    B_S_wx, B_S_wy, B_S_wz       angular rate relative to LVLH, rad/s, body axes
  sigma3_0 … sigma3_23           3σ of the error states in msgs::error_state order
                                 (base GRP, position, rate, velocity; then EE)
  nis, n_measurements, n_rejected, flags   of the update (nis = 0 for propagated estimates)
  kin_ee_rx … kin_ee_qw          kinematic reconstruction of the EE pose (estimated base +
                                 nominal forward kinematics of the encoders)
innovations.csv: per update and feature: t_s, camera, marker_id, nu_u_px, nu_v_px (measured minus
  predicted), s_uu_px2, s_uv_px2, s_vv_px2 (innovation covariance), d2 (χ²₂ gate statistic),
  accepted.
calibration.csv (with --calibration consider | estimate): per update, for each of the arm's
  calibration parameters (zero_offset_J_rad, then origin_offset_J_{x,y,z}_m; with
  --camera-mount-states then C_mount_rotation_{x,y,z}_rad, C_mount_position_{x,y,z}_m for C in
  base, ee), its error against the truth's (NAME_err) and the filter's 1σ (NAME_sigma).
bound.csv: per frame, for base and EE, √trace of the position (m) and attitude (rad) blocks of
  three posterior Cramér–Rao bounds along the truth: B_limit_* the information limit (the
  truth's own robot, zero process noise, the filter's initial prior), B_learn_* the limit of a
  filter that must learn the arm's calibration (its 28 parameters unknown constants with the
  scenario's prior), B_noise_* the bound of the filter's assumed noise (its nominal model and
  process-noise PSDs: what the filter believes, not a lower bound); with --calibration
  consider | estimate then B_kin_known_* and B_kin_learn_*, the limits of the calibrated
  structure (the EE the base's kinematic output; calibration known, and unknown: that filter's
  bound (b)); then the constant-pose-offset bound from every frame so far.
summary.json: RMS errors over the last 200 s, shares inside ±3σ after 60 s, mean NIS with its
95 % band, the kinematic reconstruction, the bounds and the filter's efficiency, timing.";

#[derive(clap::Args)]
#[command(after_long_help = COLUMNS)]
pub struct EstimateArgs {
    /// Scenario file.
    #[arg(default_value = "configs/default.toml")]
    pub config: PathBuf,
    /// Output directory (created).
    #[arg(long, default_value = "runs/estimate")]
    pub out: PathBuf,
    /// Filter variant (default: the scenario's filter.variant).
    #[arg(long, value_parser = ["usque", "ukf"])]
    pub variant: Option<String>,
    /// Process model (default: the scenario's filter.process_model).
    #[arg(long, value_parser = ["dynamics", "constant_velocity"])]
    pub process_model: Option<String>,
    /// The arm's calibration in the filter (default: the scenario's filter.calibration):
    /// none (the paper's 24-state filter), consider (its 28 parameters carried in the
    /// covariance, never updated), estimate (estimated states); with either of the last two
    /// the EE is the kinematic output of base, encoders and calibration.
    #[arg(long, value_parser = parse_calibration)]
    pub calibration: Option<CalibrationMode>,
    /// With a calibrated filter: the camera mounts' errors as 12 more calibration parameters
    /// (prior σ from [sensors.cameras.*] mount_*_sigma; the scenario's
    /// filter.camera_mount_states).
    #[arg(long)]
    pub camera_mount_states: bool,
    /// Process-noise PSDs instead of the scenario's: base linear (m²/s³), base angular
    /// (rad²/s³), EE linear, EE angular, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub psd: Option<Vec<f64>>,
    /// Where the features come from (default: the scenario's sensors.pipeline): projected
    /// (exact projections + the scenario's pixel noise) or images (rendered frames and the
    /// marker extractor; prints the extraction's audit against the truth).
    #[arg(long, value_parser = ["projected", "images"])]
    pub pipeline: Option<String>,
    /// Skip the posterior bound (bound.csv and the efficiency figures).
    #[arg(long)]
    pub no_bound: bool,
}

/// `--calibration`'s values.
pub fn parse_calibration(s: &str) -> Result<CalibrationMode, String> {
    match s {
        "none" => Ok(CalibrationMode::None),
        "consider" => Ok(CalibrationMode::Consider),
        "estimate" => Ok(CalibrationMode::Estimate),
        _ => Err(format!("{s}: allowed none, consider, estimate")),
    }
}

pub fn run_tool(a: &EstimateArgs) -> Result<(), ProcessError> {
    let mut scenario = smsnav_config::Scenario::load(&a.config)?;
    if a.camera_mount_states {
        let f = &mut scenario.file.filter;
        if a.calibration.unwrap_or(f.calibration) == CalibrationMode::None {
            return Err(ProcessError::BadInput(
                "--camera-mount-states: allowed with --calibration consider or estimate (or a scenario's filter.calibration)".into(),
            ));
        }
        f.camera_mount_states = true;
    }
    if let Some(p) = &a.pipeline {
        let mut file = scenario.file.clone();
        file.sensors.pipeline = match p.as_str() {
            "images" => SensorPipeline::Images,
            _ => SensorPipeline::Projected,
        };
        scenario = smsnav_config::Scenario::resolve(file, &a.config)?;
    }
    for w in scenario.warnings() {
        eprintln!("WARNING: {w}");
    }
    let opts = RunOptions {
        variant: a.variant.as_deref().map(|v| match v {
            "ukf" => FilterVariant::Ukf,
            _ => FilterVariant::Usque,
        }),
        process_model: a.process_model.as_deref().map(|v| match v {
            "constant_velocity" => ProcessModel::ConstantVelocity,
            _ => ProcessModel::Dynamics,
        }),
        calibration: a.calibration,
        run_index: 0,
        psd: match &a.psd {
            None => None,
            Some(v) if v.len() == 4 && v.iter().all(|x| x.is_finite() && *x > 0.0) => {
                Some([v[0], v[1], v[2], v[3]])
            }
            Some(v) => {
                return Err(ProcessError::BadInput(format!(
                    "--psd = {v:?}: allowed four positive values"
                )));
            }
        },
        initial_rotation: None,
        bound: !a.no_bound,
        calibration_seed: None,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    eprintln!(
        "running {} in-process ({} s simulated)…",
        a.config.display(),
        scenario.duration_ns as f64 * 1e-9
    );
    let out = run(&scenario, &opts).map_err(|e| anyhow::anyhow!("{e}"))?;
    let io = |e: smsnav_runner::RunError| anyhow::anyhow!("{e}");
    smsnav_runner::run::write_csv(&a.out.join("estimates.csv"), &out.rows).map_err(io)?;
    smsnav_runner::run::write_innovations_csv(&a.out.join("innovations.csv"), &out).map_err(io)?;
    let grp = smsnav_geometry::Grp::new(scenario.file.filter.grp_a, scenario.file.filter.grp_f)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(images) = &out.images {
        images
            .write_csv(&a.out.join("images.csv"))
            .with_context(|| format!("writing {}", a.out.join("images.csv").display()))?;
        eprint!("image chain:\n{}", images.report());
    }
    if let Some(c) = &out.calibration {
        smsnav_runner::run::write_calibration_csv(
            &a.out.join("calibration.csv"),
            c,
            scenario.n_joints,
        )
        .map_err(io)?;
    }
    if let Some(b) = &out.bounds {
        smsnav_runner::run::write_bound_csv(&a.out.join("bound.csv"), b, &grp).map_err(io)?;
    }
    if let Some(c) = &out.control {
        smsnav_runner::run::write_control_csv(&a.out.join("control.csv"), c).map_err(io)?;
    }
    let summary = summarize(&out, &grp);
    let json = serde_json::to_string_pretty(&summary).context("summary")?;
    std::fs::write(a.out.join("summary.json"), &json).context("writing summary.json")?;
    let table = smsnav_runner::summary::text_table(&summary);
    std::fs::write(a.out.join("summary.txt"), &table).context("writing summary.txt")?;
    print!("{table}");
    println!("outputs in {}", a.out.display());
    Ok(())
}

#[derive(clap::Args)]
pub struct BoundArgs {
    /// Scenario file.
    #[arg(default_value = "configs/default.toml")]
    pub config: PathBuf,
    /// Output directory for bound.csv (created).
    #[arg(long, default_value = "runs/bound")]
    pub out: PathBuf,
    /// The filter whose structure is bounded as well (default: the scenario's
    /// filter.calibration): with consider or estimate, also the limits of the calibrated
    /// structure (the EE the base's kinematic output), calibration known and unknown.
    #[arg(long, value_parser = parse_calibration)]
    pub calibration: Option<CalibrationMode>,
}

/// `smsnav bound`: the information limit, the learn-the-robot limit, the bound of the filter's
/// assumed noise and the constant-offset bounds along the scenario's truth, with the features
/// each camera actually sees (the run that produces them also runs the filter, whose
/// efficiency against the learn-the-robot limit is printed); with a calibrated filter also its
/// own structure's limits.
pub fn run_bound(a: &BoundArgs) -> Result<(), ProcessError> {
    run_tool(&EstimateArgs {
        config: a.config.clone(),
        out: a.out.clone(),
        variant: None,
        process_model: None,
        calibration: a.calibration,
        camera_mount_states: false,
        psd: None,
        pipeline: None,
        no_bound: false,
    })
}
