//! A producer's bound on the samples one consumer role has not yet handled, for a topic whose
//! subscriber buffer is short (the image chain's megabyte frames: two a subscriber, where
//! truth's flow window would put ten in flight). The consumer's progress comes from its health
//! reports, as for truth's [`FlowGate`]; a consumer silent for longer than the grace is dropped
//! (the producer goes on: a dead consumer's frames are lost, a hung one is the supervisor's).

use crate::flow::{FlowGate, Verdict};
use crate::transport::{Consumer, Received};
use crate::{ProcessError, shutdown_requested};
use iceoryx2::prelude::*;
use smsnav_msgs::Source;
use smsnav_msgs::topics::HealthTopic;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// At most `limit` samples sent and not yet handled by the processes of one role.
pub struct InFlight {
    health: Consumer<HealthTopic>,
    gate: FlowGate,
    role: Source,
    limit: usize,
    /// Progress sequence numbers (truth samples) of the last `limit` samples sent.
    sent: VecDeque<u64>,
    /// Longest wait so far.
    pub max_wait: Duration,
}

impl InFlight {
    /// The bound on `role`'s unhandled samples (`limit` ≥ 1, its subscriber buffer), dropping a
    /// consumer silent for `grace`.
    pub fn create(
        node: &Node<ipc::Service>,
        role: Source,
        limit: usize,
        grace: Duration,
    ) -> Result<InFlight, ProcessError> {
        Ok(InFlight {
            health: Consumer::<HealthTopic>::create(node)?,
            gate: FlowGate::new(0, grace),
            role,
            limit: limit.max(1),
            sent: VecDeque::new(),
            max_wait: Duration::ZERO,
        })
    }

    fn pump(&mut self) -> Result<(), ProcessError> {
        while let Some(r) = self.health.try_recv()? {
            if let Received::Valid(s) = r
                && s.payload().header.source == self.role as u32
            {
                self.gate.observe(s.payload(), Instant::now());
            }
        }
        for (_, pid, silent) in self.gate.take_dropped(Instant::now()) {
            tracing::warn!(
                pid,
                silent_s = silent.as_secs_f64(),
                "{} silent: not waiting for it",
                self.role.name()
            );
        }
        Ok(())
    }

    /// Waits (event-driven, bounded by the grace) until a sample of progress sequence `seq`
    /// (its time in truth samples) may be sent: the role's live processes have handled every
    /// sample but the last `limit − 1` sent; then counts it as sent.
    pub fn admit(&mut self, seq: u64) -> Result<(), ProcessError> {
        let t0 = Instant::now();
        if self.sent.len() == self.limit
            && let Some(&oldest) = self.sent.front()
        {
            loop {
                self.pump()?;
                if self.gate.verdict(oldest, Instant::now()) == Verdict::Go {
                    break;
                }
                if shutdown_requested() {
                    return Err(anyhow::anyhow!("interrupted by a termination signal").into());
                }
                self.health.wait(Duration::from_millis(50))?;
            }
        }
        self.max_wait = self.max_wait.max(t0.elapsed());
        self.sent.push_back(seq);
        if self.sent.len() > self.limit {
            self.sent.pop_front();
        }
        Ok(())
    }
}
