//! Application-level flow control (DESIGN "Time, determinism and flow control").
//!
//! A producer running as fast as possible must not overrun its consumers' buffers, and a dead or
//! hung consumer must not block it forever (iceoryx2's blocking delivery can hang a publisher on a
//! killed subscriber, see ipc-rerun-notes). So consumers publish their progress in [`Health`]
//! reports and the producer asks the gate before each send:
//!
//! * a consumer is **live** while its reports keep arriving within `grace` and it is not finished;
//! * the producer may send sample `seq` when `seq ≤ min(live progress) + window`;
//! * a consumer silent for longer than `grace` is dropped (the producer continues without it); a
//!   restarted consumer re-joins with its next report.
//!
//! Time is passed in, so the gate is pure and testable without clocks.
//!
//! [`Health`]: smsnav_msgs::Health

use smsnav_msgs::{Health, HealthState};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy)]
struct ConsumerState {
    /// Next sequence number the consumer still needs (0 before its first sample).
    needs_seq: u64,
    last_report: Instant,
    finished: bool,
    /// Already reported by [`FlowGate::take_dropped`] (cleared by its next report).
    dropped: bool,
}

/// Credit window over the progress of a set of consumers, keyed by (source code, pid).
#[derive(Debug, Clone)]
pub struct FlowGate {
    window: u64,
    grace: Duration,
    consumers: BTreeMap<(u32, u32), ConsumerState>,
}

/// What the gate says about the next send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Send now.
    Go,
    /// Wait for progress from the slowest live consumer (its key).
    Wait {
        /// Source code of the slowest consumer.
        source: u32,
        /// Its pid.
        pid: u32,
    },
}

impl FlowGate {
    /// A gate allowing `window` samples of lag, dropping consumers silent for `grace`.
    pub fn new(window: u64, grace: Duration) -> FlowGate {
        FlowGate {
            window,
            grace,
            consumers: BTreeMap::new(),
        }
    }

    /// Records a health report received at `now`. Reports of finished or failed processes remove
    /// them from the gate. A report of a new process of a role (source) supersedes its
    /// predecessor's entry: a run has one process per role, so the predecessor is dead (a
    /// restart), and waiting out its grace period would only stall the run. Probes, which may
    /// run side by side, keep one entry each.
    pub fn observe(&mut self, report: &Health, now: Instant) {
        let key = (report.header.source, report.pid);
        if report.header.source != smsnav_msgs::Source::Probe as u32 {
            self.consumers
                .retain(|&(source, pid), _| source != key.0 || pid == key.1);
        }
        let finished = matches!(
            HealthState::try_from(report.state),
            Ok(HealthState::Finished | HealthState::Failed) | Err(_)
        );
        let needs_seq = if report.progress_seq == u64::MAX {
            0
        } else {
            report.progress_seq.saturating_add(1)
        };
        let entry = self.consumers.entry(key).or_insert(ConsumerState {
            needs_seq,
            last_report: now,
            finished,
            dropped: false,
        });
        entry.needs_seq = entry.needs_seq.max(needs_seq);
        entry.last_report = now;
        entry.finished = finished;
        entry.dropped = false;
    }

    /// Consumers that fell silent for longer than the grace period since the last call, each
    /// reported once per silence as `(source code, pid, silent for)`: the producer's record that
    /// it stopped waiting for them.
    pub fn take_dropped(&mut self, now: Instant) -> Vec<(u32, u32, Duration)> {
        let grace = self.grace;
        let mut out = Vec::new();
        for (&(source, pid), c) in self.consumers.iter_mut() {
            let silent = now.saturating_duration_since(c.last_report);
            if !c.finished && !c.dropped && silent > grace {
                c.dropped = true;
                out.push((source, pid, silent));
            }
        }
        out
    }

    /// Number of consumers considered live at `now`.
    pub fn live(&self, now: Instant) -> usize {
        self.consumers
            .values()
            .filter(|c| self.is_live(c, now))
            .count()
    }

    fn is_live(&self, c: &ConsumerState, now: Instant) -> bool {
        !c.finished && now.saturating_duration_since(c.last_report) <= self.grace
    }

    /// The first sample some live consumer still needs (`None` without live consumers): where
    /// a restarted producer resumes publishing.
    pub fn first_needed(&self, now: Instant) -> Option<u64> {
        self.consumers
            .values()
            .filter(|c| self.is_live(c, now))
            .map(|c| c.needs_seq)
            .min()
    }

    /// Whether sample `seq` may be sent at `now`.
    pub fn verdict(&self, seq: u64, now: Instant) -> Verdict {
        let slowest = self
            .consumers
            .iter()
            .filter(|(_, c)| self.is_live(c, now))
            .min_by_key(|(_, c)| c.needs_seq);
        match slowest {
            Some((&(source, pid), c)) if seq >= c.needs_seq.saturating_add(self.window) => {
                Verdict::Wait { source, pid }
            }
            _ => Verdict::Go,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use smsnav_msgs::{Header, Source};

    fn report(source: Source, pid: u32, progress_seq: u64, state: HealthState) -> Health {
        Health {
            header: Header::new(source, 0, 0),
            pid,
            state: state as u32,
            progress_seq,
            ..Health::default()
        }
    }

    #[test]
    fn producer_waits_for_the_slowest_live_consumer() {
        let t0 = Instant::now();
        let mut g = FlowGate::new(10, Duration::from_secs(1));
        assert_eq!(
            g.verdict(1_000, t0),
            Verdict::Go,
            "no consumer: nothing to wait for"
        );
        g.observe(&report(Source::Camera, 1, u64::MAX, HealthState::Ready), t0);
        g.observe(&report(Source::Logger, 2, 50, HealthState::Running), t0);
        assert_eq!(g.verdict(9, t0), Verdict::Go);
        assert_eq!(
            g.verdict(10, t0),
            Verdict::Wait {
                source: Source::Camera as u32,
                pid: 1
            }
        );
        g.observe(&report(Source::Camera, 1, 40, HealthState::Running), t0);
        // camera now needs 41, logger 51: the camera still bounds the window
        assert_eq!(g.verdict(50, t0), Verdict::Go);
        assert_eq!(
            g.verdict(51, t0),
            Verdict::Wait {
                source: Source::Camera as u32,
                pid: 1
            }
        );
        g.observe(&report(Source::Camera, 1, 60, HealthState::Running), t0);
        assert_eq!(g.verdict(60, t0), Verdict::Go);
        assert_eq!(
            g.verdict(61, t0),
            Verdict::Wait {
                source: Source::Logger as u32,
                pid: 2
            }
        );
    }

    #[test]
    fn a_silent_consumer_is_dropped_after_the_grace_period_and_can_rejoin() {
        let t0 = Instant::now();
        let mut g = FlowGate::new(5, Duration::from_millis(500));
        g.observe(&report(Source::Estimator, 7, 0, HealthState::Running), t0);
        let t1 = t0 + Duration::from_millis(400);
        assert!(matches!(g.verdict(100, t1), Verdict::Wait { .. }));
        let t2 = t0 + Duration::from_millis(600);
        assert_eq!(g.live(t2), 0);
        assert_eq!(g.verdict(100, t2), Verdict::Go);
        // the drop is reported once
        let dropped = g.take_dropped(t2);
        assert_eq!(dropped.len(), 1);
        assert_eq!((dropped[0].0, dropped[0].1), (Source::Estimator as u32, 7));
        assert!(dropped[0].2 > Duration::from_millis(500));
        assert!(g.take_dropped(t2 + Duration::from_secs(1)).is_empty());
        // a restart (new pid) re-joins with its progress
        g.observe(&report(Source::Estimator, 8, 90, HealthState::Running), t2);
        assert_eq!(g.verdict(95, t2), Verdict::Go);
        assert!(matches!(g.verdict(96, t2), Verdict::Wait { pid: 8, .. }));
    }

    #[test]
    fn a_restarted_consumer_supersedes_its_dead_predecessor() {
        let t0 = Instant::now();
        let mut g = FlowGate::new(5, Duration::from_secs(30));
        g.observe(&report(Source::Logger, 7, 10, HealthState::Running), t0);
        g.observe(&report(Source::Camera, 3, 100, HealthState::Running), t0);
        // the logger is killed; its successor reports a lower (committed) progress
        g.observe(&report(Source::Logger, 8, 4, HealthState::Running), t0);
        assert_eq!(g.live(t0), 2, "the dead logger still counted");
        assert_eq!(g.verdict(9, t0), Verdict::Go);
        assert_eq!(
            g.verdict(10, t0),
            Verdict::Wait {
                source: Source::Logger as u32,
                pid: 8
            }
        );
        // probes side by side keep their own entries
        g.observe(&report(Source::Probe, 20, 50, HealthState::Running), t0);
        g.observe(&report(Source::Probe, 21, 60, HealthState::Running), t0);
        assert_eq!(g.live(t0), 4);
    }

    #[test]
    fn finished_consumers_and_stale_reports_do_not_hold_the_producer() {
        let t0 = Instant::now();
        let mut g = FlowGate::new(5, Duration::from_secs(10));
        g.observe(&report(Source::Camera, 1, 3, HealthState::Running), t0);
        // a reordered older report does not move progress backwards
        g.observe(&report(Source::Camera, 1, 1, HealthState::Running), t0);
        assert_eq!(g.verdict(8, t0), Verdict::Go);
        assert!(matches!(g.verdict(9, t0), Verdict::Wait { .. }));
        g.observe(&report(Source::Camera, 1, 3, HealthState::Finished), t0);
        assert_eq!(g.verdict(1_000, t0), Verdict::Go);
    }
}
