//! IPC probe: deterministic traffic on the truth-state (fixed-size) and feature (slice) services.
//!
//! The publisher sends `count` truth samples and a feature frame every [`FRAME_EVERY`] samples
//! (and with the last one), flow-controlled by the subscribers' health reports; the last samples
//! carry `FLAG_END_OF_RUN`. The subscriber checks that every sample arrives exactly once, in
//! order, with the contents the `salt` determines, and prints a one-line JSON summary.

use anyhow::{Context as _, anyhow};
use clap::{Args, Subcommand};
use smsnav_msgs::topics::{FLOW_WINDOW_SAMPLES, FeaturesTopic, HealthTopic, TruthTopic};
use smsnav_msgs::*;
use smsnav_runtime::health::Progress;
use smsnav_runtime::{CommonArgs, Context, FlowGate, HealthReporter, ProcessError, init_logging};
use smsnav_runtime::{Consumer, Producer, Received};
use std::time::{Duration, Instant};

/// A feature frame accompanies every FRAME_EVERY-th truth sample.
pub const FRAME_EVERY: u64 = 10;
const TRUTH_PERIOD_NS: u64 = 10_000_000;
const POLL: Duration = Duration::from_millis(100);

#[derive(Subcommand)]
pub enum ProbeCommand {
    /// Publish `count` truth samples and their feature frames.
    Publish(PublishArgs),
    /// Receive and check what a publisher with the same count and salt sends.
    Subscribe(SubscribeArgs),
    /// Consume the camera's feature frames and the encoders' joint readings of a run, check them
    /// (valid, in order, at their rates, until the end of the run) and print a digest of every
    /// value (same seed ⇒ same digest).
    Sensors(SensorsArgs),
    /// Consume the estimator's estimates of a run until the end of the run and print their
    /// number and a digest of every field (the in-process runner computes the same digest).
    Estimates(SensorsArgs),
    /// Consume a running truth process's state and commands like a pipeline process would
    /// (reporting progress for flow control) and check them: every sample once, in order, at
    /// the scenario's period, valid; until the end of the run.
    Tap(TapArgs),
}

#[derive(Args)]
pub struct SensorsArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Give up after this long, s.
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,
}

#[derive(Args)]
pub struct TapArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Sleep this long per truth sample (a slow consumer), ms.
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Give up after this long, s.
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,
    /// Join a run in progress (e.g. after a restart): the first sample received (from the
    /// service history) starts the check instead of sample 0.
    #[arg(long)]
    pub resume: bool,
}

#[derive(Args)]
pub struct Traffic {
    /// Number of truth samples.
    #[arg(long, default_value_t = 10_000)]
    pub count: u64,
    /// Tag mixed into every value, so traffic of another run would be detected.
    #[arg(long, default_value_t = 0)]
    pub salt: u64,
    /// Give up after this many seconds, s.
    #[arg(long, default_value_t = 60.0)]
    pub timeout_s: f64,
}

#[derive(Args)]
pub struct PublishArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(flatten)]
    pub traffic: Traffic,
    /// Wait until this many subscribers report ready before sending.
    #[arg(long, default_value_t = 1)]
    pub consumers: usize,
    /// A subscriber silent for this long is dropped from flow control, s.
    #[arg(long, default_value_t = 2.0)]
    pub grace_s: f64,
}

#[derive(Args)]
pub struct SubscribeArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(flatten)]
    pub traffic: Traffic,
}

/// The truth sample number `seq` of traffic `salt`.
pub fn truth_sample(seq: u64, salt: u64, last: bool) -> TruthState {
    let s = seq as f64;
    let tag = salt as f64;
    let unit = [0.0, 0.0, 0.0, 1.0];
    let body = |k: f64| BodyState {
        r_lvlh_m: [s, tag, k],
        v_lvlh_m_s: [-s, k, tag],
        q_lvlh_from_body_xyzw: unit,
        omega_body_rad_s: [1e-3 * s, k, 0.0],
    };
    let mut header = Header::new(Source::Probe, seq, seq * TRUTH_PERIOD_NS);
    if last {
        header.flags |= FLAG_END_OF_RUN;
    }
    let mut t = TruthState {
        header,
        base: body(1.0),
        ee: body(2.0),
        q_lvlh_from_cam_xyzw: [unit; N_CAMERAS],
        q_lvlh_from_target_xyzw: unit,
        sun_dir_lvlh: [0.0, 0.0, 1.0],
        n_joints: 7,
        ..TruthState::default()
    };
    for j in 0..7 {
        t.q_link_rad[j] = s + j as f64 + tag;
        t.q_motor_rad[j] = 100.0 * t.q_link_rad[j];
    }
    t
}

/// Whether truth sample `seq` of `count` is accompanied by a feature frame.
pub fn has_frame(seq: u64, count: u64) -> bool {
    seq.is_multiple_of(FRAME_EVERY) || seq + 1 == count
}

/// The feature frame number `frame` (sent with truth sample `seq`) of traffic `salt`;
/// 0–16 features, so empty slices are exercised too.
pub fn frame_sample(
    frame: u64,
    seq: u64,
    salt: u64,
    last: bool,
) -> (FeatureFrameHeader, Vec<Feature>) {
    let n = (frame % 17) as usize;
    let mut header = Header::new(Source::Probe, frame, seq * TRUTH_PERIOD_NS);
    if last {
        header.flags |= FLAG_END_OF_RUN;
    }
    let features = (0..n)
        .map(|k| Feature {
            camera: (k % N_CAMERAS) as u32,
            marker_id: ((frame + k as u64) % 8) as u32,
            u_px: (frame * 3 + k as u64) as f64 + 0.25,
            v_px: salt as f64 + k as f64 * 0.5,
            cov_px2: [0.0; 3],
        })
        .collect();
    (
        FeatureFrameHeader {
            header,
            n_features: n as u32,
            camera_mask: 0b11,
        },
        features,
    )
}

pub fn run(cmd: ProbeCommand) -> Result<(), ProcessError> {
    match cmd {
        ProbeCommand::Publish(a) => {
            init_logging(&a.common.log_level)?;
            publish(&a)
        }
        ProbeCommand::Subscribe(a) => {
            init_logging(&a.common.log_level)?;
            subscribe(&a)
        }
        ProbeCommand::Tap(a) => {
            init_logging(&a.common.log_level)?;
            tap(&a)
        }
        ProbeCommand::Estimates(a) => {
            init_logging(&a.common.log_level)?;
            estimates(&a)
        }
        ProbeCommand::Sensors(a) => {
            init_logging(&a.common.log_level)?;
            sensors(&a)
        }
    }
}

fn check_timeout(t: &Traffic) -> Result<Duration, ProcessError> {
    if !(t.timeout_s.is_finite() && t.timeout_s > 0.0 && t.timeout_s <= 86_400.0) {
        return Err(ProcessError::BadInput(format!(
            "--timeout-s = {}: allowed (0, 86400]",
            t.timeout_s
        )));
    }
    if t.count == 0 {
        return Err(ProcessError::BadInput("--count = 0: allowed >= 1".into()));
    }
    Ok(Duration::from_secs_f64(t.timeout_s))
}

fn publish(a: &PublishArgs) -> Result<(), ProcessError> {
    let timeout = check_timeout(&a.traffic)?;
    if !(a.grace_s.is_finite() && a.grace_s > 0.0 && a.grace_s <= 3600.0) {
        return Err(ProcessError::BadInput(format!(
            "--grace-s = {}: allowed (0, 3600]",
            a.grace_s
        )));
    }
    let ctx = Context::start("probe-publisher", &a.common)?;
    let truth = Producer::<TruthTopic>::create(&ctx.node)?;
    let frames = Producer::<FeaturesTopic>::create(&ctx.node)?;
    let health_in = Consumer::<HealthTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Probe)?;
    smsnav_runtime::with_waiter(&[health_in.listener()], |wait| {
        let mut gate = FlowGate::new(FLOW_WINDOW_SAMPLES, Duration::from_secs_f64(a.grace_s));
        let me = std::process::id();
        let deadline = Instant::now() + timeout;
        let (count, salt) = (a.traffic.count, a.traffic.salt);

        // Pumps health reports into the gate, waiting at most POLL for one to arrive.
        let mut pump = |gate: &mut FlowGate| -> Result<(), ProcessError> {
            wait(POLL)?;
            health_in.drain_wakeups()?;
            while let Some(r) = health_in.try_recv()? {
                match r {
                    Received::Valid(s) if s.payload().pid != me => {
                        gate.observe(s.payload(), Instant::now())
                    }
                    Received::Valid(_) => {}
                    Received::Invalid(e) => tracing::warn!("rejected health report: {e}"),
                }
            }
            if smsnav_runtime::shutdown_requested() {
                return Err(anyhow!("interrupted by a termination signal").into());
            }
            if Instant::now() > deadline {
                return Err(anyhow!("timed out after {:.1} s", timeout.as_secs_f64()).into());
            }
            Ok(())
        };

        reporter.report(HealthState::Ready, Progress::NONE)?;
        while gate.live(Instant::now()) < a.consumers {
            pump(&mut gate).context("waiting for subscribers")?;
        }
        tracing::info!(subscribers = gate.live(Instant::now()), count, "publishing");
        let mut frame = 0u64;
        for seq in 0..count {
            while let smsnav_runtime::flow::Verdict::Wait { .. } = gate.verdict(seq, Instant::now())
            {
                pump(&mut gate)?;
            }
            let last = seq + 1 == count;
            truth.send(&truth_sample(seq, salt, last))?;
            if has_frame(seq, count) {
                let (h, f) = frame_sample(frame, seq, salt, last);
                frames.send_with(&h, &f)?;
                frame += 1;
            }
            if seq % 1000 == 0 {
                let p = Progress {
                    t_ns: seq * TRUTH_PERIOD_NS,
                    seq: Some(seq),
                    received: 0,
                    rejected: 0,
                };
                reporter.report(HealthState::Running, p)?;
            }
        }
        let p = Progress {
            t_ns: (count - 1) * TRUTH_PERIOD_NS,
            seq: Some(count - 1),
            received: 0,
            rejected: 0,
        };
        reporter.report(HealthState::Finished, p)?;
        // Stay until every live subscriber has consumed the end of the run (or left), so nothing is
        // lost when this node goes away.
        while gate.live(Instant::now()) > 0 {
            pump(&mut gate).context("waiting for subscribers to finish")?;
        }
        println!("{{\"role\":\"publisher\",\"truth\":{count},\"frames\":{frame}}}");
        Ok(())
    })
}

#[derive(Default)]
struct Check {
    truth: u64,
    frames: u64,
    features: u64,
    errors: Vec<String>,
    truth_end: bool,
    frames_end: bool,
}

impl Check {
    fn error(&mut self, msg: String) {
        if self.errors.len() < 20 {
            self.errors.push(msg);
        } else if self.errors.len() == 20 {
            self.errors.push("…".into());
        }
    }
}

fn subscribe(a: &SubscribeArgs) -> Result<(), ProcessError> {
    let timeout = check_timeout(&a.traffic)?;
    let ctx = Context::start("probe-subscriber", &a.common)?;
    let truth_in = Consumer::<TruthTopic>::create(&ctx.node)?;
    let frames_in = Consumer::<FeaturesTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Probe)?;
    let (count, salt) = (a.traffic.count, a.traffic.salt);
    let deadline = Instant::now() + timeout;
    let mut c = Check::default();
    reporter.report(HealthState::Ready, Progress::NONE)?;

    let listeners = [truth_in.listener(), frames_in.listener()];
    let outcome = smsnav_runtime::with_waiter(&listeners, |wait| {
        Ok(loop {
            wait(POLL)?;
            truth_in.drain_wakeups()?;
            frames_in.drain_wakeups()?;
            while let Some(r) = truth_in.try_recv()? {
                match r {
                    Received::Valid(s) => {
                        let got = s.payload();
                        let expected = truth_sample(c.truth, salt, c.truth + 1 == count);
                        if *got != expected {
                            c.error(format!(
                                "truth #{}: got seq {} with other contents",
                                c.truth, got.header.seq
                            ));
                        }
                        c.truth_end |= got.header.flags & FLAG_END_OF_RUN != 0;
                        c.truth += 1;
                    }
                    Received::Invalid(e) => c.error(format!("invalid truth sample: {e}")),
                }
            }
            while let Some(r) = frames_in.try_recv()? {
                match r {
                    Received::Valid(s) => {
                        let (h, items) = (&s.user_header().header, s.payload());
                        let seq = h.header.t_sim_ns / TRUTH_PERIOD_NS;
                        let last = seq + 1 == count;
                        let (eh, ef) = frame_sample(c.frames, seq, salt, last);
                        if *h != eh || items != ef.as_slice() || !has_frame(seq, count) {
                            c.error(format!(
                                "frame #{}: got frame seq {} with other contents",
                                c.frames, h.header.seq
                            ));
                        }
                        c.frames_end |= h.header.flags & FLAG_END_OF_RUN != 0;
                        c.features += items.len() as u64;
                        c.frames += 1;
                    }
                    Received::Invalid(e) => c.error(format!("invalid feature frame: {e}")),
                }
            }
            let progress = Progress {
                t_ns: c.truth.saturating_sub(1) * TRUTH_PERIOD_NS,
                seq: c.truth.checked_sub(1),
                received: truth_in.received() + frames_in.received(),
                rejected: truth_in.rejected() + frames_in.rejected(),
            };
            if c.truth_end && c.frames_end {
                reporter.report(HealthState::Finished, progress)?;
                break Ok(());
            }
            reporter.report(HealthState::Running, progress)?;
            if smsnav_runtime::shutdown_requested() {
                reporter.report(HealthState::Failed, progress)?;
                break Err(anyhow!(
                    "interrupted by a termination signal after {} truth samples",
                    c.truth
                ));
            }
            if Instant::now() > deadline {
                reporter.report(HealthState::Failed, progress)?;
                break Err(anyhow!(
                    "timed out after {:.1} s with {} of {count} truth samples",
                    timeout.as_secs_f64(),
                    c.truth
                ));
            }
        })
    })?;
    let expected_frames = (0..count).filter(|s| has_frame(*s, count)).count() as u64;
    println!(
        "{{\"role\":\"subscriber\",\"truth\":{},\"frames\":{},\"features\":{},\"expected_truth\":{count},\"expected_frames\":{expected_frames},\"errors\":{}}}",
        c.truth,
        c.frames,
        c.features,
        c.errors.len()
    );
    for e in &c.errors {
        eprintln!("mismatch: {e}");
    }
    outcome?;
    if !c.errors.is_empty() || c.truth != count || c.frames != expected_frames {
        return Err(anyhow!(
            "transport check failed: {} error(s), {}/{count} truth samples, {}/{expected_frames} frames",
            c.errors.len(),
            c.truth,
            c.frames
        )
        .into());
    }
    Ok(())
}

enum TapIn {
    Truth(smsnav_msgs::Header, [f64; 3]),
    Commands(smsnav_msgs::Header),
}

fn tap(a: &TapArgs) -> Result<(), ProcessError> {
    use smsnav_msgs::topics::CommandsTopic;
    use smsnav_runtime::inputs::Stream;
    if !(a.delay_ms.is_finite() && (0.0..=1000.0).contains(&a.delay_ms)) {
        return Err(ProcessError::BadInput(format!(
            "--delay-ms = {}: allowed [0, 1000]",
            a.delay_ms
        )));
    }
    let (scenario, timeout, ctx) = start_probe(&a.common, a.timeout_s, "probe-tap")?;
    let period = scenario.truth_period_ns;
    let expected = scenario.duration_ns / period + 1;
    let truth_in = Stream::<TruthTopic, TapIn>::create(&ctx.node, "truth", |_, t| {
        TapIn::Truth(t.header, t.base.r_lvlh_m)
    })?;
    let commands_in = Stream::<CommandsTopic, TapIn>::create(&ctx.node, "commands", |_, c| {
        TapIn::Commands(c.header)
    })?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Probe)?;
    // `truth`/`commands` are the next expected sequence numbers; `first` the first one checked
    let (mut truth, mut commands, mut errors) = (0u64, 0u64, Vec::<String>::new());
    let mut first: Option<u64> = None;
    let mut min_range = f64::INFINITY;
    // the follower reports the minimum progress over both inputs, so flow control protects
    // every input (the tap's first version reported truth only and lost commands)
    let outcome = smsnav_runtime::follow_inputs(
        &mut reporter,
        period,
        Some(Instant::now() + timeout),
        &[&truth_in, &commands_in],
        |input| {
            match input {
                TapIn::Truth(h, r) => {
                    if first.is_none() {
                        first = Some(if a.resume { h.seq } else { 0 });
                        truth = first.unwrap_or(0);
                        commands = commands.max(truth);
                    }
                    if h.seq != truth || h.t_sim_ns != truth * period {
                        errors.push(format!(
                            "truth #{truth}: seq {} at {} ns",
                            h.seq, h.t_sim_ns
                        ));
                    }
                    min_range = min_range.min((r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt());
                    truth += 1;
                    if a.delay_ms > 0.0 {
                        std::thread::sleep(Duration::from_secs_f64(a.delay_ms * 1e-3));
                    }
                    if truth.is_multiple_of(100) && commands >= truth - 1 {
                        println!("progress {}", truth - 1);
                    }
                }
                TapIn::Commands(h) => {
                    if first.is_none() && a.resume {
                        first = Some(h.seq);
                        truth = h.seq;
                        commands = h.seq;
                    }
                    if h.seq != commands {
                        errors.push(format!("commands #{commands}: seq {}", h.seq));
                    }
                    commands += 1;
                }
            }
            Ok(())
        },
        || Ok(None),
    );
    let first_seq = first.unwrap_or(0);
    let (received_truth, received_commands) = (
        truth.saturating_sub(first_seq),
        commands.saturating_sub(first_seq),
    );
    let expected = expected - first_seq;
    println!(
        "{{\"role\":\"tap\",\"first_seq\":{first_seq},\"truth\":{received_truth},\"commands\":{received_commands},\"expected\":{expected},\"errors\":{},\"min_range_m\":{min_range:.3}}}",
        errors.len()
    );
    for e in errors.iter().take(20) {
        eprintln!("mismatch: {e}");
    }
    outcome?;
    if !errors.is_empty() || received_truth != expected || received_commands != expected {
        return Err(anyhow!(
            "tap: {} error(s), {truth}/{expected} truth samples, {commands}/{expected} commands",
            errors.len()
        )
        .into());
    }
    Ok(())
}

/// What every stream-checking probe starts with: the scenario, its timeout and its node.
fn start_probe(
    common: &CommonArgs,
    timeout_s: f64,
    node_name: &str,
) -> Result<(smsnav_config::Scenario, Duration, Context), ProcessError> {
    let scenario = smsnav_runtime::load_scenario(common)?;
    let timeout = check_timeout(&Traffic {
        count: 1,
        salt: 0,
        timeout_s,
    })?;
    Ok((scenario, timeout, Context::start(node_name, common)?))
}

enum SensorIn {
    Joints(smsnav_msgs::JointReadings),
    Frame(smsnav_msgs::FeatureFrameHeader, Vec<smsnav_msgs::Feature>),
}

fn sensors(a: &SensorsArgs) -> Result<(), ProcessError> {
    use smsnav_msgs::topics::JointsTopic;
    use smsnav_runtime::inputs::Stream;
    let (scenario, timeout, ctx) = start_probe(&a.common, a.timeout_s, "probe-sensors")?;
    let (enc_period, cam_period) = (scenario.encoder_period_ns, scenario.camera_period_ns);
    let joints_in =
        Stream::<JointsTopic, SensorIn>::create(&ctx.node, "joints", |_, j| SensorIn::Joints(*j))?;
    let frames_in = Stream::<FeaturesTopic, SensorIn>::create(&ctx.node, "features", |h, f| {
        SensorIn::Frame(*h, f.to_vec())
    })?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Probe)?;
    // every field of both streams, as the in-process runs compute it (tests compare them)
    let mut digest = smsnav_pipeline::SensorDigest::default();
    let (mut joints, mut frames, mut features, mut nan) = (0u64, 0u64, 0u64, 0u64);
    let (mut next_frame, mut missed_frames) = (0u64, 0u64);
    // which cameras and which time span the unusable features came from
    let (mut unusable_cameras, mut unusable_t_ns) = (0u64, (u64::MAX, 0u64));
    let mut errors: Vec<String> = Vec::new();
    let outcome = smsnav_runtime::follow_inputs(
        &mut reporter,
        scenario.truth_period_ns,
        Some(Instant::now() + timeout),
        &[&joints_in, &frames_in],
        |input| {
            match input {
                SensorIn::Joints(j) => {
                    if j.header.seq != joints || j.header.t_sim_ns != joints * enc_period {
                        errors.push(format!(
                            "joints #{joints}: seq {} at {} ns",
                            j.header.seq, j.header.t_sim_ns
                        ));
                    }
                    digest.add_joints(&j);
                    joints += 1;
                }
                SensorIn::Frame(h, items) => {
                    let t = h.header.t_sim_ns;
                    let last = h.header.flags & FLAG_END_OF_RUN != 0;
                    // a frame may be missing (an image frame refused for its header), never
                    // out of order
                    if h.header.seq < next_frame
                        || (!cam_period.iter().any(|p| t % p == 0) && !last)
                    {
                        errors.push(format!("frame #{frames}: seq {} at {t} ns", h.header.seq));
                    }
                    missed_frames += h.header.seq.saturating_sub(next_frame);
                    next_frame = h.header.seq + 1;
                    digest.add_frame(&h, &items);
                    for f in items.iter().filter(|f| f.check().is_err()) {
                        nan += 1;
                        unusable_cameras |= 1u64 << f.camera.min(63);
                        unusable_t_ns = (unusable_t_ns.0.min(t), unusable_t_ns.1.max(t));
                    }
                    features += items.len() as u64;
                    frames += 1;
                }
            }
            Ok(())
        },
        || Ok(None),
    );
    let digest = digest.value();
    println!(
        "{{\"role\":\"sensors\",\"joints\":{joints},\"frames\":{frames},\"missed_frames\":{missed_frames},\"features\":{features},\"unusable_features\":{nan},\"unusable_camera_mask\":{unusable_cameras},\"unusable_first_t_ns\":{},\"unusable_last_t_ns\":{},\"errors\":{},\"digest\":\"{digest:016x}\"}}",
        if nan > 0 { unusable_t_ns.0 } else { 0 },
        unusable_t_ns.1,
        errors.len()
    );
    for e in errors.iter().take(20) {
        eprintln!("mismatch: {e}");
    }
    outcome?;
    if !errors.is_empty() {
        return Err(anyhow!("sensor check: {} error(s)", errors.len()).into());
    }
    Ok(())
}

fn estimates(a: &SensorsArgs) -> Result<(), ProcessError> {
    use smsnav_msgs::topics::EstimateTopic;
    use smsnav_runtime::inputs::Stream;
    let (scenario, timeout, ctx) = start_probe(&a.common, a.timeout_s, "probe-estimates")?;
    let input =
        Stream::<EstimateTopic, smsnav_msgs::Estimate>::create(&ctx.node, "estimates", |_, e| *e)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Probe)?;
    let mut digest = smsnav_pipeline::EstimateDigest::default();
    let (mut n, mut updates, mut last_t) = (0u64, 0u64, 0u64);
    let outcome = smsnav_runtime::follow_inputs(
        &mut reporter,
        scenario.truth_period_ns,
        Some(Instant::now() + timeout),
        &[&input],
        |e| {
            digest.add(&e);
            n += 1;
            updates += (e.flags & smsnav_msgs::EST_FLAG_UPDATED != 0) as u64;
            last_t = e.header.t_sim_ns;
            Ok(())
        },
        || Ok(None),
    );
    println!(
        "{{\"role\":\"estimates\",\"estimates\":{n},\"updates\":{updates},\"last_t_ns\":{last_t},\"digest\":\"{:016x}\"}}",
        digest.value()
    );
    outcome.map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_traffic_is_valid_and_salted() {
        let a = truth_sample(5, 1, false);
        assert_eq!(a.validate(), Ok(()));
        assert_ne!(a, truth_sample(5, 2, false));
        assert_eq!(truth_sample(9, 0, true).header.flags, FLAG_END_OF_RUN);
        let (h, f) = frame_sample(3, 30, 7, false);
        assert_eq!(
            smsnav_msgs::validate::validate_feature_frame(&h, &f),
            Ok(())
        );
        assert!(f.iter().all(|x| x.check().is_ok()));
        assert_eq!(frame_sample(17, 170, 0, false).1.len(), 0);
        assert_eq!((0..25).filter(|s| has_frame(*s, 25)).count(), 4);
    }
}
