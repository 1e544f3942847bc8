//! `smsnav-truth`: the truth process. Integrates the high-fidelity plant of the scenario and
//! publishes the truth state and the commands at the truth rate (100 Hz default), with integer
//! nanosecond simulation time, as fast as its consumers allow (default) or paced at a real-time
//! factor. Thin shell: the physics is `smsnav-plant`, the transport `smsnav-msgs`.
//!
//! Flow control: consumers report their progress on the health service; truth never runs more
//! than `FLOW_WINDOW_SAMPLES` ahead of its slowest live consumer, and a consumer silent for
//! longer than `--grace-s` (dead, hung, or being restarted) is dropped until it reports again.
//! The last samples carry `FLAG_END_OF_RUN`.

use anyhow::{Context as _, anyhow};
use clap::Parser;
use iceoryx2::prelude::*;
use smsnav_msgs::endpoints::Received;
use smsnav_msgs::topics::{CommandsTopic, FLOW_WINDOW_SAMPLES, HealthTopic, TruthTopic};
use smsnav_msgs::{Consumer, HealthState, Producer, Source};
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use smsnav_runtime::health::Progress;
use smsnav_runtime::{
    CommonArgs, Context, FlowGate, HealthReporter, ProcessError, exit_code, init_logging,
    load_scenario,
};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "smsnav-truth",
    version,
    about = "Truth dynamics: publishes truth state and commands"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Simulated seconds per wall-clock second; overrides run.real_time_factor (0 = as fast as
    /// the consumers allow).
    #[arg(long)]
    real_time_factor: Option<f64>,
    /// Wait for this many consumers to report ready before the first sample.
    #[arg(long, default_value_t = 0)]
    consumers: usize,
    /// Give up waiting for them after this long, s.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
    /// A consumer silent for this long is dropped from flow control, s (a restart within it
    /// loses nothing).
    #[arg(long, default_value_t = 5.0)]
    grace_s: f64,
    /// Continue a run whose truth process died: simulate silently up to the first sample a
    /// live consumer still needs (from their health reports), publish from there (the plant is
    /// deterministic, so the samples are those the dead process would have published).
    #[arg(long)]
    resume: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_code(run(&args))
}

fn positive(name: &str, v: f64) -> Result<Duration, ProcessError> {
    if v.is_finite() && v > 0.0 && v <= 3600.0 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(ProcessError::BadInput(format!(
            "--{name} = {v}: allowed (0, 3600]"
        )))
    }
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let grace = positive("grace-s", args.grace_s)?;
    let startup = positive("startup-timeout-s", args.startup_timeout_s)?;
    let rtf = args
        .real_time_factor
        .unwrap_or(scenario.file.run.real_time_factor);
    if !(rtf == 0.0 || (rtf.is_finite() && (1e-3..=1e4).contains(&rtf))) {
        return Err(ProcessError::BadInput(format!(
            "--real-time-factor = {rtf}: allowed 0 (as fast as possible) or [0.001, 10000]"
        )));
    }
    let mut truth = TruthRun::new(&scenario, Options::default())
        .map_err(|e| anyhow!("building the plant: {e}"))?;
    // the truth robot's seeded calibration errors, reported (log and summary)
    let cal = truth.plant().calibration();
    let zero_deg: Vec<String> = cal
        .zero_offsets_rad
        .iter()
        .map(|z| format!("{:.4}", z.to_degrees()))
        .collect();
    let origin_mm: Vec<String> = cal
        .origin_offsets_m
        .iter()
        .map(|o| format!("[{:.2},{:.2},{:.2}]", o.x * 1e3, o.y * 1e3, o.z * 1e3))
        .collect();
    tracing::info!(
        seed = scenario.file.run.seed,
        "truth robot calibration errors: joint zero offsets {zero_deg:?} deg, joint origin offsets {origin_mm:?} mm"
    );
    let calibration_json = format!(
        "{{\"zero_offsets_deg\":[{}],\"origin_offsets_mm\":[{}]}}",
        zero_deg.join(","),
        origin_mm.join(",")
    );
    let ctx = Context::start("truth", &args.common)?;
    let truth_out = Producer::<TruthTopic>::create(&ctx.node)?;
    let commands_out = Producer::<CommandsTopic>::create(&ctx.node)?;
    let health_in = Consumer::<HealthTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Truth)?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("waitset: {e:?}"))?;
    let _guard = waitset
        .attach_notification(health_in.listener())
        .map_err(|e| anyhow!("attach: {e:?}"))?;
    let mut gate = FlowGate::new(FLOW_WINDOW_SAMPLES, grace);
    let me = std::process::id();
    let period = scenario.truth_period_ns;
    let last = truth.last_seq();
    tracing::info!(
        samples = last + 1,
        period_ns = period,
        rtf,
        "truth starting"
    );

    // Health reports into the gate; waits at most `timeout` for one.
    let pump = |gate: &mut FlowGate, timeout: Duration| -> Result<(), ProcessError> {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout)
            .map_err(|e| anyhow!("wait: {e:?}"))?;
        health_in.drain_wakeups()?;
        while let Some(r) = health_in.try_recv()? {
            match r {
                Received::Valid(s)
                    if s.payload().pid != me
                        && s.payload().header.source != Source::Truth as u32 =>
                {
                    gate.observe(s.payload(), Instant::now())
                }
                Received::Valid(_) => {}
                Received::Invalid(e) => tracing::warn!("rejected health report: {e}"),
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
        pump(&mut gate, Duration::from_millis(100))?;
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
    let start = if args.resume {
        // the consumers' latest reports (health history) tell what they still need
        pump(&mut gate, Duration::from_millis(200))?;
        gate.first_needed(Instant::now()).unwrap_or(0).min(last)
    } else {
        0
    };
    for seq in 0..start {
        truth
            .next_sample()
            .ok_or_else(|| anyhow!("the plant ended before sample {seq}"))?
            .map_err(|e| anyhow!("plant at sample {seq}: {e}"))?;
    }
    if start > 0 {
        tracing::warn!(
            first = start,
            "resuming the run: samples before {start} re-simulated, not published"
        );
    }
    let wall0 = Instant::now();
    let (mut max_flow_wait, mut dropped_consumers) = (Duration::ZERO, 0u32);
    for seq in start..=last {
        // flow control: never more than the window ahead of the slowest live consumer
        let wait_start = Instant::now();
        let mut last_report = Instant::now();
        while let smsnav_runtime::flow::Verdict::Wait { .. } = gate.verdict(seq, Instant::now()) {
            // a consumer that (re)joined while truth waits needs the history delivered now
            truth_out.update_connections()?;
            commands_out.update_connections()?;
            pump(&mut gate, Duration::from_millis(50))?;
            // waiting is not hanging: keep telling the supervisor truth is alive
            if last_report.elapsed() >= Duration::from_secs(1) {
                last_report = Instant::now();
                let p = Progress {
                    t_ns: seq.saturating_sub(1) * period,
                    seq: seq.checked_sub(1),
                    received: 0,
                    rejected: 0,
                };
                reporter.report(HealthState::Running, p)?;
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
                    due.saturating_duration_since(Instant::now())
                        .min(Duration::from_millis(50)),
                )?;
            }
        }
        let (out, mut state, mut commands, _) = truth
            .next_sample()
            .ok_or_else(|| anyhow!("the plant ended before sample {seq}"))?
            .map_err(|e| anyhow!("plant at sample {seq}: {e}"))?;
        if args.resume && seq == start {
            state.header.flags |= smsnav_msgs::FLAG_RESTARTED;
            commands.header.flags |= smsnav_msgs::FLAG_RESTARTED;
        }
        if rtf > 0.0 {
            // paced: every sample wakes its consumers at once
            truth_out.send(&state)?;
            commands_out.send(&commands)?;
        } else {
            truth_out.send_coalesced(&state)?;
            commands_out.send_coalesced(&commands)?;
        }
        if seq % 100 == 0 {
            // non-blocking look at the health service keeps the gate fresh between waits
            pump(&mut gate, Duration::ZERO)?;
            let p = Progress {
                t_ns: out.t_ns,
                seq: Some(seq),
                received: 0,
                rejected: 0,
            };
            reporter.report(HealthState::Running, p)?;
        }
    }
    truth_out.flush()?;
    commands_out.flush()?;
    let wall = wall0.elapsed().as_secs_f64();
    tracing::info!(
        samples = last + 1,
        wall_s = wall,
        "truth finished; waiting for consumers to drain"
    );
    reporter.report(
        HealthState::Finished,
        Progress {
            t_ns: last * period,
            seq: Some(last),
            received: 0,
            rejected: 0,
        },
    )?;
    // give live consumers the chance to consume the end of the run (bounded by the grace period)
    let drain_deadline = Instant::now() + grace;
    while gate.live(Instant::now()) > 0 && Instant::now() < drain_deadline {
        pump(&mut gate, Duration::from_millis(50)).context("draining")?;
    }
    println!(
        "{{\"role\":\"truth\",\"samples\":{},\"simulated_s\":{},\"wall_s\":{wall:.3},\"dropped_consumers\":{dropped_consumers},\"max_flow_wait_s\":{:.3},\"calibration\":{calibration_json}}}",
        last + 1,
        scenario.duration_ns as f64 * 1e-9,
        max_flow_wait.as_secs_f64()
    );
    Ok(())
}
