//! The loop of a process that consumes the truth stream (camera, encoders): event-driven waits,
//! validation, in-order checks, progress reports for truth's flow control, end of run.

use crate::ProcessError;
use crate::health::HealthReporter;
use crate::inputs::{Stream, follow_inputs};
use iceoryx2::prelude::*;
use smsnav_msgs::topics::TruthTopic;
use smsnav_msgs::{FLAG_END_OF_RUN, TruthState};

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
/// are valid payloads, but not of this run's arm). The loop is [`follow_inputs`] with one
/// stream; `after_batch` runs after every wake (the producer connects late subscribers there:
/// a restarted consumer downstream gets its history even while truth waits for it).
pub fn follow_truth(
    node: &Node<ipc::Service>,
    reporter: &mut HealthReporter,
    truth_period_ns: u64,
    n_joints: usize,
    mut handle: impl FnMut(&TruthState, bool) -> Result<(), ProcessError>,
    mut after_batch: impl FnMut() -> Result<(), ProcessError>,
) -> Result<Followed, ProcessError> {
    let truth = Stream::<TruthTopic, TruthState>::create(node, "truth", |_, t| *t)?;
    let mut wrong_arm = 0u64;
    let followed = follow_inputs(
        reporter,
        truth_period_ns,
        None,
        &[&truth],
        |t| {
            if t.n_joints as usize != n_joints {
                wrong_arm += 1;
                tracing::warn!(
                    seq = t.header.seq,
                    got = t.n_joints,
                    expected = n_joints,
                    "truth sample with the wrong joint count, rejected"
                );
                return Ok(());
            }
            handle(&t, t.header.flags & FLAG_END_OF_RUN != 0)
        },
        || after_batch().map(|()| None),
    )?;
    let c = followed.streams[0];
    Ok(Followed {
        samples: c.samples - wrong_arm,
        rejected: c.rejected + wrong_arm,
        out_of_order: c.out_of_order,
    })
}
