//! Watching the run's processes: spawning them by their table entries, their health and
//! exits (decided by `policy`), iceoryx2's dead nodes, the `process_crash` faults, the end of
//! the run and the progress line.

use crate::policy::{self, Action, Exit};
use crate::progress::{Live, observe};
use crate::spec::{ProcessSpec, process_name, specs};
use crate::{Args, ProgressMode, children};
use smsnav_config::{FaultEffect, FaultTarget, Scenario};
use smsnav_msgs::HealthState;
use smsnav_msgs::topics::{EstimateTopic, FeaturesTopic, HealthTopic, TruthTopic};
use smsnav_runtime::ProcessError;
use smsnav_runtime::health::RESTARTS_ENV;
use smsnav_runtime::{Consumer, IpcDomain, Received};
use std::io::{IsTerminal, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One supervised process.
struct Proc {
    spec: ProcessSpec,
    name: &'static str,
    child: Option<Child>,
    restarts: u32,
    finished: bool,
    restart_at: Option<Instant>,
    started: Instant,
    last_health: Instant,
    log: PathBuf,
}

/// How often the supervisor looks for dead iceoryx2 nodes of its run.
const DEAD_NODE_SCAN: Duration = Duration::from_secs(1);

#[allow(clippy::too_many_arguments)]
pub fn supervise(
    args: &Args,
    scenario: &Scenario,
    scn_path: &Path,
    sup: &smsnav_config::schema::Supervisor,
    domain: &IpcDomain,
    bin_dir: &Path,
    logs: &Path,
    out_root: &Path,
) -> Result<(), ProcessError> {
    let node = domain.create_node("supervisor")?;
    let health = Consumer::<HealthTopic>::create(&node)?;
    let truth_in = Consumer::<TruthTopic>::create(&node)?;
    let est_in = Consumer::<EstimateTopic>::create(&node)?;
    let frames_in = Consumer::<FeaturesTopic>::create(&node)?;
    let now = Instant::now();
    // in the table's start order
    let mut procs: Vec<Proc> = specs(scenario.file.sensors.pipeline)
        .into_iter()
        .map(|spec| Proc {
            name: spec.name(),
            child: None,
            restarts: 0,
            finished: false,
            restart_at: Some(now),
            started: now,
            last_health: now,
            log: logs.join(format!("{}.log", spec.name())),
            spec,
        })
        .collect();
    let deadline = Duration::from_secs_f64(sup.health_deadline_s);
    // truth waits for a silent consumer until the supervisor has restarted it
    let grace = (sup.health_deadline_s + 15.0 + sup.backoff_s * 8.0).min(3600.0);
    let config = scn_path.display().to_string();
    let spawn = |p: &mut Proc| -> Result<(), ProcessError> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p.log)
            .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("{}: {e}", p.log.display())))?;
        let err = log
            .try_clone()
            .map_err(|e| ProcessError::Runtime(e.into()))?;
        let mut cmd = Command::new(bin_dir.join(p.spec.binary()));
        cmd.args(["--config", &config, "--run-id", domain.run_id().as_str()])
            .args(["--log-level", &args.log_level])
            .args(p.spec.args(grace, out_root, p.restarts))
            .env(RESTARTS_ENV, p.restarts.to_string())
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err);
        let niceness = p.spec.niceness;
        if niceness != 0 {
            // SAFETY: between fork and exec only the async-signal-safe setpriority is called
            unsafe {
                cmd.pre_exec(move || {
                    if libc::setpriority(libc::PRIO_PROCESS, 0, niceness) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let child = cmd
            .spawn()
            .map_err(|e| ProcessError::Runtime(anyhow::anyhow!("starting {}: {e}", p.name)))?;
        tracing::info!(
            pid = child.id(),
            restarts = p.restarts,
            "started {}",
            p.name
        );
        p.child = Some(child);
        p.started = Instant::now();
        p.last_health = p.started;
        p.restart_at = None;
        Ok(())
    };
    let mut crashes: Vec<(u64, &'static str, bool)> = scenario
        .file
        .faults
        .iter()
        .filter_map(|f| match (f.target, f.effect) {
            (FaultTarget::Process(process), FaultEffect::Crash) => Some((
                (f.window.start_s * 1e9).round() as u64,
                process_name(process),
                false,
            )),
            _ => None,
        })
        .collect();
    let mut live = Live::default();
    let tty = args.progress == ProgressMode::Auto && std::io::stderr().is_terminal();
    let wall0 = Instant::now();
    let mut last_line = Instant::now();
    let mut truth_done: Option<Instant> = None;
    let mut last_dead_scan = Instant::now();
    let duration_s = scenario.duration_ns as f64 * 1e-9;
    loop {
        // health: liveness per process (reports of the current pid only)
        health.drain_wakeups()?;
        while let Some(r) = health.try_recv()? {
            if let Received::Valid(h) = r {
                let h = *h.payload();
                for p in procs.iter_mut() {
                    if p.spec.source as u32 == h.header.source
                        && p.child.as_ref().is_some_and(|c| c.id() == h.pid)
                    {
                        p.last_health = Instant::now();
                        if h.state == HealthState::Failed as u32 {
                            tracing::warn!("{} reports failure", p.name);
                        }
                    }
                }
            }
        }
        observe(&truth_in, &est_in, &frames_in, &mut live)?;
        // iceoryx2's dead-node detection: a process that died without cleaning up (killed,
        // crashed) leaves a dead node; its stale resources go at once, not at the next start
        if last_dead_scan.elapsed() >= DEAD_NODE_SCAN {
            last_dead_scan = Instant::now();
            if let Ok(found) = domain.clean_dead_nodes() {
                for pid in &found.pids {
                    let who = procs
                        .iter()
                        .find(|p| p.child.as_ref().is_some_and(|c| c.id() == *pid))
                        .map_or("a former process", |p| p.name);
                    tracing::warn!(pid, "dead iceoryx2 node of {who}: stale resources removed");
                }
                for f in &found.failed {
                    tracing::warn!("dead iceoryx2 node not cleaned: {f}");
                }
            }
        }
        // process_crash faults, at the pipeline's clock (truth's time)
        for (at, name, done) in crashes.iter_mut() {
            if !*done && live.truth_t_ns >= *at {
                *done = true;
                if let Some(p) = procs.iter_mut().find(|p| p.name == *name)
                    && let Some(c) = p.child.as_mut()
                {
                    tracing::warn!(
                        t_s = *at as f64 * 1e-9,
                        "fault: process_crash of {name} (SIGKILL)"
                    );
                    let _ = c.kill();
                }
            }
        }
        let mut fatal: Option<ProcessError> = None;
        for p in procs.iter_mut() {
            if let Some(c) = p.child.as_mut() {
                match c.try_wait() {
                    Ok(Some(status)) => {
                        p.child = None;
                        let exit = Exit::from(status);
                        let last = children::last_error(&p.log)
                            .map_or(String::new(), |e| format!("; its last error: {e}"));
                        let why = match exit {
                            Exit::Code(code) => format!("exit code {code}"),
                            _ => "killed by a signal".to_string(),
                        };
                        let log = p.log.display();
                        match policy::decide(sup, exit, p.restarts) {
                            Action::Finished => {
                                p.finished = true;
                                tracing::info!("{} finished", p.name);
                                if p.spec.id == smsnav_config::schema::ProcessId::Truth {
                                    truth_done = Some(Instant::now());
                                }
                            }
                            Action::StopBadInput => {
                                fatal = Some(ProcessError::BadInput(format!(
                                    "{} refused its input (exit 2){last}; see {log}",
                                    p.name
                                )));
                                break;
                            }
                            Action::StopEnvironment => {
                                fatal = Some(ProcessError::Environment(format!(
                                    "{} stopped: its environment refuses, a restart would not help ({why}){last}; see {log}",
                                    p.name
                                )));
                                break;
                            }
                            Action::StopNoRestartsLeft => {
                                fatal = Some(
                                    anyhow::anyhow!(
                                        "{} failed ({why}) and has no restarts left ({} of {}){last}; see {log}",
                                        p.name,
                                        p.restarts,
                                        sup.max_restarts
                                    )
                                    .into(),
                                );
                                break;
                            }
                            Action::Restart(backoff) => {
                                p.restarts += 1;
                                tracing::warn!(
                                    restart = p.restarts,
                                    backoff_s = backoff.as_secs_f64(),
                                    "{} failed ({why}): restarting",
                                    p.name
                                );
                                // a dead node's stale resources go before its successor starts
                                let _ = domain.clean_dead_nodes();
                                p.restart_at = Some(Instant::now() + backoff);
                            }
                        }
                    }
                    Ok(None) => {
                        if p.last_health.elapsed() > deadline {
                            tracing::warn!(
                                silent_s = p.last_health.elapsed().as_secs_f64(),
                                "{} missed its health deadline: killing it",
                                p.name
                            );
                            let _ = c.kill();
                        }
                    }
                    Err(e) => {
                        fatal = Some(anyhow::anyhow!("waiting for {}: {e}", p.name).into());
                        break;
                    }
                }
            } else if !p.finished
                && p.restart_at.is_some_and(|t| Instant::now() >= t)
                && let Err(e) = spawn(p)
            {
                fatal = Some(e);
                break;
            }
        }
        if let Some(e) = fatal {
            children::stop(procs.iter_mut().map(|p| &mut p.child));
            return Err(e);
        }
        if procs.iter().all(|p| p.finished) {
            break;
        }
        if let Some(t) = truth_done
            && t.elapsed().as_secs_f64() > sup.drain_timeout_s
        {
            let waiting: Vec<&str> = procs
                .iter()
                .filter(|p| !p.finished)
                .map(|p| p.name)
                .collect();
            children::stop(procs.iter_mut().map(|p| &mut p.child));
            return Err(anyhow::anyhow!(
                "truth finished but {waiting:?} did not within {} s",
                sup.drain_timeout_s
            )
            .into());
        }
        if smsnav_runtime::shutdown_requested() {
            children::stop(procs.iter_mut().map(|p| &mut p.child));
            return Err(anyhow::anyhow!("interrupted").into());
        }
        let every = if tty { 0.25 } else { 5.0 };
        if args.progress != ProgressMode::Off && last_line.elapsed().as_secs_f64() >= every {
            last_line = Instant::now();
            let restarts: u32 = procs.iter().map(|p| p.restarts).sum();
            let line = live.line(duration_s, wall0.elapsed().as_secs_f64(), restarts);
            let mut e = std::io::stderr();
            if tty {
                let _ = write!(e, "\r\x1b[2K{line}");
            } else {
                let _ = writeln!(e, "{line}");
            }
            let _ = e.flush();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if tty {
        eprintln!();
    }
    let restarts: Vec<String> = procs
        .iter()
        .filter(|p| p.restarts > 0)
        .map(|p| format!("{} ×{}", p.name, p.restarts))
        .collect();
    tracing::info!(
        wall_s = wall0.elapsed().as_secs_f64(),
        "run complete; restarts: {restarts:?}"
    );
    Ok(())
}
