//! `smsnav-logger`: every run as a Rerun recording and a summary. Thin shell: inputs through
//! `runtime::follow_inputs` (truth, commands, joints, features, estimates and innovations —
//! and with the image chain the previews — pace it; health is auxiliary), everything else in `recording::session::Session` (the evaluation
//! of `runner::evaluate`, the layout of `recording::Recorder`, the durability of
//! `recording::journal`).
//!
//! Output, in `<output dir>/<run id>/`: `run.rrd` (and `run.<k>.rrd` after restarts: the same
//! recording id, so `rerun <dir>/*.rrd` opens them together), `summary.json` and `summary.txt`
//! at the end of the run, and the logger's own `logger.commit` / `logger.journal`.
//!
//! Progress reported to truth's flow control is the committed progress (flushed to the
//! segment, the journal and the commit record), so a SIGKILL never loses what a restart cannot
//! get back from the publishers' history.

use clap::Parser;
use smsnav_config::SensorPipeline;
use smsnav_msgs::topics::{
    CommandsTopic, EstimateTopic, FeaturesTopic, HealthTopic, InnovationsTopic, JointsTopic,
    PreviewsTopic, TruthTopic,
};
use smsnav_msgs::{
    Commands, Estimate, Feature, FeatureFrameHeader, Health, Innovation, InnovationHeader,
    JointReadings, PreviewHeader, Source, TruthState,
};
use smsnav_recording::session::{Session, SessionError};
use smsnav_runtime::inputs::{Auxiliary, InputStream, Stream};
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_inputs, init_logging,
    load_scenario,
};
use std::cell::RefCell;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "smsnav-logger",
    version,
    about = "Logger: the run as a Rerun recording (run.rrd) and a summary (summary.json, summary.txt)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Directory of the run directories (default: the scenario's run.output_dir); the
    /// recording goes to <output-dir>/<run-id>/.
    #[arg(long)]
    output_dir: Option<PathBuf>,
    /// Commit (flush the recording, the journal and the commit record) at least this often,
    /// wall-clock s, in [0.01, 1]; a killed logger loses nothing older than this from its
    /// files.
    #[arg(long, default_value_t = 1.0)]
    flush_interval_s: f64,
}

enum In {
    Truth(Box<TruthState>),
    Commands(Box<Commands>),
    Joints(JointReadings),
    Frame(FeatureFrameHeader, Vec<Feature>),
    Estimate(Box<Estimate>),
    Innovations(InnovationHeader, Vec<Innovation>),
    Preview(PreviewHeader, Vec<u8>),
    Health(Health),
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn err(e: SessionError) -> ProcessError {
    match e {
        SessionError::Finished(_) => ProcessError::BadInput(e.to_string()),
        // a restart would meet the same full disk
        SessionError::NoSpace { .. } => ProcessError::Environment(e.to_string()),
        other => ProcessError::Runtime(other.into()),
    }
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let fi = args.flush_interval_s;
    if !(fi.is_finite() && (0.01..=1.0).contains(&fi)) {
        return Err(ProcessError::BadInput(format!(
            "--flush-interval-s = {fi}: allowed [0.01, 1]"
        )));
    }
    let ctx = Context::start("logger", &args.common)?;
    let out_root = args
        .output_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(&scenario.file.run.output_dir));
    let dir = out_root.join(&args.common.run_id);
    let session = Session::open(
        &dir,
        &args.common.run_id,
        &scenario,
        Duration::from_secs_f64(fi),
    )
    .map_err(err)?;
    tracing::info!("recording to {}", session.segment().display());
    let mut reporter = HealthReporter::create(&ctx.node, Source::Logger)?;
    let truth =
        Stream::<TruthTopic, In>::create(&ctx.node, "truth", |_, s| In::Truth(Box::new(*s)))?;
    let commands = Stream::<CommandsTopic, In>::create(&ctx.node, "commands", |_, c| {
        In::Commands(Box::new(*c))
    })?;
    let joints = Stream::<JointsTopic, In>::create(&ctx.node, "joints", |_, j| In::Joints(*j))?;
    let frames = Stream::<FeaturesTopic, In>::create(&ctx.node, "features", |h, f| {
        In::Frame(*h, f.to_vec())
    })?;
    let estimates = Stream::<EstimateTopic, In>::create(&ctx.node, "estimates", |_, e| {
        In::Estimate(Box::new(*e))
    })?;
    let innovations = Stream::<InnovationsTopic, In>::create(&ctx.node, "innovations", |h, i| {
        In::Innovations(*h, i.to_vec())
    })?;
    // the image chain's previews pace the logger too (they end with the run's last frame)
    let previews = (scenario.file.sensors.pipeline == SensorPipeline::Images)
        .then(|| {
            Stream::<PreviewsTopic, In>::create(&ctx.node, "previews", |h, b| {
                In::Preview(*h, b.to_vec())
            })
        })
        .transpose()?;
    let health = Auxiliary::<HealthTopic, In>::create(&ctx.node, |_, h| In::Health(*h))?;
    let mut pacing: Vec<&dyn InputStream<In>> = vec![
        &truth,
        &commands,
        &joints,
        &frames,
        &estimates,
        &innovations,
    ];
    if let Some(p) = &previews {
        pacing.push(p);
    }
    let mut inputs = pacing.clone();
    inputs.push(&health);
    let wall0 = Instant::now();
    let session = RefCell::new(session);
    let followed = follow_inputs(
        &mut reporter,
        scenario.truth_period_ns,
        None,
        &inputs,
        |input| {
            let mut s = session.borrow_mut();
            match input {
                In::Truth(ts) => s.on_truth(&ts),
                In::Commands(c) => s.on_commands(&c),
                In::Joints(j) => {
                    s.on_joints(&j);
                    Ok(())
                }
                In::Frame(h, f) => s.on_frame(&h, &f),
                In::Estimate(e) => s.on_estimate(&e),
                In::Innovations(h, items) => s.on_innovations(&h, &items),
                In::Preview(h, jpeg) => s.on_preview(&h, &jpeg),
                In::Health(h) => s.on_health(&h),
            }
            .map_err(err)
        },
        || {
            let consumed = pacing
                .iter()
                .map(|s| s.last_t_ns())
                .collect::<Option<Vec<u64>>>()
                .and_then(|v| v.into_iter().min());
            let committed = session.borrow_mut().after_batch(consumed).map_err(err)?;
            Ok(Some(committed))
        },
    );
    let session = session.into_inner();
    let followed = match followed {
        Ok(f) => f,
        Err(e) => {
            // interrupted (SIGTERM) or failed: commit what is there, close the segment with
            // its footer; the run stays open for a restarted logger
            if let Err(c) = session.close() {
                tracing::warn!("closing the segment: {c}");
            }
            return Err(e);
        }
    };
    let done = session.finish().map_err(err)?;
    let samples: u64 = followed.streams.iter().map(|s| s.samples).sum();
    let wall = wall0.elapsed().as_secs_f64();
    println!(
        "{{\"role\":\"logger\",\"rows\":{},\"samples\":{samples},\"segments\":{},\"rrd_bytes\":{},\"wall_s\":{wall:.3},\"samples_per_s\":{:.0},\"dir\":\"{}\"}}",
        done.rows,
        done.segments.len(),
        done.bytes,
        samples as f64 / wall.max(1e-9),
        dir.display()
    );
    Ok(())
}
