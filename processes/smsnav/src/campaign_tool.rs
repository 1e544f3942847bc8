//! `smsnav campaign`: Monte-Carlo campaigns in-process (thin shell over `runner::campaign`).

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use smsnav_runner::campaign::{
    SharedTruth, fnv1a, merge_parts, read_part, run_part, shard_indices, write_part,
};
use smsnav_runtime::ProcessError;
use std::path::PathBuf;

/// Campaign commands.
#[derive(Subcommand)]
pub enum CampaignCommand {
    /// Run a campaign (or one shard of it): the truth simulated once and shared, every run with
    /// its own initial-error draw and measurement noise (run k is a pure function of the
    /// scenario text, --seed and k), in parallel on every core. Writes part.bin, runs.csv,
    /// stats.csv (per estimate time and error state: ensemble mean, ensemble σ, mean filter σ,
    /// share inside ±3σ) and manifest.json (ok / diverged / failed per run) into --out.
    Run(RunArgs),
    /// Combine shard outputs (their part.bin) into exactly what one run of all of them gives.
    Merge(MergeArgs),
}

/// `campaign run`.
#[derive(Args)]
pub struct RunArgs {
    /// Scenario file.
    #[arg(default_value = "configs/default.toml")]
    pub config: PathBuf,
    /// Runs in the whole campaign (the paper: 900), at least 1.
    #[arg(long, default_value_t = 900)]
    pub runs: u64,
    /// Campaign seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only shard K of N (K in [0, N)): runs K, K + N, K + 2N, …
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Output directory (created).
    #[arg(long, default_value = "runs/campaign")]
    pub out: PathBuf,
}

/// `campaign merge`.
#[derive(Args)]
pub struct MergeArgs {
    /// Shard output directories.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
}

fn shard(spec: &Option<String>) -> Result<(u64, u64), ProcessError> {
    let Some(s) = spec else { return Ok((0, 1)) };
    let bad = || ProcessError::BadInput(format!("--shard = {s}: expected K/N with 0 ≤ K < N"));
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (u64, u64) = (k.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok((k, n))
}

pub fn run(cmd: &CampaignCommand) -> Result<(), ProcessError> {
    match cmd {
        CampaignCommand::Run(a) => {
            if a.runs == 0 {
                return Err(ProcessError::BadInput("--runs = 0: allowed ≥ 1".into()));
            }
            let (k, n) = shard(&a.shard)?;
            let text = std::fs::read(&a.config)
                .map_err(|e| ProcessError::BadInput(format!("{}: {e}", a.config.display())))?;
            let scenario = smsnav_config::Scenario::load(&a.config)?;
            let indices = shard_indices(a.runs, k, n);
            eprintln!(
                "simulating the truth of {} once ({:.0} s)…",
                a.config.display(),
                scenario.duration_ns as f64 * 1e-9
            );
            let truth = SharedTruth::simulate(&scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
            let bar = ProgressBar::new(indices.len() as u64);
            bar.set_style(
                ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} (eta {eta})")
                    .map_err(|e| anyhow::anyhow!("{e}"))?,
            );
            let t0 = std::time::Instant::now();
            let part = run_part(
                &scenario,
                &truth,
                fnv1a(&text),
                a.seed,
                a.runs,
                &indices,
                || bar.inc(1),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?;
            bar.finish();
            write_part(&a.out, &part).map_err(|e| anyhow::anyhow!("{e}"))?;
            let bad = part.records.iter().filter(|r| r.status != "ok").count();
            println!(
                "{} runs in {:.1} s ({bad} not ok); outputs in {}",
                part.records.len(),
                t0.elapsed().as_secs_f64(),
                a.out.display()
            );
            Ok(())
        }
        CampaignCommand::Merge(a) => {
            let parts = a
                .shards
                .iter()
                .map(|d| read_part(d))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| ProcessError::BadInput(e.to_string()))?;
            let all = merge_parts(&parts).map_err(|e| ProcessError::BadInput(e.to_string()))?;
            write_part(&a.out, &all).map_err(|e| anyhow::anyhow!("{e}"))?;
            println!(
                "{} runs from {} shards; outputs in {}",
                all.records.len(),
                parts.len(),
                a.out.display()
            );
            Ok(())
        }
    }
}
