//! `smsnav-supervisor`: one command runs a whole mission. It validates the scenario (exit 2,
//! nothing started), gives the run a fresh id and its own iceoryx2 domain, starts the processes
//! of `spec::specs` (logger, estimator, encoders, camera — or the image chain's features and
//! render —, controller, truth), watches them
//! (child exits, iceoryx2 dead nodes, health deadlines), restarts them by the scenario's
//! `[supervisor]` policy (`policy::decide`; truth with `--resume`, the others from their
//! checkpoints, journals and the publishers' history), carries out
//! `process_crash` faults, ends the run when truth and every consumer have finished, and
//! leaves nothing of the run in shared memory. Thin shell: no physics; the restart state lives in the processes.

mod children;
mod policy;
mod progress;
mod rundir;
mod spec;
mod watch;

use clap::{Parser, ValueEnum};
use smsnav_config::Scenario;
use smsnav_runtime::{IpcDomain, RunId};
use smsnav_runtime::{ProcessError, exit_code, init_logging, install_signal_handlers};
use spec::ProcessSpec;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ProgressMode {
    /// A live line on a terminal, plain lines every few seconds otherwise.
    Auto,
    /// Plain lines every few seconds.
    Plain,
    /// None.
    Off,
}

#[derive(Parser)]
#[command(
    name = "smsnav-supervisor",
    version,
    about = "Runs a scenario through the whole pipeline (truth, controller, camera — or render and features with images —, encoders, estimator, logger), restarting crashed or hung processes",
    long_about = "Runs a scenario through the whole pipeline: validates it (exit 2 on a bad scenario, \
nothing started), creates a fresh run id with its own shared-memory domain, starts truth, the \
controller, camera (with sensors.pipeline = \"images\": the renderer and the marker extractor), encoders, estimator and logger, restarts crashed or hung ones by the scenario's [supervisor] policy, \
carries out its process_crash faults, and ends when every process has finished. The recording and \
summary go to <output dir>/<run id>/. Exit 0: the run completed; 1: it could not (the failing process \
and why are printed, with its last error); 2: bad input; 3: a process's environment refuses and a \
restart would not help (e.g. less than run.min_free_disk_mib free for the recording)."
)]
pub(crate) struct Args {
    /// Scenario file (TOML).
    #[arg(default_value = "configs/default.toml")]
    config: PathBuf,
    /// Run id (1–24 of a-z, 0-9, '-'); default: a fresh one from the date and time.
    #[arg(long)]
    run_id: Option<String>,
    /// Seed of every random stream (overrides run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated seconds per wall-clock second (overrides run.real_time_factor; 0 = as fast as
    /// possible).
    #[arg(long)]
    real_time_factor: Option<f64>,
    /// Directory of run directories (overrides run.output_dir).
    #[arg(long)]
    output_dir: Option<PathBuf>,
    /// Directory of the process binaries (default: this binary's).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Progress display.
    #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
    pub(crate) progress: ProgressMode,
    /// Log level of the supervisor and its processes.
    #[arg(long, default_value = "info", env = "SMSNAV_LOG")]
    pub(crate) log_level: String,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.log_level)?;
    install_signal_handlers();
    // 1. the scenario, before anything else
    let base = Scenario::load(&args.config)?;
    let run_id = args.run_id.clone().unwrap_or_else(rundir::fresh_run_id);
    let id = RunId::new(&run_id)?;
    let out_root = args
        .output_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(&base.file.run.output_dir));
    let dir = out_root.join(&run_id);
    if dir.join("logger.commit").exists() {
        return Err(ProcessError::BadInput(format!(
            "{} already holds a run; choose a new --run-id",
            dir.display()
        )));
    }
    let (scenario, scn_path) =
        rundir::run_scenario(&args.config, args.seed, args.real_time_factor, &dir)?;
    for w in scenario.warnings() {
        tracing::warn!("{w}");
        eprintln!("WARNING: {w}");
    }
    let sup = scenario.file.supervisor.clone();
    let bin_dir = match &args.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    for b in spec::specs(scenario.file.sensors.pipeline)
        .iter()
        .map(ProcessSpec::binary)
    {
        if !bin_dir.join(&b).exists() {
            return Err(ProcessError::BadInput(format!(
                "{} not found in {} (build with cargo build --release, or pass --bin-dir)",
                b,
                bin_dir.display()
            )));
        }
    }
    // 2. the run's isolated domain
    let domain = IpcDomain::new(&id)?;
    // refuse a run directory another user could have made before touching anything in it
    domain.prepare_root()?;
    let _ = domain.remove();
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs)
        .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("{}: {e}", logs.display())))?;
    let result = watch::supervise(
        args, &scenario, &scn_path, &sup, &domain, &bin_dir, &logs, &out_root,
    );
    // 3. nothing of the run left behind, whatever happened
    match domain.remove() {
        Ok(_) => {}
        Err(e) => tracing::warn!("removing the run's shared memory: {e}"),
    }
    let left = domain.leftovers();
    if !left.is_empty() {
        tracing::warn!("left in shared memory: {left:?}");
    }
    let summary = dir.join("summary.txt");
    match &result {
        Ok(()) => {
            if let Ok(t) = std::fs::read_to_string(&summary) {
                println!("{t}");
            }
            println!("run {run_id} complete");
            println!("  recording: {}/run.rrd", dir.display());
            println!(
                "  summary:   {}/summary.txt (and summary.json)",
                dir.display()
            );
            println!("  logs:      {}/", logs.display());
            println!(
                "open it with:  rerun {}/*.rrd   (the viewer: pip install rerun-sdk==0.36.3)",
                dir.display()
            );
        }
        Err(e) => eprintln!("run {run_id} failed: {e}; logs in {}/", logs.display()),
    }
    result
}
