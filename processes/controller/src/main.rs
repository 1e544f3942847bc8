//! `smsnav-controller`: the flight software's guidance and control (`gnc::Controller`) behind the
//! commands service: one `Commands` per truth period, from the plan (open loop) or from the
//! plan and the published estimates (closed loop). It consumes nothing of the truth.
//!
//! Determinism: an estimate is used from the first tick after its frame's time plus the
//! compute latency, so before computing tick `k` the controller waits until the estimator's
//! progress (its health report: every input consumed and every frame processed up to that
//! time) covers the last frame before `t_k − latency`. The same estimates are then used at the
//! same ticks as in the in-process loop, bit for bit. If the estimator falls silent (no health
//! report for `--estimator-silence-s` of wall time: dead, hung or restarting) the controller
//! flies on without it — its silence deadline in simulated time then takes it to hold — and
//! uses what a restarted estimator publishes from the tick it arrives.
//!
//! Open loop it runs at most `CONTROL_WINDOW_SAMPLES` ahead of the truth (its consumers'
//! history covers that). Every estimate it observes is journaled with its tick
//! (`<root>/controller.journal`), so a restarted controller replays its predecessor exactly and
//! publishes from the first tick a consumer still needs.

use anyhow::{Context as _, anyhow};
use clap::Parser;
use smsnav_config::ControlMode;
use smsnav_gnc::{Controller, NavSample};
use smsnav_msgs::topics::{
    CONTROL_WINDOW_SAMPLES, CommandsTopic, EstimateTopic, HealthTopic, TRUTH_SNAPSHOT_SAMPLES,
};
use smsnav_msgs::{Estimate, FLAG_END_OF_RUN, FLAG_RESTARTED, HealthState, Source};
use smsnav_runtime::health::Progress;
use smsnav_runtime::{
    CommonArgs, Context, FlowGate, HealthReporter, ProcessError, duration_arg, exit_code,
    init_logging, load_scenario, shutdown_requested, with_waiter,
};
use smsnav_runtime::{Consumer, Producer, Received};
use std::process::ExitCode;

mod inputs;
use inputs::{Seen, last_frame_before, open_journal, progress};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "smsnav-controller",
    version,
    about = "Flight software: guidance and control, open loop or closed on the estimates"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Fly on without the estimator after this long without a health report from it, s of
    /// wall time (it is dead, hung or restarting).
    #[arg(long, default_value_t = 3.0)]
    estimator_silence_s: f64,
    /// A consumer silent for this long no longer holds the controller back, s.
    #[arg(long, default_value_t = 5.0)]
    grace_s: f64,
    /// Give up waiting for the truth to appear after this long, s.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
    /// Start from scratch even if the run has a journal (default: resume from it).
    #[arg(long)]
    fresh: bool,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let silence = duration_arg("estimator-silence-s", args.estimator_silence_s)?;
    let grace = duration_arg("grace-s", args.grace_s)?;
    let startup = duration_arg("startup-timeout-s", args.startup_timeout_s)?;
    let robot = smsnav_multibody::Model::from_urdf_file(
        &scenario.urdf_path,
        smsnav_multibody::BaseKind::Floating,
    )
    .map_err(|e| ProcessError::BadInput(format!("{}: {e}", scenario.urdf_path.display())))?;
    let mut controller =
        Controller::new(&scenario, &robot, true).map_err(|e| anyhow!("controller: {e}"))?;
    let closed = scenario.file.control.mode == ControlMode::ClosedLoop;
    let latency_ns = controller.latency_ns().unwrap_or(0);
    let ctx = Context::start("controller", &args.common)?;
    let journal_path = ctx.domain.root_path().join("controller.journal");
    let resuming = !args.fresh && journal_path.exists();
    let (mut replay, mut journal) = open_journal(&journal_path, resuming)?;
    let out = Producer::<CommandsTopic>::create(&ctx.node)?;
    let estimates = Consumer::<EstimateTopic>::create(&ctx.node)?;
    let health = Consumer::<HealthTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Controller)?;
    let period = scenario.truth_period_ns;
    let last = scenario.duration_ns / period;
    let mut st = Seen {
        flow: FlowGate::new(CONTROL_WINDOW_SAMPLES, grace),
        needs: FlowGate::new(CONTROL_WINDOW_SAMPLES, grace),
        last_seq: replay.back().map(|(_, e)| e.header.seq),
        est_progress: None,
        est_heard: Instant::now(),
        truth_seen: false,
        fresh: Vec::new(),
    };
    let me = std::process::id();
    with_waiter(&[health.listener(), estimates.listener()], |wait| {
        // waits at most `timeout`, then drains both inputs into `st`
        let mut pump = |timeout: Duration, st: &mut Seen| -> Result<(), ProcessError> {
            wait(timeout)?;
            health.drain_wakeups()?;
            estimates.drain_wakeups()?;
            let now = Instant::now();
            while let Some(r) = health.try_recv()? {
                let Received::Valid(s) = r else { continue };
                let h = s.payload();
                if h.pid != me {
                    st.health(h, now);
                }
            }
            while let Some(r) = estimates.try_recv()? {
                match r {
                    Received::Valid(s)
                        if st.last_seq.is_none_or(|l| s.payload().header.seq > l) =>
                    {
                        st.last_seq = Some(s.payload().header.seq);
                        st.fresh.push(*s.payload());
                    }
                    Received::Valid(_) => {}
                    Received::Invalid(e) => tracing::warn!("rejected estimate: {e}"),
                }
            }
            if shutdown_requested() {
                return Err(anyhow!("interrupted by a termination signal").into());
            }
            Ok(())
        };
        reporter.report(HealthState::Ready, Progress::NONE)?;
        let deadline = Instant::now() + startup;
        while !st.truth_seen {
            pump(Duration::from_millis(50), &mut st)?;
            if Instant::now() > deadline {
                return Err(
                    anyhow!("no truth process after {:.1} s", startup.as_secs_f64()).into(),
                );
            }
        }
        let start = if resuming {
            // every consumer's latest report says what it still needs
            let until = Instant::now() + Duration::from_millis(1500);
            while Instant::now() < until {
                pump(Duration::from_millis(50), &mut st)?;
            }
            // and two truth snapshot intervals before it: a truth restarted soon after finds
            // the commands since its snapshot in this history (consumers skip duplicates)
            st.needs
                .first_needed(Instant::now())
                .unwrap_or(0)
                .min(last)
                .saturating_sub(2 * TRUTH_SNAPSHOT_SAMPLES)
        } else {
            0
        };
        if resuming {
            tracing::warn!(
                first = start,
                journaled = replay.len(),
                "resuming: ticks before {start} replayed from the journal, not published"
            );
        }
        let (mut late, mut late_ticks) = (false, 0u64);
        for k in 0..=last {
            let t = k * period;
            if closed && k >= start {
                // every estimate usable at this tick must be in before it is computed
                let need = t
                    .checked_sub(latency_ns)
                    .and_then(|x| last_frame_before(&scenario.camera_period_ns, x));
                if need.is_some_and(|n| st.est_progress.is_none_or(|p| p < n)) {
                    out.flush()?;
                }
                while need.is_some_and(|n| st.est_progress.is_none_or(|p| p < n)) {
                    if st.est_heard.elapsed() > silence {
                        if !late {
                            tracing::warn!(
                                t_s = t as f64 * 1e-9,
                                "estimator silent: flying on without it"
                            );
                        }
                        late = true;
                        break;
                    }
                    // a consumer that (re)joined meanwhile needs the history delivered now
                    out.update_connections()?;
                    pump(Duration::from_millis(20), &mut st)?;
                    reporter.report(HealthState::Running, progress(k, period))?;
                }
                if late {
                    late_ticks += 1;
                }
                if late && need.is_none_or(|n| st.est_progress.is_some_and(|p| p >= n)) {
                    tracing::info!(t_s = t as f64 * 1e-9, "estimator caught up");
                    late = false;
                }
            }
            if k >= start {
                while let smsnav_runtime::flow::Verdict::Wait { .. } =
                    st.flow.verdict(k, Instant::now())
                {
                    out.flush()?;
                    out.update_connections()?;
                    pump(Duration::from_millis(20), &mut st)?;
                    reporter.report(HealthState::Running, progress(k, period))?;
                }
                if closed || k % 32 == 0 {
                    pump(Duration::ZERO, &mut st)?;
                }
            }
            // the journal's estimates of this tick (a replay), then the new ones
            while replay.front().is_some_and(|(tick, _)| *tick <= k) {
                let (_, e) = replay.pop_front().expect("front exists");
                observe(&mut controller, &e)?;
            }
            if k < start {
                // a replay: only the journal's estimates
                controller
                    .command(t)
                    .map_err(|e| anyhow!("tick {k}: {e}"))?;
                controller.take_events();
                if k.is_multiple_of(1000) {
                    // a long replay is not a hang
                    reporter.report(HealthState::Running, progress(k, period))?;
                }
                continue;
            }
            // the new estimates only once the journal's are all observed (they came after)
            let fresh = if replay.is_empty() {
                std::mem::take(&mut st.fresh)
            } else {
                Vec::new()
            };
            for e in fresh.into_iter().filter(|_| closed) {
                inputs::append(&mut journal, k, &e).context("writing the journal")?;
                observe(&mut controller, &e)?;
            }
            let drive = controller
                .command(t)
                .map_err(|e| anyhow!("tick {k}: {e}"))?;
            for ev in controller.take_events() {
                tracing::info!(t_s = ev.t_ns as f64 * 1e-9, "{}", ev.text);
            }
            let mut flags = if k == last { FLAG_END_OF_RUN } else { 0 };
            if resuming && k == start {
                flags |= FLAG_RESTARTED;
            }
            let msg = drive.to_msg(k, flags);
            if closed {
                out.send(&msg)?;
            } else {
                out.send_coalesced(&msg)?;
            }
            if k.is_multiple_of(100) {
                // nobody waits on the controller's progress: a report per second simulated (a
                // report wakes every health listener)
                reporter.report(HealthState::Running, progress(k, period))?;
            }
        }
        out.flush()?;
        // the history stays while the commands' consumers still read it (one silent for the
        // grace period is no longer waited for); truth counts the controller among its
        // consumers, so it is told `Finished` only then
        let mut truth_gone = None::<Instant>;
        while st.needs.live(Instant::now()) > 0 {
            // bounded once the truth has finished: its own drain waits no longer
            if st.flow.live(Instant::now()) == 0
                && truth_gone.get_or_insert_with(Instant::now).elapsed() > grace
            {
                tracing::warn!("consumers of the commands still running after the truth's end");
                break;
            }
            out.update_connections()?;
            pump(Duration::from_millis(50), &mut st)?;
            reporter.report(HealthState::Running, progress(last, period))?;
        }
        reporter.report(HealthState::Finished, progress(last, period))?;
        println!(
            "{{\"role\":\"controller\",\"ticks\":{},\"first_published\":{start},\"estimates\":{},\"ticks_without_the_estimator\":{late_ticks},\"captured_s\":{}}}",
            last + 1,
            st.last_seq.map_or(0, |s| s + 1),
            controller
                .captured_ns()
                .map_or("null".to_string(), |t| format!("{:.2}", t as f64 * 1e-9))
        );
        Ok(())
    })
}

fn observe(controller: &mut Controller, e: &Estimate) -> Result<(), ProcessError> {
    match NavSample::from_estimate(e) {
        Ok(n) => controller.observe(n),
        Err(err) => tracing::warn!(seq = e.header.seq, "estimate not usable: {err}"),
    }
    Ok(())
}
