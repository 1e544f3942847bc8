//! The process skeleton every smsnav binary uses: common arguments, logging, the run's IPC
//! domain and node, the typed transport over it (the only crate that touches iceoryx2),
//! signal handling, health reporting, flow control and exit codes.
//! Processes stay thin shells: this crate holds no physics (DESIGN invariant 2).

pub mod domain;
pub mod flow;
pub mod follow;
pub mod health;
pub mod inflight;
pub mod inputs;
pub mod transport;
pub mod wait;

pub use domain::{DeadNodeCleanup, IpcDomain, Removal, RunId};
pub use flow::FlowGate;
pub use follow::{Followed, follow_truth};
pub use health::HealthReporter;
pub use inflight::InFlight;
pub use inputs::{FollowedInputs, InputStream, follow_inputs};
pub use transport::{
    Consumer, Latency, LatencySummary, Producer, Received, Stamp, Stamped, TopicSample,
    TransportError,
};
pub use wait::with_waiter;

use smsnav_config::{ConfigError, EXIT_BAD_CONFIG, Scenario};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments shared by every process.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Scenario file (TOML); validated before anything else.
    #[arg(long, default_value = "configs/default.toml", env = "SMSNAV_CONFIG")]
    pub config: PathBuf,
    /// Run id: 1–24 characters of a-z, 0-9, '-'. Isolates this run's shared memory
    /// (/dev/shm/sms_<id>_*) and service files (`runtime::domain::default_root_base`/<id>/) from every
    /// other run.
    #[arg(long, default_value = "default", env = "SMSNAV_RUN_ID")]
    pub run_id: String,
    /// Log level or tracing filter (error, warn, info, debug, trace, or e.g. "smsnav=debug").
    #[arg(long, default_value = "info", env = "SMSNAV_LOG")]
    pub log_level: String,
}

/// A failure of a process, mapped to the documented exit codes.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// Bad input or configuration: exit code 2.
    #[error("{0}")]
    BadInput(String),
    /// Runtime failure: exit code 1.
    #[error(transparent)]
    Runtime(#[from] anyhow::Error),
    /// The environment refuses, and a restart would meet the same (a full disk): exit code
    /// [`EXIT_ENVIRONMENT`].
    #[error("{0}")]
    Environment(String),
}

/// Exit code of a process stopped by its environment (a restart would not help).
pub const EXIT_ENVIRONMENT: i32 = 3;

impl From<ConfigError> for ProcessError {
    fn from(e: ConfigError) -> Self {
        ProcessError::BadInput(e.to_string())
    }
}

impl From<TransportError> for ProcessError {
    fn from(e: TransportError) -> Self {
        match e {
            TransportError::InvalidRunId { .. } => ProcessError::BadInput(e.to_string()),
            other => ProcessError::Runtime(other.into()),
        }
    }
}

/// Runs a process body and turns its result into the exit code (0 ok, 1 runtime, 2 bad input,
/// 3 the environment: see [`EXIT_ENVIRONMENT`]),
/// printing the error once, on stderr (where the logs go too).
pub fn exit_code(result: Result<(), ProcessError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(ProcessError::BadInput(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(EXIT_BAD_CONFIG as u8)
        }
        Err(ProcessError::Runtime(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
        Err(ProcessError::Environment(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(EXIT_ENVIRONMENT as u8)
        }
    }
}

/// Restores the default SIGPIPE action, so a command whose output is piped into a reader that
/// stops early (`smsnav visibility | head`) ends quietly, as Unix tools do, instead of panicking
/// in `println!` (Rust ignores SIGPIPE by default).
pub fn default_sigpipe() {
    // SAFETY: setting a signal's disposition to SIG_DFL at start-up, before any thread exists,
    // has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Installs the tracing subscriber (logs to stderr) and quiets iceoryx2's own logger to warnings.
pub fn init_logging(level: &str) -> Result<(), ProcessError> {
    let filter = tracing_subscriber::EnvFilter::try_new(level)
        .map_err(|e| ProcessError::BadInput(format!("--log-level {level:?}: {e}")))?;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    Ok(())
}

/// Registers the SIGINT/SIGTERM handlers now (iceoryx2 registers them lazily, so a SIGTERM before
/// the first wait would otherwise kill the process without a clean shutdown).
pub fn install_signal_handlers() {
    let _ = shutdown_requested();
}

/// Whether SIGINT or SIGTERM was received.
pub fn shutdown_requested() -> bool {
    iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
}

/// The running process: its run's IPC domain and its node.
pub struct Context {
    /// The run's domain.
    pub domain: IpcDomain,
    /// This process's node.
    pub node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
}

impl Context {
    /// Validates the run id, removes stale resources of dead nodes of this run (a crashed
    /// predecessor) and creates this process's node.
    pub fn start(node_name: &str, args: &CommonArgs) -> Result<Context, ProcessError> {
        install_signal_handlers();
        let run_id = RunId::new(&args.run_id)?;
        let domain = IpcDomain::new(&run_id)?;
        let dead = domain.clean_dead_nodes()?;
        if dead.cleaned > 0 {
            tracing::warn!(
                cleaned = dead.cleaned,
                "removed stale resources of dead nodes"
            );
        }
        for failure in &dead.failed {
            tracing::warn!("could not clean a dead node's stale resources: {failure}");
        }
        let node = domain.create_node(node_name)?;
        tracing::debug!(run_id = %run_id, prefix = %domain.prefix(), root = %domain.root_path().display(), "node created");
        Ok(Context { domain, node })
    }
}

/// Loads and validates the scenario (before any IPC); errors map to exit code 2.
pub fn load_scenario(args: &CommonArgs) -> Result<Scenario, ProcessError> {
    Ok(Scenario::load(&args.config)?)
}

/// A command-line duration in seconds, `(0, 3600]` (the error names the option `--name`).
pub fn duration_arg(name: &str, v: f64) -> Result<std::time::Duration, ProcessError> {
    if v.is_finite() && v > 0.0 && v <= 3600.0 {
        Ok(std::time::Duration::from_secs_f64(v))
    } else {
        Err(ProcessError::BadInput(format!(
            "--{name} = {v}: allowed (0, 3600]"
        )))
    }
}
