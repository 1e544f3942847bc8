//! The loop of a process that consumes several streams (the estimator; the probes): one
//! WaitSet over every input's listener (no busy polling), validation, in-order checks per
//! stream, hand-over of every valid sample in simulation-time order, and progress reports for
//! truth's flow control as the **minimum** over the inputs (the tap's first version reported
//! one input and lost the other's samples).

use crate::health::{HealthReporter, Progress};
use crate::transport::{Consumer, LatencySummary, Received, Shape};
use crate::{ProcessError, shutdown_requested};
use anyhow::anyhow;
use iceoryx2::prelude::*;
use smsnav_msgs::{FLAG_END_OF_RUN, HealthState, Topic};
use std::time::Duration;

/// Per-stream counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCounts {
    /// Valid samples handed over.
    pub samples: u64,
    /// Samples rejected by validation.
    pub rejected: u64,
    /// Samples out of order (a sequence number already passed: duplicates, time going
    /// backwards), skipped.
    pub out_of_order: u64,
    /// Samples never received (gaps in the sequence numbers: lost to a full buffer or never
    /// published, e.g. a failed filter step); the stream goes on after a gap.
    pub missed: u64,
}

/// One input stream whose samples become `E`.
pub trait InputStream<E> {
    /// The stream's listener (attached to the follower's WaitSet).
    fn listener(&self) -> &iceoryx2::port::listener::Listener<ipc::Service>;
    /// Drains the stream: every valid, in-order sample as `(t_ns, E)`.
    fn drain(&self, out: &mut Vec<(u64, E)>) -> Result<(), ProcessError>;
    /// Time of the last sample handed over, ns.
    fn last_t_ns(&self) -> Option<u64>;
    /// Whether the end of the run was seen.
    fn ended(&self) -> bool;
    /// Counters.
    fn counts(&self) -> StreamCounts;
    /// Samples received (valid or not).
    fn received(&self) -> u64;
    /// The stream's name in logs.
    fn name(&self) -> &'static str;
    /// Send-to-receive delays of its samples so far.
    fn latency(&self) -> Option<LatencySummary>;
    /// Whether the stream takes part in progress and the end of the run (an auxiliary
    /// stream, e.g. health, without an end does not).
    fn paces(&self) -> bool {
        true
    }
}

#[derive(Debug, Default)]
struct Order {
    next: Option<u64>,
    last_t: Option<u64>,
    end: bool,
    counts: StreamCounts,
}

impl Order {
    /// Whether a sample with `header` comes after the last one (the first one received
    /// starts the stream: a restarted consumer resumes from the history's oldest sample).
    fn accept(&mut self, name: &str, h: &smsnav_msgs::Header) -> bool {
        if let Some(n) = self.next {
            if h.seq < n {
                self.counts.out_of_order += 1;
                tracing::warn!(
                    stream = name,
                    seq = h.seq,
                    expected = n,
                    "sample out of order, skipped"
                );
                return false;
            }
            if h.seq > n {
                self.counts.missed += h.seq - n;
                tracing::warn!(stream = name, seq = h.seq, expected = n, "samples missed");
            }
        }
        self.next = Some(h.seq.saturating_add(1));
        self.last_t = Some(h.t_sim_ns);
        self.end |= h.flags & FLAG_END_OF_RUN != 0;
        self.counts.samples += 1;
        true
    }

    /// A rejected sample whose sequence header is valid on its own is handled — by rejecting
    /// it — when it is exactly the next one expected: the stream's progress moves past it
    /// (its producer may be waiting for that progress: the image chain's renderer). Any other
    /// rejected sample leaves the order as it was (its numbers are not to be trusted).
    fn pass_rejected(&mut self, h: &smsnav_msgs::Header) {
        if self.next == Some(h.seq) && self.last_t.is_none_or(|t| h.t_sim_ns >= t) {
            self.next = Some(h.seq.saturating_add(1));
            self.last_t = Some(h.t_sim_ns);
            self.end |= h.flags & FLAG_END_OF_RUN != 0;
        }
    }
}

/// One stream of topic `T` whose valid, in-order samples become `E` through `map` (the
/// topic's header — `()` for a fixed-size payload — and payload). The map runs while the
/// sample is borrowed from shared memory: a stateful map (`F` a closure, e.g. the marker
/// extractor's) reads a large payload in place and hands over only what it made of it.
pub struct Stream<T: Topic, E, F = fn(&<T as Topic>::Header, &<T as Topic>::Payload) -> E>
where
    T::Payload: Shape<T::Header>,
    F: FnMut(&T::Header, &T::Payload) -> E,
{
    name: &'static str,
    consumer: Consumer<T>,
    map: std::cell::RefCell<F>,
    order: std::cell::RefCell<Order>,
}

impl<T: Topic, E, F> Stream<T, E, F>
where
    T::Payload: Shape<T::Header>,
    F: FnMut(&T::Header, &T::Payload) -> E,
{
    /// Subscribes to `T` on `node`.
    pub fn create(
        node: &Node<ipc::Service>,
        name: &'static str,
        map: F,
    ) -> Result<Self, ProcessError> {
        Ok(Stream {
            name,
            consumer: Consumer::<T>::create(node)?,
            map: std::cell::RefCell::new(map),
            order: std::cell::RefCell::new(Order::default()),
        })
    }
}

impl<T: Topic, E, F> InputStream<E> for Stream<T, E, F>
where
    T::Payload: Shape<T::Header>,
    F: FnMut(&T::Header, &T::Payload) -> E,
{
    fn listener(&self) -> &iceoryx2::port::listener::Listener<ipc::Service> {
        self.consumer.listener()
    }
    fn drain(&self, out: &mut Vec<(u64, E)>) -> Result<(), ProcessError> {
        self.consumer.drain_wakeups()?;
        let mut order = self.order.borrow_mut();
        let mut map = self.map.borrow_mut();
        while let Some(r) = self.consumer.try_recv()? {
            match r {
                Received::Valid(s) => {
                    let (h, p) = Consumer::<T>::parts(&s);
                    let seq = T::seq_header(h, p);
                    if order.accept(self.name, seq) {
                        out.push((seq.t_sim_ns, (*map)(h, p)));
                    }
                }
                Received::Invalid(e) => {
                    order.counts.rejected += 1;
                    tracing::warn!(stream = self.name, "rejected sample: {e}");
                    if let Some(h) = self.consumer.take_rejected_header() {
                        order.pass_rejected(&h);
                    }
                }
            }
        }
        Ok(())
    }
    fn last_t_ns(&self) -> Option<u64> {
        self.order.borrow().last_t
    }
    fn ended(&self) -> bool {
        self.order.borrow().end
    }
    fn counts(&self) -> StreamCounts {
        self.order.borrow().counts
    }
    fn received(&self) -> u64 {
        self.consumer.received()
    }
    fn name(&self) -> &'static str {
        self.name
    }
    fn latency(&self) -> Option<LatencySummary> {
        self.consumer.latency().summary()
    }
}

/// An auxiliary stream with many publishers (health): every valid sample is handed over as it
/// comes, without sequence checks, and it does not pace progress or the end.
pub struct Auxiliary<T: Topic, E>
where
    T::Payload: Shape<T::Header>,
{
    consumer: Consumer<T>,
    map: fn(&T::Header, &T::Payload) -> E,
    counts: std::cell::Cell<StreamCounts>,
}

impl<T: Topic, E> Auxiliary<T, E>
where
    T::Payload: Shape<T::Header>,
{
    /// Subscribes to `T` on `node`.
    pub fn create(
        node: &Node<ipc::Service>,
        map: fn(&T::Header, &T::Payload) -> E,
    ) -> Result<Self, ProcessError> {
        Ok(Auxiliary {
            consumer: Consumer::<T>::create(node)?,
            map,
            counts: Default::default(),
        })
    }
}

impl<T: Topic, E> InputStream<E> for Auxiliary<T, E>
where
    T::Payload: Shape<T::Header>,
{
    fn listener(&self) -> &iceoryx2::port::listener::Listener<ipc::Service> {
        self.consumer.listener()
    }
    fn drain(&self, out: &mut Vec<(u64, E)>) -> Result<(), ProcessError> {
        self.consumer.drain_wakeups()?;
        let mut c = self.counts.get();
        while let Some(r) = self.consumer.try_recv()? {
            match r {
                Received::Valid(s) => {
                    c.samples += 1;
                    let (h, p) = Consumer::<T>::parts(&s);
                    out.push((T::seq_header(h, p).t_sim_ns, (self.map)(h, p)));
                }
                Received::Invalid(_) => c.rejected += 1,
            }
        }
        self.counts.set(c);
        Ok(())
    }
    fn last_t_ns(&self) -> Option<u64> {
        None
    }
    fn ended(&self) -> bool {
        false
    }
    fn counts(&self) -> StreamCounts {
        self.counts.get()
    }
    fn received(&self) -> u64 {
        self.consumer.received()
    }
    fn name(&self) -> &'static str {
        "health"
    }
    fn latency(&self) -> Option<LatencySummary> {
        self.consumer.latency().summary()
    }
    fn paces(&self) -> bool {
        false
    }
}

/// What [`follow_inputs`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FollowedInputs {
    /// Per stream, in the order given.
    pub streams: Vec<StreamCounts>,
}

/// Follows `streams` until every one has seen the end of the run (or a termination signal, or
/// `deadline`):
/// each batch's samples go to `handle` in simulation-time order (ties in stream order), then
/// `after_batch` runs; progress is reported after every batch as the minimum over the pacing
/// streams of their last sample's time, in truth samples of `truth_period_ns` (for truth's flow
/// control; a stream that has seen nothing yet holds progress at "none"), capped at the time
/// `after_batch` returns, if any (a consumer that has not yet made its input durable, the
/// logger, reports only what it committed, so that a restart finds the rest in history).
pub fn follow_inputs<E>(
    reporter: &mut HealthReporter,
    truth_period_ns: u64,
    deadline: Option<std::time::Instant>,
    streams: &[&dyn InputStream<E>],
    mut handle: impl FnMut(E) -> Result<(), ProcessError>,
    mut after_batch: impl FnMut() -> Result<Option<u64>, ProcessError>,
) -> Result<FollowedInputs, ProcessError> {
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("create waitset: {e:?}"))?;
    let mut guards = Vec::with_capacity(streams.len());
    for s in streams.iter() {
        guards.push(
            waitset
                .attach_notification(s.listener())
                .map_err(|e| anyhow!("attach listener: {e:?}"))?,
        );
    }
    reporter.report(HealthState::Ready, Progress::NONE)?;
    let mut batch: Vec<(u64, usize, E)> = Vec::new();
    let mut drained: Vec<(u64, E)> = Vec::new();
    loop {
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Stop,
                reporter
                    .unsent_due_in()
                    .unwrap_or(Duration::from_millis(100)),
            )
            .map_err(|e| anyhow!("wait: {e:?}"))?;
        batch.clear();
        for (k, s) in streams.iter().enumerate() {
            drained.clear();
            s.drain(&mut drained)?;
            batch.extend(drained.drain(..).map(|(t, e)| (t, k, e)));
        }
        batch.sort_by_key(|(t, k, _)| (*t, *k));
        for (_, _, e) in batch.drain(..) {
            handle(e)?;
        }
        let cap = after_batch()?;
        let pacing = || streams.iter().filter(|s| s.paces());
        let min_t = pacing()
            .map(|s| s.last_t_ns())
            .collect::<Option<Vec<u64>>>()
            .and_then(|v| v.into_iter().min())
            .map(|t| cap.map_or(t, |c| t.min(c)));
        let progress = Progress {
            t_ns: min_t.unwrap_or(0),
            seq: min_t.map(|t| t / truth_period_ns.max(1)),
            received: streams.iter().map(|s| s.received()).sum(),
            rejected: streams.iter().map(|s| s.counts().rejected).sum(),
        };
        let done = FollowedInputs {
            streams: streams.iter().map(|s| s.counts()).collect(),
        };
        if pacing().all(|s| s.ended()) {
            reporter.report(HealthState::Finished, progress)?;
            log_latency(streams);
            return Ok(done);
        }
        reporter.report(HealthState::Running, progress)?;
        if shutdown_requested() {
            reporter.report(HealthState::Failed, progress)?;
            return Err(anyhow!("interrupted by a termination signal").into());
        }
        if deadline.is_some_and(|d| std::time::Instant::now() > d) {
            reporter.report(HealthState::Failed, progress)?;
            return Err(anyhow!(
                "timed out; samples per stream: {:?}",
                done.streams.iter().map(|c| c.samples).collect::<Vec<_>>()
            )
            .into());
        }
    }
}

/// One log line per input stream: its send-to-receive delays over the run (the pipeline's
/// per-hop latency; `scripts/bench-pipeline.sh` collects them from the processes' logs).
fn log_latency<E>(streams: &[&dyn InputStream<E>]) {
    for s in streams {
        if let Some(l) = s.latency() {
            tracing::info!(
                stream = s.name(),
                n = l.n,
                p50_us = l.p50_us,
                p99_us = l.p99_us,
                max_us = l.max_us,
                "input latency"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use smsnav_msgs::{Header, Source};

    fn h(seq: u64) -> Header {
        Header::new(Source::Render, seq, seq * 1_000_000_000)
    }

    /// A rejected sample moves its stream on only when it is the very next one (a renderer
    /// waits for that progress); a rejected sample out of sequence changes nothing.
    #[test]
    fn a_rejected_sample_moves_the_stream_on_only_in_sequence() {
        let mut o = Order::default();
        assert!(o.accept("s", &h(0)));
        o.pass_rejected(&h(1));
        assert_eq!((o.next, o.last_t), (Some(2), Some(1_000_000_000)));
        assert_eq!(o.counts.samples, 1, "a rejected sample is no sample");
        o.pass_rejected(&h(7));
        assert_eq!(
            o.next,
            Some(2),
            "a rejected header out of sequence is not trusted"
        );
        assert!(o.accept("s", &h(2)));
        assert_eq!(o.counts.missed, 0);
    }
}
