//! The loop of a process that consumes the truth stream (camera, encoders): event-driven waits,
//! validation, in-order checks, progress reports for truth's flow control, end of run.

use crate::health::{HealthReporter, Progress};
use crate::{ProcessError, shutdown_requested};
use anyhow::anyhow;
use iceoryx2::prelude::*;
use smsnav_msgs::endpoints::Received;
use smsnav_msgs::topics::TruthTopic;
use smsnav_msgs::{Consumer, FLAG_END_OF_RUN, HealthState, TruthState};
use std::time::Duration;

/// What [`follow_truth`] saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Followed {
    /// Valid truth samples handled.
    pub samples: u64,
    /// Samples rejected by validation.
    pub rejected: u64,
    /// Samples out of order (sequence not the next one), skipped.
    pub out_of_order: u64,
}

/// Waits for truth samples and hands every valid, in-order one to `handle` (with `last` set on
/// the end-of-run sample), reporting progress after each batch, until the end of the run or a
/// termination signal. A restarted process resumes from the first sample the history gives it.
/// Samples whose joint count is not the scenario's `n_joints` are rejected and counted (they
/// are valid payloads, but not of this run's arm).
pub fn follow_truth(
    node: &Node<ipc::Service>,
    reporter: &mut HealthReporter,
    n_joints: usize,
    mut handle: impl FnMut(&TruthState, bool) -> Result<(), ProcessError>,
) -> Result<Followed, ProcessError> {
    let truth = Consumer::<TruthTopic>::create(node)?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("create waitset: {e:?}"))?;
    let _guard = waitset
        .attach_notification(truth.listener())
        .map_err(|e| anyhow!("attach truth listener: {e:?}"))?;
    let mut seen = Followed::default();
    let mut next: Option<u64> = None;
    let mut last_t = 0u64;
    reporter.report(HealthState::Ready, Progress::NONE)?;
    loop {
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Stop,
                Duration::from_millis(100),
            )
            .map_err(|e| anyhow!("wait: {e:?}"))?;
        truth.drain_wakeups()?;
        let mut end = false;
        while let Some(r) = truth.try_recv()? {
            let s = match r {
                Received::Valid(s) => s,
                Received::Invalid(e) => {
                    seen.rejected += 1;
                    tracing::warn!("rejected truth sample: {e}");
                    continue;
                }
            };
            let t = s.payload();
            if t.n_joints as usize != n_joints {
                seen.rejected += 1;
                tracing::warn!(
                    seq = t.header.seq,
                    got = t.n_joints,
                    expected = n_joints,
                    "truth sample with the wrong joint count, rejected"
                );
                continue;
            }
            if next.is_some_and(|n| t.header.seq != n) {
                seen.out_of_order += 1;
                tracing::warn!(seq = t.header.seq, expected = ?next, "truth sample out of order, skipped");
                continue;
            }
            let last = t.header.flags & FLAG_END_OF_RUN != 0;
            handle(t, last)?;
            seen.samples += 1;
            next = Some(t.header.seq.saturating_add(1));
            last_t = t.header.t_sim_ns;
            end |= last;
        }
        let progress = Progress {
            t_ns: last_t,
            seq: next.map(|n| n.saturating_sub(1)),
            received: truth.received(),
            rejected: seen.rejected,
        };
        if end {
            reporter.report(HealthState::Finished, progress)?;
            return Ok(seen);
        }
        reporter.report(HealthState::Running, progress)?;
        if shutdown_requested() {
            reporter.report(HealthState::Failed, progress)?;
            return Err(anyhow!(
                "interrupted by a termination signal after {} truth samples",
                seen.samples
            )
            .into());
        }
    }
}
