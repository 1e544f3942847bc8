//! `smsnav-encoders`: reads the truth's motor angles as the joint encoders would and publishes
//! joint readings at the encoder rate (100 Hz default), with the truth sample's time.
//! Thin shell: the step is `smsnav_pipeline::EncoderStep` (the model `smsnav_sensors::Encoders`).

use anyhow::anyhow;
use clap::Parser;
use smsnav_msgs::Source;
use smsnav_msgs::topics::JointsTopic;
use smsnav_pipeline::EncoderStep;
use smsnav_runtime::Producer;
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_truth, init_logging,
    load_scenario,
};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav-encoders",
    version,
    about = "Joint encoders: truth motor angles to joint readings"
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
    let ctx = Context::start("encoders", &args.common)?;
    let out = Producer::<JointsTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Encoders)?;
    let mut step = EncoderStep::new(&scenario);
    let followed = follow_truth(
        &ctx.node,
        &mut reporter,
        scenario.truth_period_ns,
        scenario.n_joints,
        |t, last| {
            if let Some(j) = step.on_truth(t, last).map_err(|e| anyhow!("{e}"))? {
                out.send_coalesced(&j)?;
            }
            Ok(())
        },
        || {
            out.flush()?;
            Ok(out.connect_late_subscribers()?)
        },
    )?;
    println!(
        "{{\"role\":\"encoders\",\"truth\":{},\"readings\":{},\"rejected\":{}}}",
        followed.samples,
        step.readings(),
        followed.rejected
    );
    Ok(())
}
