//! `smsnav-truth`: the truth process. Integrates the high-fidelity plant of the scenario under
//! the controller's commands (zero-order hold, one per truth period) and publishes the truth
//! state at the truth rate (100 Hz default), with integer nanosecond simulation time, as fast as
//! its consumers allow (default) or paced at a real-time factor. Thin shell: the physics is
//! `smsnav-plant`, the payloads `smsnav-msgs`, the transport `smsnav-runtime`.
//!
//! Flow control: consumers report their progress on the health service; truth never runs more
//! than `FLOW_WINDOW_SAMPLES` ahead of its slowest live consumer, and a consumer silent for
//! longer than `--grace-s` (dead, hung, or being restarted) is dropped until it reports again.
//! Its own progress is the commands it has applied. The last sample carries `FLAG_END_OF_RUN`.
//! Every `TRUTH_SNAPSHOT_SAMPLES` it writes the plant's state, from which a restarted truth
//! continues.

mod args;
mod snapshots;

use args::Args;

use anyhow::{Context as _, anyhow};
use clap::Parser as _;
use smsnav_msgs::topics::{
    CommandsTopic, FLOW_WINDOW_SAMPLES, HealthTopic, TRUTH_SNAPSHOT_SAMPLES, TruthTopic,
};
use smsnav_msgs::{Commands, HealthState, Source};
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use smsnav_runtime::health::Progress;
use smsnav_runtime::{Consumer, Producer, Received};
use smsnav_runtime::{
    Context, FlowGate, HealthReporter, ProcessError, duration_arg, exit_code, init_logging,
    load_scenario, with_waiter,
};
use std::collections::VecDeque;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn main() -> ExitCode {
    let args = Args::parse();
    exit_code(run(&args))
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let grace = duration_arg("grace-s", args.grace_s)?;
    let startup = duration_arg("startup-timeout-s", args.startup_timeout_s)?;
    let rtf = args.real_time_factor(&scenario)?;
    let commands_timeout = duration_arg("commands-timeout-s", args.commands_timeout_s)?;
    let mut truth = TruthRun::driven(&scenario, Options::default())
        .map_err(|e| anyhow!("building the plant: {e}"))?;
    // the truth robot's seeded calibration errors, reported (log and summary)
    let (calibration_text, calibration_json) = truth.calibration_report();
    tracing::info!(
        seed = scenario.file.run.seed,
        "truth robot calibration errors: {calibration_text}"
    );
    let ctx = Context::start("truth", &args.common)?;
    let snap_dir = snapshots::dir(ctx.domain.root_path());
    let truth_out = Producer::<TruthTopic>::create(&ctx.node)?;
    let commands_in = Consumer::<CommandsTopic>::create(&ctx.node)?;
    let health_in = Consumer::<HealthTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Truth)?;
    let mut gate = FlowGate::new(FLOW_WINDOW_SAMPLES, grace);
    let mut commands: VecDeque<Commands> = VecDeque::new();
    let me = std::process::id();
    let period = scenario.truth_period_ns;
    let last = truth.last_seq();
    tracing::info!(
        samples = last + 1,
        period_ns = period,
        rtf,
        "truth starting"
    );
    // truth's progress: the commands it has applied (`n` of them: ticks 0 … n − 1)
    let applied = |n: u64| Progress {
        t_ns: n.saturating_sub(1) * period,
        seq: n.checked_sub(1),
        received: 0,
        rejected: 0,
    };
    // when the controller last reported (a restarted one replaying is not a dead one)
    let controller_heard = std::cell::Cell::new(Instant::now());
    with_waiter(&[health_in.listener(), commands_in.listener()], |wait| {
        // health reports into the gate and commands into the queue, after a wait of at most
        // `timeout`
        let mut pump = |gate: &mut FlowGate,
                        commands: &mut VecDeque<Commands>,
                        timeout: Duration|
         -> Result<(), ProcessError> {
            wait(timeout)?;
            health_in.drain_wakeups()?;
            commands_in.drain_wakeups()?;
            while let Some(r) = health_in.try_recv()? {
                match r {
                    Received::Valid(s)
                        if s.payload().pid != me
                            && s.payload().header.source != Source::Truth as u32 =>
                    {
                        if s.payload().header.source == Source::Controller as u32 {
                            controller_heard.set(Instant::now());
                        }
                        gate.observe(s.payload(), Instant::now())
                    }
                    Received::Valid(_) => {}
                    Received::Invalid(e) => tracing::warn!("rejected health report: {e}"),
                }
            }
            while let Some(r) = commands_in.try_recv()? {
                match r {
                    Received::Valid(s) => commands.push_back(*s.payload()),
                    Received::Invalid(e) => tracing::warn!("rejected commands: {e}"),
                }
            }
            if smsnav_runtime::shutdown_requested() {
                return Err(anyhow!("interrupted by a termination signal").into());
            }
            Ok(())
        };

        reporter.report(HealthState::Ready, Progress::NONE)?;
        let deadline = Instant::now() + startup;
        let mut ready_at = Instant::now();
        while gate.live(Instant::now()) < args.consumers {
            pump(&mut gate, &mut commands, Duration::from_millis(100))?;
            if ready_at.elapsed() >= Duration::from_secs(1) {
                ready_at = Instant::now();
                reporter.report(HealthState::Ready, Progress::NONE)?;
            }
            if Instant::now() > deadline {
                return Err(anyhow!(
                    "only {} of {} consumers ready after {:.1} s",
                    gate.live(Instant::now()),
                    args.consumers,
                    startup.as_secs_f64()
                )
                .into());
            }
        }
        let (mut first, mut start) = (0, 0);
        if args.resume {
            // the consumers' latest reports (health history) tell what they still need
            pump(&mut gate, &mut commands, Duration::from_millis(200))?;
            start = gate.first_needed(Instant::now()).unwrap_or(0).min(last);
            if let Some(snap) = snapshots::newest_before(&snap_dir, start) {
                truth
                    .restore(&snap)
                    .map_err(|e| anyhow!("restoring sample {}: {e}", snap.seq))?;
                first = snap.seq + 1;
            }
            tracing::warn!(
                first = start,
                snapshot = first.checked_sub(1),
                "resuming the run: samples before {start} re-simulated, not published"
            );
        }
        let wall0 = Instant::now();
        let (mut max_flow_wait, mut dropped_consumers) = (Duration::ZERO, 0u32);
        for seq in first..=last {
            if seq > 0 {
                // the commands of the previous sample, from the controller
                let needed = seq - 1;
                let since = Instant::now();
                let mut beat = Instant::now();
                let c = loop {
                    while commands.front().is_some_and(|c| c.header.seq < needed) {
                        commands.pop_front();
                    }
                    match commands.front() {
                        Some(c) if c.header.seq == needed => break commands.pop_front(),
                        Some(c) => {
                            return Err(anyhow!(
                                "commands {} received, {needed} missing",
                                c.header.seq
                            )
                            .into());
                        }
                        None => {}
                    }
                    truth_out.flush()?;
                    if since.max(controller_heard.get()).elapsed() > commands_timeout {
                        return Err(anyhow!(
                            "no commands for sample {needed} and no word from the controller within {:.1} s",
                            commands_timeout.as_secs_f64()
                        )
                        .into());
                    }
                    pump(&mut gate, &mut commands, Duration::from_millis(50))?;
                    if beat.elapsed() >= Duration::from_secs(1) {
                        beat = Instant::now();
                        reporter.report(HealthState::Running, applied(seq - 1))?;
                    }
                };
                truth
                    .apply(&c.expect("front exists"))
                    .map_err(|e| anyhow!("commands of sample {needed}: {e}"))?;
            }
            let (_, mut state) = truth
                .next_state()
                .ok_or_else(|| anyhow!("the plant ended before sample {seq}"))?
                .map_err(|e| anyhow!("plant at sample {seq}: {e}"))?;
            if seq < start {
                continue;
            }
            // flow control: never more than the window ahead of the slowest live consumer
            let wait_start = Instant::now();
            let mut last_report = Instant::now();
            while let smsnav_runtime::flow::Verdict::Wait { .. } = gate.verdict(seq, Instant::now())
            {
                // a consumer that (re)joined while truth waits needs the history delivered now
                truth_out.update_connections()?;
                pump(&mut gate, &mut commands, Duration::from_millis(50))?;
                // waiting is not hanging: keep telling the supervisor truth is alive
                if last_report.elapsed() >= Duration::from_secs(1) {
                    last_report = Instant::now();
                    reporter.report(HealthState::Running, applied(seq))?;
                }
            }
            max_flow_wait = max_flow_wait.max(wait_start.elapsed());
            for (source, pid, silent) in gate.take_dropped(Instant::now()) {
                dropped_consumers += 1;
                tracing::warn!(
                    source = ?Source::try_from(source),
                    pid,
                    silent_s = silent.as_secs_f64(),
                    seq,
                    "consumer silent for longer than the grace period: no longer waited for"
                );
            }
            if rtf > 0.0 {
                // bounded: seq · period ≤ the run's duration and rtf ≥ 1e-3 (checked above)
                let wait =
                    Duration::try_from_secs_f64((seq - start) as f64 * period as f64 * 1e-9 / rtf)
                        .unwrap_or(Duration::MAX);
                let due = wall0
                    .checked_add(wait)
                    .ok_or_else(|| anyhow::anyhow!("paced time of sample {seq} overflows"))?;
                while Instant::now() < due {
                    pump(
                        &mut gate,
                        &mut commands,
                        due.saturating_duration_since(Instant::now())
                            .min(Duration::from_millis(50)),
                    )?;
                }
            }
            if args.resume && seq == start {
                state.header.flags |= smsnav_msgs::FLAG_RESTARTED;
            }
            if rtf > 0.0 {
                // paced: every sample wakes its consumers at once
                truth_out.send(&state)?;
            } else {
                truth_out.send_coalesced(&state)?;
            }
            if seq.is_multiple_of(TRUTH_SNAPSHOT_SAMPLES) && seq < last {
                let snap = truth.snapshot().map_err(|e| anyhow!("snapshot: {e}"))?;
                snapshots::save(&snap_dir, &snap)
                    .with_context(|| format!("writing a snapshot in {}", snap_dir.display()))?;
            }
            if seq.is_multiple_of(100) {
                // non-blocking look at the health service keeps the gate fresh between waits
                pump(&mut gate, &mut commands, Duration::ZERO)?;
                reporter.report(HealthState::Running, applied(seq))?;
            }
        }
        truth_out.flush()?;
        let wall = wall0.elapsed().as_secs_f64();
        tracing::info!(
            samples = last + 1,
            wall_s = wall,
            "truth finished; waiting for consumers to drain"
        );
        reporter.report(HealthState::Finished, applied(last + 1))?;
        // give live consumers the chance to consume the end of the run (bounded by the grace
        // period)
        let drain_deadline = Instant::now() + grace;
        while gate.live(Instant::now()) > 0 && Instant::now() < drain_deadline {
            pump(&mut gate, &mut commands, Duration::from_millis(50)).context("draining")?;
        }
        println!(
            "{{\"role\":\"truth\",\"samples\":{},\"simulated_s\":{},\"wall_s\":{wall:.3},\"dropped_consumers\":{dropped_consumers},\"max_flow_wait_s\":{:.3},\"calibration\":{calibration_json}}}",
            last + 1,
            scenario.duration_ns as f64 * 1e-9,
            max_flow_wait.as_secs_f64()
        );
        Ok(())
    })
}
