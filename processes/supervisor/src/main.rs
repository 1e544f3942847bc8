//! `smsnav-supervisor`: one command runs a whole mission. It validates the scenario (exit 2,
//! nothing started), gives the run a fresh id and its own iceoryx2 domain, starts the processes
//! of `spec::SPECS` (logger, estimator, encoders, camera, controller, truth), watches them
//! (child exits, iceoryx2 dead nodes, health deadlines), restarts them by the scenario's
//! `[supervisor]` policy (`policy::decide`; truth with `--resume`, the others from their
//! checkpoints, journals and the publishers' history), carries out
//! `process_crash` faults, ends the run when truth and every consumer have finished, and
//! leaves nothing of the run in shared memory. Thin shell: no physics; the restart state lives in the processes.

mod policy;
mod progress;
mod spec;

use clap::{Parser, ValueEnum};
use policy::{Action, Exit};
use progress::{Live, observe};
use smsnav_config::{Fault, Scenario};
use smsnav_msgs::endpoints::Received;
use smsnav_msgs::topics::{EstimateTopic, FeaturesTopic, HealthTopic, TruthTopic};
use smsnav_msgs::{Consumer, HealthState, IpcDomain, RunId, SliceConsumer};
use smsnav_runtime::health::RESTARTS_ENV;
use smsnav_runtime::{ProcessError, exit_code, init_logging, install_signal_handlers};
use spec::{ProcessSpec, SPECS, process_name};
use std::io::{IsTerminal, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ProgressMode {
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
    about = "Runs a scenario through the whole pipeline (truth, controller, camera, encoders, estimator, logger), restarting crashed or hung processes",
    long_about = "Runs a scenario through the whole pipeline: validates it (exit 2 on a bad scenario, \
nothing started), creates a fresh run id with its own shared-memory domain, starts truth, the \
controller, camera, encoders, estimator and logger, restarts crashed or hung ones by the scenario's [supervisor] policy, \
carries out its process_crash faults, and ends when every process has finished. The recording and \
summary go to <output dir>/<run id>/. Exit 0: the run completed; 1: it could not (the failing process \
and why are printed, with its last error); 2: bad input; 3: a process's environment refuses and a \
restart would not help (e.g. less than run.min_free_disk_mib free for the recording)."
)]
struct Args {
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
    progress: ProgressMode,
    /// Log level of the supervisor and its processes.
    #[arg(long, default_value = "info", env = "SMSNAV_LOG")]
    log_level: String,
}

/// One supervised process.
struct Proc {
    spec: &'static ProcessSpec,
    name: &'static str,
    child: Option<Child>,
    restarts: u32,
    finished: bool,
    restart_at: Option<Instant>,
    started: Instant,
    last_health: Instant,
    log: PathBuf,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn fresh_run_id() -> String {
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

/// How often the supervisor looks for dead iceoryx2 nodes of its run.
const DEAD_NODE_SCAN: Duration = Duration::from_secs(1);

/// The scenario as this run uses it: overrides applied, the robot path absolute, written into
/// the run directory (every process reads this copy).
fn run_scenario(args: &Args, dir: &Path) -> Result<(Scenario, PathBuf), ProcessError> {
    let base = Scenario::load(&args.config)?;
    let mut file = base.file.clone();
    if let Some(seed) = args.seed {
        file.run.seed = seed;
    }
    if let Some(rtf) = args.real_time_factor {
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

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.log_level)?;
    install_signal_handlers();
    // 1. the scenario, before anything else
    let base = Scenario::load(&args.config)?;
    let run_id = args.run_id.clone().unwrap_or_else(fresh_run_id);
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
    let (scenario, scn_path) = run_scenario(args, &dir)?;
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
    for b in SPECS.iter().map(ProcessSpec::binary) {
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
    let result = supervise(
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

#[allow(clippy::too_many_arguments)]
fn supervise(
    args: &Args,
    scenario: &Scenario,
    scn_path: &Path,
    sup: &smsnav_config::schema::Supervisor,
    domain: &IpcDomain,
    bin_dir: &Path,
    logs: &Path,
    out_root: &Path,
) -> Result<(), ProcessError> {
    let node = domain.create_node("supervisor")?;
    let health = Consumer::<HealthTopic>::create(&node)?;
    let truth_in = Consumer::<TruthTopic>::create(&node)?;
    let est_in = Consumer::<EstimateTopic>::create(&node)?;
    let frames_in = SliceConsumer::<FeaturesTopic>::create(&node)?;
    let now = Instant::now();
    // in the table's start order
    let mut procs: Vec<Proc> = SPECS
        .iter()
        .map(|spec| Proc {
            spec,
            name: spec.name(),
            child: None,
            restarts: 0,
            finished: false,
            restart_at: Some(now),
            started: now,
            last_health: now,
            log: logs.join(format!("{}.log", spec.name())),
        })
        .collect();
    let deadline = Duration::from_secs_f64(sup.health_deadline_s);
    // truth waits for a silent consumer until the supervisor has restarted it
    let grace = (sup.health_deadline_s + 15.0 + sup.backoff_s * 8.0).min(3600.0);
    let config = scn_path.display().to_string();
    let spawn = |p: &mut Proc| -> Result<(), ProcessError> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p.log)
            .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("{}: {e}", p.log.display())))?;
        let err = log
            .try_clone()
            .map_err(|e| ProcessError::Runtime(e.into()))?;
        let mut cmd = Command::new(bin_dir.join(p.spec.binary()));
        cmd.args(["--config", &config, "--run-id", domain.run_id().as_str()])
            .args(["--log-level", &args.log_level])
            .args(p.spec.args(grace, out_root, p.restarts))
            .env(RESTARTS_ENV, p.restarts.to_string())
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err);
        let niceness = p.spec.niceness;
        if niceness != 0 {
            // SAFETY: between fork and exec only the async-signal-safe setpriority is called
            unsafe {
                cmd.pre_exec(move || {
                    if libc::setpriority(libc::PRIO_PROCESS, 0, niceness) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let child = cmd
            .spawn()
            .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("starting {}: {e}", p.name)))?;
        tracing::info!(
            pid = child.id(),
            restarts = p.restarts,
            "started {}",
            p.name
        );
        p.child = Some(child);
        p.started = Instant::now();
        p.last_health = p.started;
        p.restart_at = None;
        Ok(())
    };
    let mut crashes: Vec<(u64, &'static str, bool)> = scenario
        .file
        .faults
        .iter()
        .filter_map(|f| match f {
            Fault::ProcessCrash { process, at_s } => {
                Some(((at_s * 1e9).round() as u64, process_name(*process), false))
            }
            _ => None,
        })
        .collect();
    let mut live = Live::default();
    let tty = args.progress == ProgressMode::Auto && std::io::stderr().is_terminal();
    let wall0 = Instant::now();
    let mut last_line = Instant::now();
    let mut truth_done: Option<Instant> = None;
    let mut last_dead_scan = Instant::now();
    let duration_s = scenario.duration_ns as f64 * 1e-9;
    loop {
        // health: liveness per process (reports of the current pid only)
        health.drain_wakeups()?;
        while let Some(r) = health.try_recv()? {
            if let Received::Valid(h) = r {
                let h = *h.payload();
                for p in procs.iter_mut() {
                    if p.spec.source as u32 == h.header.source
                        && p.child.as_ref().is_some_and(|c| c.id() == h.pid)
                    {
                        p.last_health = Instant::now();
                        if h.state == HealthState::Failed as u32 {
                            tracing::warn!("{} reports failure", p.name);
                        }
                    }
                }
            }
        }
        observe(&truth_in, &est_in, &frames_in, &mut live)?;
        // iceoryx2's dead-node detection: a process that died without cleaning up (killed,
        // crashed) leaves a dead node; its stale resources go at once, not at the next start
        if last_dead_scan.elapsed() >= DEAD_NODE_SCAN {
            last_dead_scan = Instant::now();
            if let Ok(found) = domain.clean_dead_nodes() {
                for pid in &found.pids {
                    let who = procs
                        .iter()
                        .find(|p| p.child.as_ref().is_some_and(|c| c.id() == *pid))
                        .map_or("a former process", |p| p.name);
                    tracing::warn!(pid, "dead iceoryx2 node of {who}: stale resources removed");
                }
                for f in &found.failed {
                    tracing::warn!("dead iceoryx2 node not cleaned: {f}");
                }
            }
        }
        // process_crash faults, at the pipeline's clock (truth's time)
        for (at, name, done) in crashes.iter_mut() {
            if !*done && live.truth_t_ns >= *at {
                *done = true;
                if let Some(p) = procs.iter_mut().find(|p| p.name == *name)
                    && let Some(c) = p.child.as_mut()
                {
                    tracing::warn!(
                        t_s = *at as f64 * 1e-9,
                        "fault: process_crash of {name} (SIGKILL)"
                    );
                    let _ = c.kill();
                }
            }
        }
        let mut fatal: Option<ProcessError> = None;
        for p in procs.iter_mut() {
            if let Some(c) = p.child.as_mut() {
                match c.try_wait() {
                    Ok(Some(status)) => {
                        p.child = None;
                        let exit = Exit::from(status);
                        let last = last_error(&p.log)
                            .map_or(String::new(), |e| format!("; its last error: {e}"));
                        let why = match exit {
                            Exit::Code(code) => format!("exit code {code}"),
                            _ => "killed by a signal".to_string(),
                        };
                        let log = p.log.display();
                        match policy::decide(sup, exit, p.restarts) {
                            Action::Finished => {
                                p.finished = true;
                                tracing::info!("{} finished", p.name);
                                if p.spec.id == smsnav_config::schema::ProcessId::Truth {
                                    truth_done = Some(Instant::now());
                                }
                            }
                            Action::StopBadInput => {
                                fatal = Some(ProcessError::BadInput(format!(
                                    "{} refused its input (exit 2){last}; see {log}",
                                    p.name
                                )));
                                break;
                            }
                            Action::StopEnvironment => {
                                fatal = Some(ProcessError::Environment(format!(
                                    "{} stopped: its environment refuses, a restart would not help ({why}){last}; see {log}",
                                    p.name
                                )));
                                break;
                            }
                            Action::StopNoRestartsLeft => {
                                fatal = Some(
                                    anyhow::anyhow!(
                                        "{} failed ({why}) and has no restarts left ({} of {}){last}; see {log}",
                                        p.name,
                                        p.restarts,
                                        sup.max_restarts
                                    )
                                    .into(),
                                );
                                break;
                            }
                            Action::Restart(backoff) => {
                                p.restarts += 1;
                                tracing::warn!(
                                    restart = p.restarts,
                                    backoff_s = backoff.as_secs_f64(),
                                    "{} failed ({why}): restarting",
                                    p.name
                                );
                                // a dead node's stale resources go before its successor starts
                                let _ = domain.clean_dead_nodes();
                                p.restart_at = Some(Instant::now() + backoff);
                            }
                        }
                    }
                    Ok(None) => {
                        if p.last_health.elapsed() > deadline {
                            tracing::warn!(
                                silent_s = p.last_health.elapsed().as_secs_f64(),
                                "{} missed its health deadline: killing it",
                                p.name
                            );
                            let _ = c.kill();
                        }
                    }
                    Err(e) => {
                        fatal = Some(anyhow::anyhow!("waiting for {}: {e}", p.name).into());
                        break;
                    }
                }
            } else if !p.finished
                && p.restart_at.is_some_and(|t| Instant::now() >= t)
                && let Err(e) = spawn(p)
            {
                fatal = Some(e);
                break;
            }
        }
        if let Some(e) = fatal {
            stop(&mut procs);
            return Err(e);
        }
        if procs.iter().all(|p| p.finished) {
            break;
        }
        if let Some(t) = truth_done
            && t.elapsed().as_secs_f64() > sup.drain_timeout_s
        {
            let waiting: Vec<&str> = procs
                .iter()
                .filter(|p| !p.finished)
                .map(|p| p.name)
                .collect();
            stop(&mut procs);
            return Err(anyhow::anyhow!(
                "truth finished but {waiting:?} did not within {} s",
                sup.drain_timeout_s
            )
            .into());
        }
        if smsnav_runtime::shutdown_requested() {
            stop(&mut procs);
            return Err(anyhow::anyhow!("interrupted").into());
        }
        let every = if tty { 0.25 } else { 5.0 };
        if args.progress != ProgressMode::Off && last_line.elapsed().as_secs_f64() >= every {
            last_line = Instant::now();
            let restarts: u32 = procs.iter().map(|p| p.restarts).sum();
            let line = live.line(duration_s, wall0.elapsed().as_secs_f64(), restarts);
            let mut e = std::io::stderr();
            if tty {
                let _ = write!(e, "\r\x1b[2K{line}");
            } else {
                let _ = writeln!(e, "{line}");
            }
            let _ = e.flush();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if tty {
        eprintln!();
    }
    let restarts: Vec<String> = procs
        .iter()
        .filter(|p| p.restarts > 0)
        .map(|p| format!("{} ×{}", p.name, p.restarts))
        .collect();
    tracing::info!(
        wall_s = wall0.elapsed().as_secs_f64(),
        "run complete; restarts: {restarts:?}"
    );
    Ok(())
}

/// Ends every running process: SIGTERM, then SIGKILL after 5 s; reaps them all.
fn stop(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        if let Some(c) = p.child.as_mut() {
            let _ = Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
        }
    }
    let until = Instant::now() + Duration::from_secs(5);
    for p in procs.iter_mut() {
        if let Some(mut c) = p.child.take() {
            while Instant::now() < until && matches!(c.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The last error a child wrote to its log (the line after the last `error: ` or ` ERROR `, of
/// the log's last 64 KiB), for the supervisor's own last line.
fn last_error(log: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(log).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(64 * 1024)))
        .ok()?;
    let mut text = String::new();
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).ok()?;
    text.push_str(&String::from_utf8_lossy(&bytes));
    text.lines().rev().find_map(|l| {
        let at = l
            .find("error: ")
            .map(|i| i + "error: ".len())
            .or_else(|| l.find(" ERROR ").map(|i| i + " ERROR ".len()))?;
        let e = l[at..].trim();
        (!e.is_empty()).then(|| e.chars().take(400).collect())
    })
}
