//! `smsnav-render`: the image chain's truth side (`sensors.pipeline = "images"`). At each frame
//! time of either camera it renders both cameras' 8-bit images of the truth sample straight
//! into a loaned iceoryx2 sample (no copy) with the frame header, and publishes it on
//! `ImagesTopic` for `smsnav-features`. Thin shell: the step is
//! `smsnav_pipeline::images::RenderStep` (the renderer `smsnav_render::Renderer`).
//!
//! Flow: the topic holds two megabyte frames a subscriber, so a frame goes out only once the
//! extractor has handled all but the last one sent (`runtime::InFlight`, on its health
//! reports); the topic's history holds those two, so a restarted extractor loses none. An
//! extractor silent for half the health deadline is no longer waited for.

use anyhow::anyhow;
use clap::Parser;
use smsnav_msgs::topics::ImagesTopic;
use smsnav_msgs::{ServiceSpec, Source, Topic};
use smsnav_pipeline::images::RenderStep;
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, InFlight, ProcessError, Producer, exit_code, follow_truth,
    init_logging, load_scenario,
};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "smsnav-render",
    version,
    about = "Image chain: both cameras' images rendered from the truth into shared memory"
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
    let mut step = RenderStep::new(&scenario).map_err(|e| anyhow!("renderer: {e}"))?;
    let ctx = Context::start("render", &args.common)?;
    let out = Producer::<ImagesTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Render)?;
    const SPEC: ServiceSpec = ImagesTopic::SPEC;
    let grace = Duration::from_secs_f64(scenario.file.supervisor.health_deadline_s / 2.0);
    let mut inflight =
        InFlight::create(&ctx.node, Source::Features, SPEC.subscriber_buffer, grace)?;
    let (mut frames, mut bytes) = (0u64, 0u64);
    let period = scenario.truth_period_ns.max(1);
    let followed = follow_truth(
        &ctx.node,
        &mut reporter,
        scenario.truth_period_ns,
        scenario.n_joints,
        |t, last| {
            let Some(header) = step.due(t, last) else {
                return Ok(());
            };
            inflight.admit(header.header.t_sim_ns / period)?;
            let len = header.payload_len();
            out.send_in_place(&step.published(&header), len, |buf| {
                step.render(t, &header, buf)
            })?
            .map_err(|e| anyhow!("{e}"))?;
            frames += 1;
            bytes += len as u64;
            Ok(())
        },
        || Ok(out.connect_late_subscribers()?),
    )?;
    let timing = step.timing();
    let (m0, x0) = timing.ms(0);
    let (m1, x1) = timing.ms(1);
    println!(
        "{{\"role\":\"render\",\"truth\":{},\"frames\":{frames},\"bytes\":{bytes},\"render_ms\":[{m0:.2},{m1:.2}],\"longest_ms\":[{x0:.2},{x1:.2}],\"max_flow_wait_s\":{:.3}}}",
        followed.samples,
        inflight.max_wait.as_secs_f64()
    );
    Ok(())
}
