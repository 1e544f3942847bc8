//! Typed endpoints over one run's iceoryx2 domain: a producer is a publisher plus the notifier
//! of the paired wake-up event; a consumer is a subscriber plus its listener (to attach to a
//! `WaitSet`), validating every sample and counting what it received and rejected. One
//! generic [`Producer`] and [`Consumer`] serve every [`Topic`], fixed-size payloads and slices
//! alike: what differs between the two (iceoryx2 types them apart) is the [`Shape`] of the
//! payload. Receiving takes `&self`, so a consumer can stay attached to a `WaitSet` (whose guard
//! borrows the listener) while it is drained.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use smsnav_msgs::{ServiceSpec, Topic, ValidationError};
use std::cell::Cell;
use std::fmt::Debug;
use std::time::{Duration, Instant};

pub(crate) type Ipc = ipc::Service;

/// Errors of the transport layer (the run's domain, opening services, sending, receiving).
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The run id does not satisfy the naming rule.
    #[error("invalid run id {id:?}: {reason}")]
    InvalidRunId {
        /// The rejected id.
        id: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// An iceoryx2 call failed; `what` names the operation and the service.
    #[error("iceoryx2: {what}: {detail}")]
    Transport {
        /// Operation and service.
        what: String,
        /// iceoryx2's error, formatted.
        detail: String,
    },
    /// A slice payload longer than its service allows.
    #[error("{service}: {len} items exceed the capacity {capacity}")]
    SliceTooLong {
        /// Service name.
        service: &'static str,
        /// Requested length.
        len: usize,
        /// Capacity.
        capacity: usize,
    },
    /// Removing a run's shared-memory domain while processes of the run are alive.
    #[error("run {run_id}: {alive} node(s) still alive, refusing to remove the IPC domain")]
    DomainInUse {
        /// Run id.
        run_id: String,
        /// Number of alive nodes.
        alive: usize,
    },
    /// A run directory this user cannot trust: another user's, writable by others, or not a
    /// plain directory (a shared `/tmp` lets anybody create one first).
    #[error("{path}: {problem}; refusing to run in it (remove it, or choose another run id)")]
    UntrustedDirectory {
        /// The directory.
        path: String,
        /// What is wrong with it.
        problem: String,
    },
    /// File-system error while cleaning a domain.
    #[error("cleaning {path}: {source}")]
    Io {
        /// Path being removed.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
}

pub(crate) fn transport<E: Debug, S: Into<String>>(
    what: impl FnOnce() -> S,
) -> impl FnOnce(E) -> TransportError {
    // `what` runs only on failure: on the per-sample paths an eager description allocated and
    // formatted a string for every send and receive
    move |e| TransportError::Transport {
        what: what().into(),
        detail: format!("{e:?}"),
    }
}

/// Transport metadata in every sample's iceoryx2 user header (never part of a payload, so
/// nothing downstream can depend on it): when the producer sent it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("smsnav::Stamp/v1")]
pub struct Stamp {
    /// Wall clock at send, ns since the Unix epoch (one clock for every process of a run).
    pub sent_unix_ns: u64,
}

impl Stamp {
    fn now() -> Stamp {
        Stamp {
            sent_unix_ns: unix_ns(),
        }
    }
}

fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The user header of a slice topic: the transport's [`Stamp`] and the topic's own header.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stamped<H> {
    /// When it was sent.
    pub stamp: Stamp,
    /// The topic's header.
    pub header: H,
}

// SAFETY: `repr(C)` of two `ZeroCopySend` fields (plain data, no pointers, no Drop).
unsafe impl<H: ZeroCopySend> ZeroCopySend for Stamped<H> {}

/// Publish-to-receive delays of one consumer's samples (the wall clock between the
/// producer's send and this consumer's receive: transport, wake-up and queueing).
#[derive(Debug, Default)]
pub struct Latency {
    us: std::cell::RefCell<Vec<u32>>,
}

/// Order statistics of a [`Latency`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencySummary {
    /// Samples measured.
    pub n: usize,
    /// Median, µs.
    pub p50_us: u32,
    /// 99th percentile, µs.
    pub p99_us: u32,
    /// Largest, µs.
    pub max_us: u32,
}

impl Latency {
    /// Most delays kept (beyond it, only the first ones count).
    const CAPACITY: usize = 1 << 21;

    fn record(&self, stamp: &Stamp) {
        let mut v = self.us.borrow_mut();
        if v.len() < Self::CAPACITY && stamp.sent_unix_ns > 0 {
            let d = unix_ns().saturating_sub(stamp.sent_unix_ns) / 1000;
            v.push(d.min(u32::MAX as u64) as u32);
        }
    }

    /// Median, 99th percentile and maximum so far (`None` before the first sample).
    pub fn summary(&self) -> Option<LatencySummary> {
        let mut v = self.us.borrow().clone();
        if v.is_empty() {
            return None;
        }
        v.sort_unstable();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some(LatencySummary {
            n: v.len(),
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: v[v.len() - 1],
        })
    }
}

/// The user header of every sample: the transport's [`Stamp`] and the topic's own header.
type Hdr<T> = Stamped<<T as Topic>::Header>;
/// A received sample of topic `T` (zero-copy, still in shared memory).
pub type TopicSample<T> = Sample<Ipc, <T as Topic>::Payload, Hdr<T>>;

/// How a payload type is laid out in a sample: a fixed-size value or a slice of items.
/// iceoryx2 opens, loans, receives and reads the two through different impls; this trait
/// names those few calls once, so every endpoint above is written once.
pub trait Shape<H: Debug + Copy + Default + ZeroCopySend>: Debug + IceoryxSend + 'static {
    /// Opens or creates the service.
    fn open(
        b: PubSubBuilder<Self, Stamped<H>, Ipc>,
    ) -> Result<PortFactory<Ipc, Self, Stamped<H>>, String>;
    /// Creates a publisher for samples of up to `max_len` items.
    fn publisher(
        f: &PortFactory<Ipc, Self, Stamped<H>>,
        max_len: usize,
    ) -> Result<Publisher<Ipc, Self, Stamped<H>>, String>;
    /// Loans a sample, writes `header` and `value` into it in place and sends it.
    fn publish(
        p: &Publisher<Ipc, Self, Stamped<H>>,
        header: Stamped<H>,
        value: &Self,
    ) -> Result<usize, String>;
    /// The next sample, if any.
    fn receive(
        s: &Subscriber<Ipc, Self, Stamped<H>>,
    ) -> Result<Option<Sample<Ipc, Self, Stamped<H>>>, String>;
    /// The payload of a received sample.
    fn payload(s: &Sample<Ipc, Self, Stamped<H>>) -> &Self;
    /// Items in `value` (1 for a fixed-size payload).
    fn items(value: &Self) -> usize;
}

impl<H: Debug + Copy + Default + ZeroCopySend, P: Debug + Copy + ZeroCopySend + 'static> Shape<H>
    for P
{
    fn open(
        b: PubSubBuilder<P, Stamped<H>, Ipc>,
    ) -> Result<PortFactory<Ipc, P, Stamped<H>>, String> {
        b.open_or_create().map_err(|e| format!("{e:?}"))
    }
    fn publisher(
        f: &PortFactory<Ipc, P, Stamped<H>>,
        _: usize,
    ) -> Result<Publisher<Ipc, P, Stamped<H>>, String> {
        f.publisher_builder().create().map_err(|e| format!("{e:?}"))
    }
    fn publish(
        p: &Publisher<Ipc, P, Stamped<H>>,
        header: Stamped<H>,
        value: &P,
    ) -> Result<usize, String> {
        let mut sample = p.loan_uninit().map_err(|e| format!("loan: {e:?}"))?;
        *sample.user_header_mut() = header;
        sample
            .write_payload(*value)
            .send()
            .map_err(|e| format!("send: {e:?}"))
    }
    fn receive(
        s: &Subscriber<Ipc, P, Stamped<H>>,
    ) -> Result<Option<Sample<Ipc, P, Stamped<H>>>, String> {
        s.receive().map_err(|e| format!("{e:?}"))
    }
    fn payload(s: &Sample<Ipc, P, Stamped<H>>) -> &P {
        s.payload()
    }
    fn items(_: &P) -> usize {
        1
    }
}

impl<H: Debug + Copy + Default + ZeroCopySend, I: Debug + Copy + ZeroCopySend + 'static> Shape<H>
    for [I]
{
    fn open(
        b: PubSubBuilder<[I], Stamped<H>, Ipc>,
    ) -> Result<PortFactory<Ipc, [I], Stamped<H>>, String> {
        b.open_or_create().map_err(|e| format!("{e:?}"))
    }
    fn publisher(
        f: &PortFactory<Ipc, [I], Stamped<H>>,
        max_len: usize,
    ) -> Result<Publisher<Ipc, [I], Stamped<H>>, String> {
        f.publisher_builder()
            .initial_max_slice_len(max_len)
            .create()
            .map_err(|e| format!("{e:?}"))
    }
    fn publish(
        p: &Publisher<Ipc, [I], Stamped<H>>,
        header: Stamped<H>,
        value: &[I],
    ) -> Result<usize, String> {
        let mut sample = p
            .loan_slice_uninit(value.len())
            .map_err(|e| format!("loan: {e:?}"))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_fn(|i| value[i])
            .send()
            .map_err(|e| format!("send: {e:?}"))
    }
    fn receive(
        s: &Subscriber<Ipc, [I], Stamped<H>>,
    ) -> Result<Option<Sample<Ipc, [I], Stamped<H>>>, String> {
        s.receive().map_err(|e| format!("{e:?}"))
    }
    fn payload(s: &Sample<Ipc, [I], Stamped<H>>) -> &[I] {
        s.payload()
    }
    fn items(value: &[I]) -> usize {
        value.len()
    }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(transport(|| format!("service name {name}")))
}

/// Opens (or creates) the publish–subscribe service of `T` with its QoS.
fn open_service<T: Topic>(
    node: &Node<Ipc>,
) -> Result<PortFactory<Ipc, T::Payload, Hdr<T>>, TransportError>
where
    T::Payload: Shape<T::Header>,
{
    let s = T::SPEC;
    let builder = node
        .service_builder(&service_name(s.name)?)
        .publish_subscribe::<T::Payload>()
        .user_header::<Hdr<T>>()
        .history_size(s.history)
        .subscriber_max_buffer_size(s.subscriber_buffer)
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes);
    <T::Payload as Shape<T::Header>>::open(builder)
        .map_err(transport(|| format!("open service {}", s.name)))
}

fn open_event(
    node: &Node<Ipc>,
    spec: &ServiceSpec,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
    let name = spec.event_name();
    node.service_builder(&service_name(&name)?)
        .event()
        .max_notifiers(spec.max_publishers * 2)
        .max_listeners(spec.max_subscribers * 2)
        .max_nodes(spec.max_nodes)
        .open_or_create()
        .map_err(transport(|| format!("open event service {name}")))
}

/// A received sample: valid (zero-copy, still in shared memory) or rejected by validation.
pub enum Received<S> {
    /// Passed validation.
    Valid(S),
    /// Failed validation; the sample was released and counted.
    Invalid(ValidationError),
}

/// Shortest interval between two wake-ups of [`Producer::send_coalesced`]: a consumer learns
/// of a sample at most this much later (or at its own timeout, if the producer never
/// flushes). A notification is a datagram to every listener and a wake-up of each; at the
/// 100 Hz streams' as-fast-as-possible rate (thousands of samples per second) notifying every
/// sample cost more CPU than the consumers' work.
pub const NOTIFY_COALESCE: Duration = Duration::from_millis(1);

/// Publishes topic `T` and wakes its consumers.
pub struct Producer<T: Topic>
where
    T::Payload: Shape<T::Header>,
{
    publisher: Publisher<Ipc, T::Payload, Hdr<T>>,
    notifier: Notifier<Ipc>,
    /// Wall time of the last notification.
    notified_at: Cell<Option<Instant>>,
    /// A sample went out without a notification ([`Producer::send_coalesced`]).
    unnotified: Cell<bool>,
}

impl<T: Topic> Producer<T>
where
    T::Payload: Shape<T::Header>,
{
    /// Opens (or creates) the service with its QoS and creates the publisher (sized for
    /// [`Topic::MAX_LEN`] items).
    pub fn create(node: &Node<Ipc>) -> Result<Self, TransportError> {
        let s = T::SPEC;
        let publisher =
            <T::Payload as Shape<T::Header>>::publisher(&open_service::<T>(node)?, T::MAX_LEN)
                .map_err(transport(|| format!("create publisher on {}", s.name)))?;
        let notifier = open_event(node, &s)?
            .notifier_builder()
            .create()
            .map_err(transport(|| {
                format!("create notifier on {}", s.event_name())
            }))?;
        Ok(Producer {
            publisher,
            notifier,
            notified_at: Cell::new(None),
            unnotified: Cell::new(false),
        })
    }

    /// Connects subscribers that joined since the last send and delivers the service history to
    /// them (iceoryx2 does this only on send). A producer that pauses, e.g. for flow control,
    /// must call this while it waits, or a late or restarted consumer gets nothing and the
    /// producer waits for it forever.
    pub fn update_connections(&self) -> Result<(), TransportError> {
        self.connect_late_subscribers()?;
        self.notify()
    }

    fn notify(&self) -> Result<(), TransportError> {
        self.notifier
            .notify()
            .map_err(transport(|| format!("notify on {}", T::SPEC.event_name())))?;
        self.notified_at.set(Some(Instant::now()));
        self.unnotified.set(false);
        Ok(())
    }

    /// Wakes the consumers if a sample went out without a notification: a producer that
    /// uses [`Producer::send_coalesced`] calls it before it waits and after its last sample.
    pub fn flush(&self) -> Result<(), TransportError> {
        if self.unnotified.get() {
            self.notify()?;
        }
        Ok(())
    }

    /// Like [`Producer::update_connections`], without waking anyone (a consumer that waits
    /// finds the history at its next timeout): for producers that call it after every batch of
    /// their own inputs, where a notification would wake the others for nothing.
    pub fn connect_late_subscribers(&self) -> Result<(), TransportError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(transport(|| {
            format!("update connections on {}", T::SPEC.name)
        }))
    }

    /// Writes `header` and `payload` into a loaned shared-memory sample (with the send
    /// [`Stamp`]), sends it and notifies. Returns the number of subscribers it reached.
    pub fn send_with(
        &self,
        header: &T::Header,
        payload: &T::Payload,
    ) -> Result<usize, TransportError> {
        let reached = self.publish(header, payload)?;
        self.notify()?;
        Ok(reached)
    }

    /// Like [`Producer::send_with`], but notifies at most once per [`NOTIFY_COALESCE`];
    /// samples in between wait for the next notification or [`Producer::flush`]. For
    /// high-rate streams.
    pub fn send_coalesced_with(
        &self,
        header: &T::Header,
        payload: &T::Payload,
    ) -> Result<usize, TransportError> {
        let reached = self.publish(header, payload)?;
        match self.notified_at.get() {
            Some(at) if at.elapsed() < NOTIFY_COALESCE => self.unnotified.set(true),
            _ => self.notify()?,
        }
        Ok(reached)
    }

    fn publish(&self, header: &T::Header, payload: &T::Payload) -> Result<usize, TransportError> {
        let len = <T::Payload as Shape<T::Header>>::items(payload);
        if len > T::MAX_LEN {
            return Err(TransportError::SliceTooLong {
                service: T::SPEC.name,
                len,
                capacity: T::MAX_LEN,
            });
        }
        let stamped = Stamped {
            stamp: Stamp::now(),
            header: *header,
        };
        <T::Payload as Shape<T::Header>>::publish(&self.publisher, stamped, payload)
            .map_err(transport(|| format!("send on {}", T::SPEC.name)))
    }
}

impl<T: Topic<Payload = [u8]>> Producer<T> {
    /// Loans a sample of `len` bytes (zeroed), lets `fill` write the payload where it lies in
    /// shared memory, sends it with `header` and notifies: the bytes are produced in place and
    /// never copied (the image chain renders straight into the sample). Returns `fill`'s result.
    pub fn send_in_place<R>(
        &self,
        header: &T::Header,
        len: usize,
        fill: impl FnOnce(&mut [u8]) -> R,
    ) -> Result<R, TransportError> {
        if len > T::MAX_LEN {
            return Err(TransportError::SliceTooLong {
                service: T::SPEC.name,
                len,
                capacity: T::MAX_LEN,
            });
        }
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(transport(|| format!("loan on {}", T::SPEC.name)))?;
        let r = fill(sample.payload_mut());
        // stamped once written: the stamp is the send time, as for every other topic
        *sample.user_header_mut() = Stamped {
            stamp: Stamp::now(),
            header: *header,
        };
        sample
            .send()
            .map_err(transport(|| format!("send on {}", T::SPEC.name)))?;
        self.notify()?;
        Ok(r)
    }
}

impl<T: Topic<Header = ()>> Producer<T>
where
    T::Payload: Shape<()>,
{
    /// [`Producer::send_with`] of a fixed-size topic.
    pub fn send(&self, value: &T::Payload) -> Result<usize, TransportError> {
        self.send_with(&(), value)
    }

    /// [`Producer::send_coalesced_with`] of a fixed-size topic.
    pub fn send_coalesced(&self, value: &T::Payload) -> Result<usize, TransportError> {
        self.send_coalesced_with(&(), value)
    }
}

/// Receives topic `T`.
pub struct Consumer<T: Topic>
where
    T::Payload: Shape<T::Header>,
{
    subscriber: Subscriber<Ipc, T::Payload, Hdr<T>>,
    listener: Listener<Ipc>,
    received: Cell<u64>,
    rejected: Cell<u64>,
    rejected_header: Cell<Option<smsnav_msgs::Header>>,
    latency: Latency,
}

impl<T: Topic> Consumer<T>
where
    T::Payload: Shape<T::Header>,
{
    /// Opens (or creates) the service and creates the subscriber; it receives the service's
    /// history first (late joiners and restarted processes catch up).
    pub fn create(node: &Node<Ipc>) -> Result<Self, TransportError> {
        let s = T::SPEC;
        let subscriber = open_service::<T>(node)?
            .subscriber_builder()
            .buffer_size(s.subscriber_buffer)
            .create()
            .map_err(transport(|| format!("create subscriber on {}", s.name)))?;
        let listener = open_event(node, &s)?
            .listener_builder()
            .create()
            .map_err(transport(|| {
                format!("create listener on {}", s.event_name())
            }))?;
        Ok(Consumer {
            subscriber,
            listener,
            received: Cell::new(0),
            rejected_header: Cell::new(None),
            rejected: Cell::new(0),
            latency: Latency::default(),
        })
    }

    /// The listener to attach to a `WaitSet`.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Waits at most `timeout` for a wake-up (a producer's send), consuming it.
    pub fn wait(&self, timeout: Duration) -> Result<(), TransportError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(transport(|| format!("wait on {}", T::SPEC.event_name())))
    }

    /// Consumes pending wake-ups (a WaitSet callback must, or the WaitSet spins).
    pub fn drain_wakeups(&self) -> Result<(), TransportError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(transport(|| {
                format!("listener on {}", T::SPEC.event_name())
            }))
    }

    /// The next sample, validated; `None` when the buffer is empty.
    pub fn try_recv(&self) -> Result<Option<Received<TopicSample<T>>>, TransportError> {
        let Some(sample) = <T::Payload as Shape<T::Header>>::receive(&self.subscriber)
            .map_err(transport(|| format!("receive on {}", T::SPEC.name)))?
        else {
            return Ok(None);
        };
        self.received.set(self.received.get() + 1);
        let header = sample.user_header();
        self.latency.record(&header.stamp);
        let payload = <T::Payload as Shape<T::Header>>::payload(&sample);
        Ok(Some(match T::validate(&header.header, payload) {
            Ok(()) => Received::Valid(sample),
            Err(e) => {
                self.rejected.set(self.rejected.get() + 1);
                let seq = T::seq_header(&header.header, payload);
                self.rejected_header
                    .set(smsnav_msgs::Validate::validate(seq).is_ok().then_some(*seq));
                Received::Invalid(e)
            }
        }))
    }

    /// The sequence header of the last sample rejected by validation, when that header is
    /// valid on its own (the rest of the sample was not), taken once.
    pub fn take_rejected_header(&self) -> Option<smsnav_msgs::Header> {
        self.rejected_header.take()
    }

    /// The topic's header and payload of a received sample.
    pub fn parts(sample: &TopicSample<T>) -> (&T::Header, &T::Payload) {
        (
            &sample.user_header().header,
            <T::Payload as Shape<T::Header>>::payload(sample),
        )
    }

    /// Samples received so far (valid and invalid).
    pub fn received(&self) -> u64 {
        self.received.get()
    }

    /// Samples rejected by validation so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.get()
    }

    /// Send-to-receive delays of the samples received so far.
    pub fn latency(&self) -> &Latency {
        &self.latency
    }
}
