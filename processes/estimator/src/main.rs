//! `smsnav-estimator`: the USQUE of `smsnav_nav` behind the commands, joints and features
//! services. Thin shell: inputs through `runtime::follow_inputs` (progress = the minimum over
//! the three inputs), the filter in `nav::Estimator`, outputs published as they come: estimates
//! (propagated ones and the update's), the update's innovations, and a checkpoint, which is
//! also written to the run's directory so a restarted estimator resumes from it.
//!
//! It consumes nothing of the truth: the initial estimate is the planned initial state with the
//! scenario's seeded dispersion (`runner::initial_filter`), as in the in-process runner.

use anyhow::{Context as _, anyhow};
use clap::Parser;
use smsnav_msgs::topics::{
    CheckpointTopic, CommandsTopic, EstimateTopic, FeaturesTopic, InnovationsTopic, JointsTopic,
};
use smsnav_msgs::{
    Commands, EstimatorCheckpoint, FLAG_END_OF_RUN, Feature, FeatureFrameHeader, JointReadings,
    Source, Validate,
};
use smsnav_nav::Estimator;
use smsnav_nav::estimator::Output;
use smsnav_runtime::Producer;
use smsnav_runtime::inputs::Stream;
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_inputs, init_logging,
    load_scenario,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav-estimator",
    version,
    about = "Estimator: USQUE on base and end-effector from pixels, encoders and commands"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Start from scratch even if the run has a checkpoint (default: resume from it).
    #[arg(long)]
    fresh: bool,
}

enum In {
    Commands(Box<Commands>),
    Joints(JointReadings),
    Frame(FeatureFrameHeader, Vec<Feature>),
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

/// The checkpoint file of a run (beside the run's IPC files; removed with them).
fn checkpoint_path(ctx: &Context) -> PathBuf {
    ctx.domain.root_path().join("estimator.checkpoint")
}

fn write_checkpoint(path: &Path, cp: &EstimatorCheckpoint) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, smsnav_msgs::bytes_of(cp))
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn read_checkpoint(path: &Path) -> Option<EstimatorCheckpoint> {
    let bytes = std::fs::read(path).ok()?;
    if bytes.len() != size_of::<EstimatorCheckpoint>() {
        tracing::warn!(
            "ignoring a checkpoint of the wrong size ({} bytes)",
            bytes.len()
        );
        return None;
    }
    let cp: EstimatorCheckpoint = smsnav_msgs::from_bytes(&bytes)?;
    match cp.validate() {
        Ok(()) => Some(cp),
        Err(e) => {
            tracing::warn!("ignoring an invalid checkpoint: {e}");
            None
        }
    }
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let filter = smsnav_nav::initial::initial_filter(&scenario, 0).map_err(|e| anyhow!("{e}"))?;
    let ctx = Context::start("estimator", &args.common)?;
    let cp_path = checkpoint_path(&ctx);
    let mut estimator = match (args.fresh, read_checkpoint(&cp_path)) {
        (false, Some(cp)) => {
            tracing::info!(
                t_ns = cp.header.t_sim_ns,
                "resuming from the run's checkpoint"
            );
            Estimator::resume(filter, &cp).map_err(|e| anyhow!("resume: {e}"))?
        }
        _ => Estimator::new(filter),
    };
    let est_out = Producer::<EstimateTopic>::create(&ctx.node)?;
    let innov_out = Producer::<InnovationsTopic>::create(&ctx.node)?;
    let cp_out = Producer::<CheckpointTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Estimator)?;
    let commands = Stream::<CommandsTopic, In>::create(&ctx.node, "commands", |_, c| {
        In::Commands(Box::new(*c))
    })?;
    let joints = Stream::<JointsTopic, In>::create(&ctx.node, "joints", |_, j| In::Joints(*j))?;
    let frames = Stream::<FeaturesTopic, In>::create(&ctx.node, "features", |h, f| {
        In::Frame(*h, f.to_vec())
    })?;
    let mut outputs = Vec::new();
    let mut published = 0u64;
    // both callbacks drive the one estimator: the input handler, then the batch's poll
    let est = std::cell::RefCell::new(&mut estimator);
    let end_t = std::cell::Cell::new(None::<u64>);
    let followed = follow_inputs(
        &mut reporter,
        scenario.truth_period_ns,
        None,
        &[&commands, &joints, &frames],
        |input| {
            let mut e = est.borrow_mut();
            match input {
                In::Commands(c) => {
                    let _ = e.on_commands(&c);
                }
                In::Joints(j) => {
                    let _ = e.on_joints(&j);
                }
                In::Frame(h, f) => {
                    if h.header.flags & FLAG_END_OF_RUN != 0 {
                        end_t.set(Some(h.header.t_sim_ns));
                    }
                    e.on_frame(&h, &f);
                }
            }
            Ok(())
        },
        || {
            // a restarted consumer gets the history now, not at the next update
            est_out.connect_late_subscribers()?;
            innov_out.connect_late_subscribers()?;
            outputs.clear();
            let mut e = est.borrow_mut();
            e.poll(&mut outputs);
            if let Some(err) = e.last_error.take() {
                tracing::warn!("filter step skipped, last estimate kept: {err}");
            }
            drop(e);
            for o in outputs.drain(..) {
                match o {
                    Output::Estimate(mut m, _) => {
                        if end_t.get() == Some(m.header.t_sim_ns) {
                            m.header.flags |= FLAG_END_OF_RUN;
                        }
                        est_out.send(&m)?;
                        published += 1;
                    }
                    Output::Innovations(mut h, items) => {
                        if end_t.get() == Some(h.header.t_sim_ns) {
                            h.header.flags |= FLAG_END_OF_RUN;
                        }
                        innov_out.send_with(&h, &items)?;
                    }
                    Output::Checkpoint(cp) => {
                        cp_out.send(&cp)?;
                        write_checkpoint(&cp_path, &cp)?;
                    }
                }
            }
            Ok(None)
        },
    )?;
    let c = estimator.counters;
    println!(
        "{{\"role\":\"estimator\",\"estimates\":{published},\"commands\":{},\"joints\":{},\"frames\":{},\"features_rejected\":{},\"joints_stuck\":{},\"steps_failed\":{}}}",
        followed.streams[0].samples,
        followed.streams[1].samples,
        followed.streams[2].samples,
        c.features_rejected,
        c.joints_stuck,
        c.steps_failed
    );
    Ok(())
}
