//! Typed endpoints: a producer is a publisher plus the notifier of the paired wake-up event; a
//! consumer is a subscriber plus its listener (to attach to a `WaitSet`), validating every sample
//! and counting what it received and rejected. Receiving takes `&self`, so a consumer can stay
//! attached to a `WaitSet` (whose guard borrows the listener) while it is drained.

use crate::topics::{FixedTopic, ServiceSpec, SliceTopic};
use crate::validate::ValidationError;
use crate::{MsgsError, transport};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::cell::Cell;
use std::time::{Duration, Instant};

type Ipc = ipc::Service;

/// A received fixed-size sample of topic `T` (zero-copy, still in shared memory).
pub type FixedSample<T> = Sample<Ipc, <T as FixedTopic>::Payload, Stamp>;
/// A received slice sample of topic `T`.
pub type SliceSample<T> =
    Sample<Ipc, [<T as SliceTopic>::Item], Stamped<<T as SliceTopic>::Header>>;
type SliceFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    Ipc,
    [<T as SliceTopic>::Item],
    Stamped<<T as SliceTopic>::Header>,
>;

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

fn service_name(name: &str) -> Result<ServiceName, MsgsError> {
    ServiceName::new(name).map_err(transport(|| format!("service name {name}")))
}

fn open_event(
    node: &Node<Ipc>,
    spec: &ServiceSpec,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, MsgsError> {
    let name = spec.event_name();
    node.service_builder(&service_name(&name)?)
        .event()
        .max_notifiers(spec.max_publishers * 2)
        .max_listeners(spec.max_subscribers * 2)
        .max_nodes(spec.max_nodes)
        .open_or_create()
        .map_err(transport(|| format!("open event service {name}")))
}

fn notifier(node: &Node<Ipc>, spec: &ServiceSpec) -> Result<Notifier<Ipc>, MsgsError> {
    open_event(node, spec)?
        .notifier_builder()
        .create()
        .map_err(transport(|| {
            format!("create notifier on {}", spec.event_name())
        }))
}

fn listener(node: &Node<Ipc>, spec: &ServiceSpec) -> Result<Listener<Ipc>, MsgsError> {
    open_event(node, spec)?
        .listener_builder()
        .create()
        .map_err(transport(|| {
            format!("create listener on {}", spec.event_name())
        }))
}

/// A received sample: valid (zero-copy, still in shared memory) or rejected by validation.
pub enum Received<S> {
    /// Passed validation.
    Valid(S),
    /// Failed validation; the sample was released and counted.
    Invalid(ValidationError),
}

/// Publishes a fixed-size topic and wakes its consumers.
pub struct Producer<T: FixedTopic> {
    publisher: Publisher<Ipc, T::Payload, Stamp>,
    notifier: Notifier<Ipc>,
    /// Wall time of the last notification.
    notified_at: Cell<Option<Instant>>,
    /// A sample went out without a notification ([`Producer::send_coalesced`]).
    unnotified: Cell<bool>,
}

/// Shortest interval between two wake-ups of [`Producer::send_coalesced`]: a consumer learns
/// of a sample at most this much later (or at its own timeout, if the producer never
/// flushes). A notification is a datagram to every listener and a wake-up of each; at the
/// 100 Hz streams' as-fast-as-possible rate (thousands of samples per second) notifying every
/// sample cost more CPU than the consumers' work.
pub const NOTIFY_COALESCE: Duration = Duration::from_millis(1);

impl<T: FixedTopic> Producer<T> {
    /// Opens (or creates) the service with its QoS and creates the publisher.
    pub fn create(node: &Node<Ipc>) -> Result<Self, MsgsError> {
        let s = T::SPEC;
        let service = node
            .service_builder(&service_name(s.name)?)
            .publish_subscribe::<T::Payload>()
            .user_header::<Stamp>()
            .history_size(s.history)
            .subscriber_max_buffer_size(s.subscriber_buffer)
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .open_or_create()
            .map_err(transport(|| format!("open service {}", s.name)))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(transport(|| format!("create publisher on {}", s.name)))?;
        Ok(Producer {
            publisher,
            notifier: notifier(node, &s)?,
            notified_at: Cell::new(None),
            unnotified: Cell::new(false),
        })
    }

    /// Connects subscribers that joined since the last send and delivers the service history to
    /// them (iceoryx2 does this only on send). A producer that pauses, e.g. for flow control,
    /// must call this while it waits, or a late or restarted consumer gets nothing and the
    /// producer waits for it forever.
    pub fn update_connections(&self) -> Result<(), MsgsError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(transport(|| {
            format!("update connections on {}", T::SPEC.name)
        }))?;
        self.notify()
    }

    fn notify(&self) -> Result<(), MsgsError> {
        self.notifier
            .notify()
            .map_err(transport(|| format!("notify on {}", T::SPEC.event_name())))?;
        self.notified_at.set(Some(Instant::now()));
        self.unnotified.set(false);
        Ok(())
    }

    /// Wakes the consumers if a sample went out without a notification: a producer that
    /// uses [`Producer::send_coalesced`] calls it before it waits and after its last sample.
    pub fn flush(&self) -> Result<(), MsgsError> {
        if self.unnotified.get() {
            self.notify()?;
        }
        Ok(())
    }

    /// Like [`Producer::update_connections`], without waking anyone (a consumer that waits
    /// finds the history at its next timeout): for producers that call it after every batch of
    /// their own inputs, where a notification would wake the others for nothing.
    pub fn connect_late_subscribers(&self) -> Result<(), MsgsError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(transport(|| {
            format!("update connections on {}", T::SPEC.name)
        }))
    }

    /// Writes `value` into a loaned shared-memory sample, sends it and notifies.
    /// Returns the number of subscribers it reached.
    pub fn send(&self, value: &T::Payload) -> Result<usize, MsgsError> {
        let reached = self.publish(value)?;
        self.notify()?;
        Ok(reached)
    }

    /// Like [`Producer::send`], but notifies at most once per [`NOTIFY_COALESCE`]; samples in
    /// between wait for the next notification or [`Producer::flush`]. For high-rate streams.
    pub fn send_coalesced(&self, value: &T::Payload) -> Result<usize, MsgsError> {
        let reached = self.publish(value)?;
        match self.notified_at.get() {
            Some(at) if at.elapsed() < NOTIFY_COALESCE => self.unnotified.set(true),
            _ => self.notify()?,
        }
        Ok(reached)
    }

    /// Loans, writes `value` and the send [`Stamp`] in place, sends.
    fn publish(&self, value: &T::Payload) -> Result<usize, MsgsError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(transport(|| format!("loan on {}", T::SPEC.name)))?;
        *sample.user_header_mut() = Stamp::now();
        sample
            .write_payload(*value)
            .send()
            .map_err(transport(|| format!("send on {}", T::SPEC.name)))
    }
}

/// Receives a fixed-size topic.
pub struct Consumer<T: FixedTopic> {
    subscriber: Subscriber<Ipc, T::Payload, Stamp>,
    listener: Listener<Ipc>,
    received: Cell<u64>,
    rejected: Cell<u64>,
    latency: Latency,
}

impl<T: FixedTopic> Consumer<T> {
    /// Opens (or creates) the service and creates the subscriber; it receives the service's
    /// history first (late joiners and restarted processes catch up).
    pub fn create(node: &Node<Ipc>) -> Result<Self, MsgsError> {
        let s = T::SPEC;
        let service = node
            .service_builder(&service_name(s.name)?)
            .publish_subscribe::<T::Payload>()
            .user_header::<Stamp>()
            .history_size(s.history)
            .subscriber_max_buffer_size(s.subscriber_buffer)
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .open_or_create()
            .map_err(transport(|| format!("open service {}", s.name)))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(s.subscriber_buffer)
            .create()
            .map_err(transport(|| format!("create subscriber on {}", s.name)))?;
        Ok(Consumer {
            subscriber,
            listener: listener(node, &s)?,
            received: Cell::new(0),
            rejected: Cell::new(0),
            latency: Latency::default(),
        })
    }

    /// The listener to attach to a `WaitSet`.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consumes pending wake-ups (a WaitSet callback must, or the WaitSet spins).
    pub fn drain_wakeups(&self) -> Result<(), MsgsError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(transport(|| {
                format!("listener on {}", T::SPEC.event_name())
            }))
    }

    /// The next sample, validated; `None` when the buffer is empty.
    pub fn try_recv(&self) -> Result<Option<Received<FixedSample<T>>>, MsgsError> {
        let Some(sample) = self
            .subscriber
            .receive()
            .map_err(transport(|| format!("receive on {}", T::SPEC.name)))?
        else {
            return Ok(None);
        };
        self.received.set(self.received.get() + 1);
        self.latency.record(sample.user_header());
        Ok(Some(match crate::Validate::validate(sample.payload()) {
            Ok(()) => Received::Valid(sample),
            Err(e) => {
                self.rejected.set(self.rejected.get() + 1);
                Received::Invalid(e)
            }
        }))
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

/// Publishes a slice topic (user header + items) and wakes its consumers.
pub struct SliceProducer<T: SliceTopic> {
    publisher: Publisher<Ipc, [T::Item], Stamped<T::Header>>,
    notifier: Notifier<Ipc>,
}

fn slice_service<T: SliceTopic>(node: &Node<Ipc>) -> Result<SliceFactory<T>, MsgsError> {
    let s = T::SPEC;
    node.service_builder(&service_name(s.name)?)
        .publish_subscribe::<[T::Item]>()
        .user_header::<Stamped<T::Header>>()
        .history_size(s.history)
        .subscriber_max_buffer_size(s.subscriber_buffer)
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(transport(|| format!("open service {}", s.name)))
}

impl<T: SliceTopic> SliceProducer<T> {
    /// Opens (or creates) the service and creates a publisher sized for [`SliceTopic::MAX_LEN`].
    pub fn create(node: &Node<Ipc>) -> Result<Self, MsgsError> {
        let publisher = slice_service::<T>(node)?
            .publisher_builder()
            .initial_max_slice_len(T::MAX_LEN)
            .create()
            .map_err(transport(|| {
                format!("create publisher on {}", T::SPEC.name)
            }))?;
        Ok(SliceProducer {
            publisher,
            notifier: notifier(node, &T::SPEC)?,
        })
    }

    /// Connects subscribers that joined since the last send (history delivered, nobody
    /// woken), as [`Producer::connect_late_subscribers`].
    pub fn connect_late_subscribers(&self) -> Result<(), MsgsError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(transport(|| {
            format!("update connections on {}", T::SPEC.name)
        }))
    }

    /// Loans `items.len()` slots, writes header and items in place, sends and notifies.
    pub fn send(&self, header: &T::Header, items: &[T::Item]) -> Result<usize, MsgsError> {
        if items.len() > T::MAX_LEN {
            return Err(MsgsError::SliceTooLong {
                service: T::SPEC.name,
                len: items.len(),
                capacity: T::MAX_LEN,
            });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(items.len())
            .map_err(transport(|| format!("loan on {}", T::SPEC.name)))?;
        *sample.user_header_mut() = Stamped {
            stamp: Stamp::now(),
            header: *header,
        };
        let reached = sample
            .write_from_fn(|i| items[i])
            .send()
            .map_err(transport(|| format!("send on {}", T::SPEC.name)))?;
        self.notifier
            .notify()
            .map_err(transport(|| format!("notify on {}", T::SPEC.event_name())))?;
        Ok(reached)
    }
}

/// Receives a slice topic.
pub struct SliceConsumer<T: SliceTopic> {
    subscriber: Subscriber<Ipc, [T::Item], Stamped<T::Header>>,
    listener: Listener<Ipc>,
    received: Cell<u64>,
    rejected: Cell<u64>,
    latency: Latency,
}

impl<T: SliceTopic> SliceConsumer<T> {
    /// Opens (or creates) the service and creates the subscriber (history first).
    pub fn create(node: &Node<Ipc>) -> Result<Self, MsgsError> {
        let subscriber = slice_service::<T>(node)?
            .subscriber_builder()
            .buffer_size(T::SPEC.subscriber_buffer)
            .create()
            .map_err(transport(|| {
                format!("create subscriber on {}", T::SPEC.name)
            }))?;
        Ok(SliceConsumer {
            subscriber,
            listener: listener(node, &T::SPEC)?,
            received: Cell::new(0),
            rejected: Cell::new(0),
            latency: Latency::default(),
        })
    }

    /// The listener to attach to a `WaitSet`.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consumes pending wake-ups.
    pub fn drain_wakeups(&self) -> Result<(), MsgsError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(transport(|| {
                format!("listener on {}", T::SPEC.event_name())
            }))
    }

    /// The next sample, structurally validated; `None` when the buffer is empty.
    pub fn try_recv(&self) -> Result<Option<Received<SliceSample<T>>>, MsgsError> {
        let Some(sample) = self
            .subscriber
            .receive()
            .map_err(transport(|| format!("receive on {}", T::SPEC.name)))?
        else {
            return Ok(None);
        };
        self.received.set(self.received.get() + 1);
        self.latency.record(&sample.user_header().stamp);
        Ok(Some(
            match T::validate(&sample.user_header().header, sample.payload()) {
                Ok(()) => Received::Valid(sample),
                Err(e) => {
                    self.rejected.set(self.rejected.get() + 1);
                    Received::Invalid(e)
                }
            },
        ))
    }

    /// Samples received so far.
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
