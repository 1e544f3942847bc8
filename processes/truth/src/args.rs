//! The truth process's command line.

use clap::Parser;
use smsnav_config::Scenario;
use smsnav_runtime::{CommonArgs, ProcessError};

#[derive(Parser)]
#[command(
    name = "smsnav-truth",
    version,
    about = "Truth dynamics: the plant under the controller's commands, publishes the truth state"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Simulated seconds per wall-clock second; overrides run.real_time_factor (0 = as fast as
    /// the consumers allow).
    #[arg(long)]
    pub real_time_factor: Option<f64>,
    /// Wait for this many consumers to report ready before the first sample.
    #[arg(long, default_value_t = 0)]
    pub consumers: usize,
    /// Give up waiting for them after this long, s.
    #[arg(long, default_value_t = 30.0)]
    pub startup_timeout_s: f64,
    /// A consumer silent for this long is dropped from flow control, s (a restart within it
    /// loses nothing).
    #[arg(long, default_value_t = 5.0)]
    pub grace_s: f64,
    /// Fail when neither the controller's commands for a sample nor a health report of the
    /// controller come within this long, s.
    #[arg(long, default_value_t = 60.0)]
    pub commands_timeout_s: f64,
    /// Continue a run whose truth process died: from the newest plant snapshot before the first
    /// sample a live consumer still needs (from their health reports), simulate silently under
    /// the controller's commands up to it and publish from there (the plant is deterministic,
    /// so the samples are those the dead process would have published).
    #[arg(long)]
    pub resume: bool,
}

impl Args {
    /// The real-time factor in force: `--real-time-factor`, else the scenario's (0 = as fast as
    /// the consumers allow), checked.
    pub fn real_time_factor(&self, scenario: &Scenario) -> Result<f64, ProcessError> {
        let rtf = self
            .real_time_factor
            .unwrap_or(scenario.file.run.real_time_factor);
        if rtf == 0.0 || (rtf.is_finite() && (1e-3..=1e4).contains(&rtf)) {
            Ok(rtf)
        } else {
            Err(ProcessError::BadInput(format!(
                "--real-time-factor = {rtf}: allowed 0 (as fast as possible) or [0.001, 10000]"
            )))
        }
    }
}
