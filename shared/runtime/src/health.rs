//! Heartbeats: each process publishes its state and progress on the health service.

use std::time::{Duration, Instant};

use crate::transport::{Producer, TransportError};
use smsnav_msgs::topics::HealthTopic;
use smsnav_msgs::{Header, Health, HealthState, Source};

/// Environment variable through which the supervisor tells a process how often it was
/// restarted in this run (absent or unparsable: 0).
pub const RESTARTS_ENV: &str = "SMSNAV_RESTARTS";

/// The restart count of this process ([`RESTARTS_ENV`]).
pub fn restarts_from_env() -> u32 {
    std::env::var(RESTARTS_ENV)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Longest silence of a process whose state and progress do not change (a heartbeat).
pub const HEARTBEAT: Duration = Duration::from_millis(250);
/// Shortest interval between two reports of the same state: progress made faster than this
/// is reported at most this often. Every report wakes each health listener (truth's flow
/// gate, the supervisor, the logger), so reporting every sample cost the pipeline more CPU
/// than the work itself; flow control's window (seconds of simulation) needs far less.
pub const MIN_REPORT_INTERVAL: Duration = Duration::from_millis(2);

/// Publishes this process's [`Health`] reports with increasing sequence numbers, at most one
/// per [`MIN_REPORT_INTERVAL`] while the state stays the same, and at least one per
/// [`HEARTBEAT`].
pub struct HealthReporter {
    producer: Producer<HealthTopic>,
    source: Source,
    pid: u32,
    seq: u64,
    restarts: u32,
    /// State, position (time, sequence) and wall time of the last published report.
    last: Option<(HealthState, u64, Option<u64>, Instant)>,
    /// A report was held back by the rate limit (see [`HealthReporter::unsent_due_in`]).
    unsent: bool,
}

/// The progress a process reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Simulation time up to which input is consumed, ns.
    pub t_ns: u64,
    /// Last main-input sequence consumed (`None` before the first sample).
    pub seq: Option<u64>,
    /// Samples received.
    pub received: u64,
    /// Samples rejected.
    pub rejected: u64,
}

impl Progress {
    /// Nothing consumed yet.
    pub const NONE: Progress = Progress {
        t_ns: 0,
        seq: None,
        received: 0,
        rejected: 0,
    };
}

impl HealthReporter {
    /// Opens the health service for `source`; the restart count comes from
    /// [`RESTARTS_ENV`] (set by the supervisor when it restarts a process).
    pub fn create(
        node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
        source: Source,
    ) -> Result<HealthReporter, TransportError> {
        Ok(HealthReporter {
            producer: Producer::create(node)?,
            source,
            pid: std::process::id(),
            seq: 0,
            restarts: restarts_from_env(),
            last: None,
            unsent: false,
        })
    }

    /// Publishes a report, unless it only repeats the last one within [`HEARTBEAT`] or comes
    /// within [`MIN_REPORT_INTERVAL`] of it in the same state (then it is held back: call
    /// again, with the same or newer progress, once [`HealthReporter::unsent_due_in`] has
    /// passed). A change of state is always published at once.
    pub fn report(&mut self, state: HealthState, p: Progress) -> Result<(), TransportError> {
        let now = Instant::now();
        if let Some((s, t_ns, seq, at)) = self.last
            && s == state
        {
            let since = now.saturating_duration_since(at);
            let moved = (t_ns, seq) != (p.t_ns, p.seq);
            if (!moved && since < HEARTBEAT) || (moved && since < MIN_REPORT_INTERVAL) {
                self.unsent |= moved;
                return Ok(());
            }
        }
        self.last = Some((state, p.t_ns, p.seq, now));
        self.unsent = false;
        let h = Health {
            header: Header::new(self.source, self.seq, p.t_ns),
            pid: self.pid,
            state: state as u32,
            progress_t_ns: p.t_ns,
            progress_seq: p.seq.unwrap_or(u64::MAX),
            received: p.received,
            rejected: p.rejected,
            restarts: self.restarts,
            _pad: 0,
        };
        self.seq += 1;
        self.producer.send(&h).map(|_| ())
    }

    /// When a report held back by the rate limit may go out (`None`: nothing held back); a
    /// process that waits for input should wake by then and report again.
    pub fn unsent_due_in(&self) -> Option<Duration> {
        match self.last {
            Some((_, _, _, at)) if self.unsent => {
                Some(MIN_REPORT_INTERVAL.saturating_sub(at.elapsed()))
            }
            _ => None,
        }
    }
}
