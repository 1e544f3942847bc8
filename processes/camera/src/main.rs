//! `smsnav-camera`: projects the target's markers into both cameras at their frame rate (1 Hz
//! default) with visibility, noise and the scenario's faults, and publishes one feature frame
//! per frame time, with the truth sample's time. Thin shell: the step is
//! `smsnav_pipeline::CameraStep` (the model `smsnav_sensors::CameraRig`).

use anyhow::anyhow;
use clap::Parser;
use smsnav_msgs::Source;
use smsnav_msgs::topics::FeaturesTopic;
use smsnav_pipeline::CameraStep;
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_truth, init_logging,
    load_scenario,
};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav-camera",
    version,
    about = "Cameras: marker projection, visibility, noise, faults"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    // the arm's capsules for occlusion: the scenario's chaser.link_radius_m
    let mut step = CameraStep::new(&scenario).map_err(|e| anyhow!("camera rig: {e}"))?;
    let ctx = Context::start("camera", &args.common)?;
    let out = smsnav_runtime::Producer::<FeaturesTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Camera)?;
    let mut total = 0u64;
    let followed = follow_truth(
        &ctx.node,
        &mut reporter,
        scenario.truth_period_ns,
        scenario.n_joints,
        |t, last| {
            if let Some((header, features)) = step.on_truth(t, last).map_err(|e| anyhow!("{e}"))? {
                out.send_with(&header, features)?;
                total += features.len() as u64;
            }
            Ok(())
        },
        || Ok(out.connect_late_subscribers()?),
    )?;
    println!(
        "{{\"role\":\"camera\",\"truth\":{},\"frames\":{},\"features\":{total}}}",
        followed.samples,
        step.frames()
    );
    Ok(())
}
