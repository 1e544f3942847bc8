//! `smsnav campaign`: Monte-Carlo campaigns in-process (thin shell over `runner::campaign`).

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use smsnav_config::{CalibrationMode, FilterVariant};
use smsnav_runner::campaign::report::{report_markdown, write_part};
use smsnav_runner::campaign::{
    Campaign, CampaignPart, CampaignSpec, Dispersions, merge_parts, read_part, same_bits,
    write_part_bin,
};
use smsnav_runtime::ProcessError;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Campaign commands.
#[derive(Subcommand)]
pub enum CampaignCommand {
    /// Run a campaign (or one shard of it): every run with its own initial-error draw and
    /// measurement noise (run k is a pure function of the scenario — its comments and the
    /// filter's process-noise tables left out, so a noise-model change keeps the draws —,
    /// --seed and k), in
    /// parallel on every core; the truth simulated once and shared unless --spin-sigma-deg-s or
    /// --disperse-calibration changes it per run. Writes into --out: part.bin (resumable: saved
    /// every --checkpoint-every runs), runs.csv (status, reason, dispersions applied and
    /// figures per run), stats.csv (per estimate time: average NEES and NIS with their χ² 95 %
    /// bands, runs flagged inconsistent, and per error state the ensemble mean, ensemble σ,
    /// mean filter σ, share inside ±3σ), manifest.json (ok / diverged / failed per run); for a
    /// whole campaign also report.md (tables and verdict) and campaign.rrd (ensemble plots).
    Run(RunArgs),
    /// Combine shard outputs (their part.bin) into exactly what one run of all of them gives.
    Merge(MergeArgs),
    /// Run what a campaign directory is missing (after an interruption), then write its outputs.
    Resume(ResumeArgs),
    /// Re-execute one run of a campaign and check it reproduces its record bit for bit; writes
    /// its estimates.csv, innovations.csv and record.json into DIR/run-K.
    Rerun(RerunArgs),
    /// Write every output of a whole campaign again from its part.bin (CSVs, manifest,
    /// report.md, campaign.rrd), with other campaigns of the same scenario (e.g. --variant ukf)
    /// in the report's steady-state table.
    Report(ReportArgs),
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
    /// Filter variant (default: the scenario's).
    #[arg(long, value_parser = parse_variant)]
    pub variant: Option<FilterVariant>,
    /// The arm's calibration in the filter (default: the scenario's filter.calibration):
    /// none (the paper's filter), consider (Schmidt consider parameters), estimate (states).
    #[arg(long, value_parser = crate::estimate_tool::parse_calibration)]
    pub calibration: Option<CalibrationMode>,
    /// 1σ dispersion of the target spin rate, deg/s, in [0, 10] (0: none). Truth and filter
    /// use the run's rate.
    #[arg(long, default_value_t = 0.0)]
    pub spin_sigma_deg_s: f64,
    /// Draw the arm's calibration errors per run (the filter keeps the nominal URDF).
    #[arg(long)]
    pub disperse_calibration: bool,
    /// Design-model campaign: the base and the EE follow the filter's own process model (the
    /// nominal rigid arm under the commands and encoder readings the filter gets) driven by
    /// white accelerations of its [filter.process_noise] PSDs, drawn per run, seen by cameras
    /// on the nominal mounts. The filter's model is then exact, so its NEES must sit in its χ²
    /// band: the check of the filter itself, apart from the plant's flexibility and
    /// calibration errors (which the default campaign includes).
    #[arg(long)]
    pub model_truth: bool,
    /// Save part.bin every this many finished runs (0: only at the end).
    #[arg(long, default_value_t = 10)]
    pub checkpoint_every: usize,
    /// Run at most this many runs now (e.g. to fit an allocation's time limit); `resume`
    /// runs the rest.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Output directory (created; an existing part.bin there is refused: use `resume`).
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

/// `campaign resume`.
#[derive(Args)]
pub struct ResumeArgs {
    /// Campaign (or shard) directory.
    pub dir: PathBuf,
    /// Save part.bin every this many finished runs (0: only at the end).
    #[arg(long, default_value_t = 10)]
    pub checkpoint_every: usize,
    /// Run at most this many of the missing runs now.
    #[arg(long)]
    pub limit: Option<usize>,
}

/// `campaign rerun`.
#[derive(Args)]
pub struct RerunArgs {
    /// Campaign (or shard) directory.
    pub dir: PathBuf,
    /// Run index.
    #[arg(long)]
    pub index: u64,
}

/// `campaign report`.
#[derive(Args)]
pub struct ReportArgs {
    /// Campaign directory (a whole campaign).
    pub dir: PathBuf,
    /// Other campaign directories for the steady-state table.
    #[arg(long)]
    pub compare: Vec<PathBuf>,
}

fn parse_variant(s: &str) -> Result<FilterVariant, String> {
    match s {
        "usque" => Ok(FilterVariant::Usque),
        "ukf" => Ok(FilterVariant::Ukf),
        _ => Err(format!("{s}: allowed usque, ukf")),
    }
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

fn bad(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::BadInput(e.to_string())
}

fn failed(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Runtime(anyhow::anyhow!("{e}"))
}

/// The information limit with the arm's calibration unknown (bound (b); a calibrated filter's:
/// that of its own structure, `nav::bound::KinematicBounds`) along the campaign
/// scenario's nominal truth, RMS over the last 200 s: base position mm, base attitude deg, EE
/// position mm, EE attitude deg (one run with the bounds; the visible features and the truth
/// are the same in every run of a shared-truth campaign).
fn information_limit(spec: &CampaignSpec) -> Result<[f64; 4], ProcessError> {
    let scenario = smsnav_config::Scenario::from_toml(&spec.scenario_toml, &spec.scenario_path)
        .map_err(bad)?;
    eprintln!("computing the information limit along the nominal truth…");
    let out = smsnav_runner::run(
        &scenario,
        &smsnav_runner::RunOptions {
            bound: true,
            calibration: Some(spec.calibration),
            ..Default::default()
        },
    )
    .map_err(failed)?;
    let grp = smsnav_geometry::Grp::new(scenario.file.filter.grp_a, scenario.file.filter.grp_f)
        .map_err(bad)?;
    let b = smsnav_runner::summarize(&out, &grp)
        .bound
        .ok_or_else(|| failed("the run computed no bound"))?;
    // a calibrated filter's encoders tie the EE to the base: its structure's own (b)
    let (base, ee) = match &b.kinematic {
        Some(k) => (k.learn_base, k.learn_ee),
        None => (b.learn_base, b.learn_ee),
    };
    Ok([base[0], base[1], ee[0], ee[1]])
}

/// report.md and campaign.rrd of a whole campaign; whether every check passed.
fn write_report(
    part: &CampaignPart,
    compare: &[CampaignPart],
    out: &Path,
) -> Result<bool, ProcessError> {
    let k = part.spec.rad_per_grp().map_err(bad)?;
    // a model truth is not the plant's: the plant's limit says nothing about it
    let limit = if part.spec.dispersions.model_truth {
        None
    } else {
        Some(information_limit(&part.spec)?)
    };
    let (md, ok) = report_markdown(part, compare, k, limit);
    std::fs::write(out.join("report.md"), md).map_err(failed)?;
    smsnav_recording::campaign::write(&out.join("campaign.rrd"), &part.ensemble.steps(), k)
        .map_err(failed)?;
    println!(
        "report: {} ({}); ensemble plots: {}",
        out.join("report.md").display(),
        if ok {
            "every check passed"
        } else {
            "some checks FAILED"
        },
        out.join("campaign.rrd").display()
    );
    Ok(ok)
}

fn read(dir: &Path) -> Result<CampaignPart, ProcessError> {
    read_part(dir).map_err(bad)
}

/// Runs `part`'s missing runs with a progress bar, then writes every output.
fn complete(
    campaign: &Campaign,
    part: CampaignPart,
    out: &Path,
    limit: Option<usize>,
    every: usize,
) -> Result<(), ProcessError> {
    let missing = part.missing().len().min(limit.unwrap_or(usize::MAX)) as u64;
    let bar = ProgressBar::new(missing);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} (eta {eta})")
            .map_err(failed)?,
    );
    let t0 = std::time::Instant::now();
    // in a pipe (a batch job's log) the bar is hidden: a line every 5 % of the runs instead
    let piped = !std::io::stderr().is_terminal();
    let line_every = (missing / 20).max(1);
    let finished = std::sync::atomic::AtomicU64::new(0);
    let part = campaign
        .complete(
            part,
            limit,
            every,
            |p| write_part_bin(out, p),
            || {
                bar.inc(1);
                let k = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if piped && (k.is_multiple_of(line_every) || k == missing) {
                    let el = t0.elapsed().as_secs_f64();
                    eprintln!(
                        "{k}/{missing} runs, {el:.0} s (eta {:.0} s)",
                        el / k as f64 * (missing - k) as f64
                    );
                }
            },
        )
        .map_err(failed)?;
    bar.finish();
    write_outputs(&part, out)?;
    let bad = part.records.iter().filter(|r| r.status != "ok").count();
    println!(
        "{missing} runs in {:.1} s ({} held, {bad} not ok, {} missing); outputs in {}",
        t0.elapsed().as_secs_f64(),
        part.records.len(),
        part.missing().len(),
        out.display()
    );
    Ok(())
}

/// The CSVs, the manifest and part.bin; for a whole campaign the report and the recording too.
fn write_outputs(part: &CampaignPart, out: &Path) -> Result<(), ProcessError> {
    write_part(out, part).map_err(failed)?;
    if part.is_whole() {
        write_report(part, &[], out)?;
    }
    Ok(())
}

fn start(spec: CampaignSpec) -> Result<Campaign, ProcessError> {
    let scenario = smsnav_config::Scenario::from_toml(&spec.scenario_toml, &spec.scenario_path)
        .map_err(bad)?;
    for w in scenario.warnings() {
        eprintln!("WARNING: {w}");
    }
    if spec.dispersions.shares_truth() {
        eprintln!(
            "simulating the truth of {} once…",
            spec.scenario_path.display()
        );
    }
    Campaign::new(spec).map_err(failed)
}

pub fn run(cmd: &CampaignCommand) -> Result<(), ProcessError> {
    match cmd {
        CampaignCommand::Run(a) => {
            if a.runs == 0 {
                return Err(bad("--runs = 0: allowed ≥ 1"));
            }
            if a.out.join("part.bin").exists() {
                return Err(bad(format!(
                    "{} already holds a campaign: `smsnav campaign resume {0}` completes it, or choose another --out",
                    a.out.display()
                )));
            }
            smsnav_config::Scenario::load(&a.config)?;
            let spec = CampaignSpec::new(
                &a.config,
                a.seed,
                a.runs,
                a.variant,
                a.calibration,
                Dispersions {
                    spin_rate_sigma_deg_s: a.spin_sigma_deg_s,
                    calibration: a.disperse_calibration,
                    model_truth: a.model_truth,
                },
            )
            .map_err(bad)?;
            let campaign = start(spec)?;
            let part = CampaignPart::empty(campaign.spec.clone(), shard(&a.shard)?);
            complete(&campaign, part, &a.out, a.limit, a.checkpoint_every)
        }
        CampaignCommand::Resume(a) => {
            let part = read(&a.dir)?;
            let campaign = start(part.spec.clone())?;
            complete(&campaign, part, &a.dir, a.limit, a.checkpoint_every)
        }
        CampaignCommand::Merge(a) => {
            let parts = a
                .shards
                .iter()
                .map(|d| read(d))
                .collect::<Result<Vec<_>, _>>()?;
            let all = merge_parts(&parts).map_err(bad)?;
            let campaign_missing = all.missing();
            write_outputs(&all, &a.out)?;
            println!(
                "{} runs from {} shards ({} of the campaign missing); outputs in {}",
                all.records.len(),
                parts.len(),
                campaign_missing.len(),
                a.out.display()
            );
            Ok(())
        }
        CampaignCommand::Rerun(a) => {
            let part = read(&a.dir)?;
            let stored = part
                .records
                .iter()
                .find(|r| r.index == a.index)
                .ok_or_else(|| {
                    bad(format!(
                        "--index {}: not a run held in {}",
                        a.index,
                        a.dir.display()
                    ))
                })?
                .clone();
            let campaign = start(part.spec.clone())?;
            let (rec, _, out) = campaign.run_record(a.index);
            let dir = a.dir.join(format!("run-{}", a.index));
            std::fs::create_dir_all(&dir).map_err(failed)?;
            if let Some(out) = &out {
                smsnav_runner::run::write_csv(&dir.join("estimates.csv"), &out.rows)
                    .map_err(failed)?;
                smsnav_runner::run::write_innovations_csv(&dir.join("innovations.csv"), out)
                    .map_err(failed)?;
            }
            std::fs::write(
                dir.join("record.json"),
                serde_json::to_string_pretty(&rec).map_err(failed)?,
            )
            .map_err(failed)?;
            if !same_bits(&rec, &stored) {
                return Err(failed(format!(
                    "run {} did not reproduce its record: stored {stored:?}, now {rec:?}",
                    a.index
                )));
            }
            println!(
                "run {} ({}): reproduced its record bit for bit; outputs in {}",
                a.index,
                rec.status,
                dir.display()
            );
            Ok(())
        }
        CampaignCommand::Report(a) => {
            let part = read(&a.dir)?;
            if !part.is_whole() {
                return Err(bad(format!(
                    "{}: {} runs missing (`smsnav campaign resume` or `merge` first)",
                    a.dir.display(),
                    part.missing().len()
                )));
            }
            let compare = a
                .compare
                .iter()
                .map(|d| read(d))
                .collect::<Result<Vec<_>, _>>()?;
            write_part(&a.dir, &part).map_err(failed)?;
            write_report(&part, &compare, &a.dir)?;
            Ok(())
        }
    }
}
