//! `smsnav`: the user-facing command-line tool.
//!
//! * `smsnav check-config FILE` validates a scenario and prints it resolved, with units;
//! * `smsnav ipc-probe publish|subscribe` pushes deterministic traffic through the real
//!   shared-memory services of a run and checks it arrives complete, in order and intact;
//! * `smsnav dynamics --urdf FILE` evaluates the multibody library on JSON states (oracles);
//! * `smsnav ipc-clean --run-id ID` removes what a crashed run left in `/dev/shm` and `/tmp`.
//!
//! Exit codes: 0 ok, 1 runtime failure, 2 bad input or configuration.

mod camera_tool;
mod campaign_tool;
mod dynamics_tool;
mod estimate_tool;
mod frames_tool;
mod image_bench;
mod probe;
mod visibility_tool;

use clap::{Parser, Subcommand};
use smsnav_runtime::{CommonArgs, ProcessError, exit_code, init_logging};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav",
    version,
    about = "Optical navigation of space manipulators: tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a scenario file and print the resolved scenario with units and derived values.
    ///
    /// Every problem is reported at once, each naming the field, the value and the allowed
    /// range. Exit code 2 when the scenario is invalid.
    CheckConfig {
        /// Scenario file (TOML).
        #[arg(default_value = "configs/default.toml")]
        path: PathBuf,
        /// Log level.
        #[arg(long, default_value = "warn")]
        log_level: String,
    },
    /// Exercise a run's shared-memory transport with deterministic traffic.
    #[command(subcommand)]
    IpcProbe(probe::ProbeCommand),
    /// Multibody dynamics of a URDF robot for a list of states (JSON in, JSON out): forward and
    /// inverse dynamics, inertia matrix, bias forces, frame Jacobians. See --help for conventions.
    Dynamics(dynamics_tool::DynamicsArgs),
    /// Project points with the camera model (JSON in, JSON out): pixels and ∂(u, v)/∂p_cam, in
    /// OpenCV's projectPoints conventions. See --help.
    CameraProject(camera_tool::CameraArgs),
    /// Run a scenario's truth in-process and count, every camera frame, the markers each camera
    /// sees and why the others are not seen (CSV on stdout; the paper's Fig. 5).
    Visibility(visibility_tool::VisibilityArgs),
    /// Run a scenario's truth in-process through the image chain and write both cameras'
    /// frames at the given times as PNG, with the extracted markers (features.csv).
    RenderFrames(frames_tool::FramesArgs),
    /// Push two-camera 1920 × 1200 frames through the image topic's shared memory, zero-copy
    /// and through a copying baseline, and print the frame rates (JSON).
    ImageThroughput(image_bench::ThroughputArgs),
    /// Run truth, sensors and the estimator in-process and write estimates.csv and summary.json
    /// (the library code of the pipeline processes; see --help for the columns).
    Estimate(estimate_tool::EstimateArgs),
    /// Posterior Cramér–Rao bounds along the scenario's truth (bound.csv): the information
    /// limit, the limit with the arm's calibration unknown, the bound of the filter's assumed
    /// noise, and the constant-pose-offset bounds, with the filter's efficiency.
    Bound(estimate_tool::BoundArgs),
    /// Monte-Carlo campaigns in-process: run (or one shard of) a campaign, merge shards.
    #[command(subcommand)]
    Campaign(campaign_tool::CampaignCommand),
    /// Remove a run's shared-memory files and service directory (refused while it has live processes).
    IpcClean {
        #[command(flatten)]
        common: CommonArgs,
    },
}

fn main() -> ExitCode {
    smsnav_runtime::default_sigpipe();
    let cli = Cli::parse();
    exit_code(run(cli.command))
}

fn run(command: Command) -> Result<(), ProcessError> {
    match command {
        Command::CheckConfig { path, log_level } => {
            init_logging(&log_level)?;
            let scenario = smsnav_config::Scenario::load(&path)?;
            print!("{}", scenario.report());
            Ok(())
        }
        Command::IpcProbe(cmd) => probe::run(cmd),
        Command::Dynamics(args) => dynamics_tool::run(&args),
        Command::CameraProject(args) => camera_tool::run(&args),
        Command::Visibility(args) => visibility_tool::run(&args),
        Command::RenderFrames(args) => frames_tool::run(&args),
        Command::ImageThroughput(args) => image_bench::run(&args),
        Command::Estimate(args) => estimate_tool::run_tool(&args),
        Command::Bound(args) => estimate_tool::run_bound(&args),
        Command::Campaign(cmd) => campaign_tool::run(&cmd),
        Command::IpcClean { common } => {
            init_logging(&common.log_level)?;
            let run_id = smsnav_runtime::RunId::new(&common.run_id)?;
            let domain = smsnav_runtime::IpcDomain::new(&run_id)?;
            let removal = domain.remove()?;
            let dead = &removal.dead_nodes;
            println!(
                "run {run_id}: found {} dead node(s) ({} cleaned by iceoryx2, {} removed by force), deleted {} shared-memory file(s)",
                dead.cleaned + dead.failed.len(),
                dead.cleaned,
                dead.failed.len(),
                removal.shm_files
            );
            for f in &dead.failed {
                println!("  {f}");
            }
            Ok(())
        }
    }
}
