//! Heartbeats: each process publishes its state and progress on the health service.

use smsnav_msgs::topics::HealthTopic;
use smsnav_msgs::{Header, Health, HealthState, MsgsError, Producer, Source};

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

/// Publishes this process's [`Health`] reports with increasing sequence numbers.
pub struct HealthReporter {
    producer: Producer<HealthTopic>,
    source: Source,
    pid: u32,
    seq: u64,
    restarts: u32,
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
    ) -> Result<HealthReporter, MsgsError> {
        Ok(HealthReporter {
            producer: Producer::create(node)?,
            source,
            pid: std::process::id(),
            seq: 0,
            restarts: restarts_from_env(),
        })
    }

    /// Publishes one report.
    pub fn report(&mut self, state: HealthState, p: Progress) -> Result<(), MsgsError> {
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
}
