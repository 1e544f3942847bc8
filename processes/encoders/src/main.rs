//! `smsnav-encoders`: reads the truth's motor angles as the joint encoders would and publishes
//! joint readings at the encoder rate (100 Hz default), with the truth sample's time.
//! Thin shell: the model is `smsnav_sensors::Encoders`.

use clap::Parser;
use smsnav_msgs::topics::JointsTopic;
use smsnav_msgs::{FLAG_END_OF_RUN, Header, JointReadings, MAX_JOINTS, Producer, Source};
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_truth, init_logging,
    load_scenario,
};
use smsnav_sensors::Encoders;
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
    let mut encoders = Encoders::new(&scenario);
    let period = scenario.encoder_period_ns;
    let mut seq = 0u64;
    let followed = follow_truth(&ctx.node, &mut reporter, |t, last| {
        let t_ns = t.header.t_sim_ns;
        if !t_ns.is_multiple_of(period) && !last {
            return Ok(());
        }
        let n = t.n_joints as usize;
        let r = encoders.read(t_ns / period, t_ns, &t.q_motor_rad[..n]);
        let mut j = JointReadings {
            header: Header::new(Source::Encoders, seq, t_ns),
            n_joints: n as u32,
            valid_mask: ((1u64 << n) - 1) as u32,
            counts: [0; MAX_JOINTS],
            q_link_rad: [0.0; MAX_JOINTS],
            qd_link_rad_s: [0.0; MAX_JOINTS],
        };
        if last {
            j.header.flags |= FLAG_END_OF_RUN;
        }
        j.counts[..n].copy_from_slice(&r.counts);
        j.q_link_rad[..n].copy_from_slice(&r.q_link_rad);
        j.qd_link_rad_s[..n].copy_from_slice(&r.qd_link_rad_s);
        out.send(&j)?;
        seq += 1;
        Ok(())
    })?;
    println!(
        "{{\"role\":\"encoders\",\"truth\":{},\"readings\":{seq},\"rejected\":{}}}",
        followed.samples, followed.rejected
    );
    Ok(())
}
