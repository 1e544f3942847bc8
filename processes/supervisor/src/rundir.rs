//! The run's directory before anything starts: its id and the scenario as run.

use smsnav_config::Scenario;
use smsnav_runtime::ProcessError;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// A fresh run id from the date and time (`r<date>-<time>-<pid>`).
pub fn fresh_run_id() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // civil date from days since 1970-01-01 (Howard Hinnant's algorithm)
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "r{y:04}{m:02}{d:02}-{:02}{:02}{:02}-{:04x}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        std::process::id() & 0xffff
    )
}

/// The scenario as this run uses it: overrides applied, the robot path absolute, written into
/// the run directory (every process reads this copy).
pub fn run_scenario(
    config: &Path,
    seed: Option<u64>,
    real_time_factor: Option<f64>,
    dir: &Path,
) -> Result<(Scenario, PathBuf), ProcessError> {
    let base = Scenario::load(config)?;
    let mut file = base.file.clone();
    if let Some(seed) = seed {
        file.run.seed = seed;
    }
    if let Some(rtf) = real_time_factor {
        file.run.real_time_factor = rtf;
    }
    file.chaser.urdf = std::fs::canonicalize(&base.urdf_path)
        .map_err(|e| ProcessError::BadInput(format!("{}: {e}", base.urdf_path.display())))?
        .display()
        .to_string();
    std::fs::create_dir_all(dir)
        .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("creating {}: {e}", dir.display())))?;
    let path = dir.join("scenario.toml");
    let text = toml::to_string(&file)
        .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("writing the scenario: {e}")))?;
    std::fs::write(&path, text)
        .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("{}: {e}", path.display())))?;
    // validated again as the processes will read it (overrides included)
    let s = Scenario::load(&path)?;
    Ok((s, path))
}
