//! Typed publishers and subscribers: a publish–subscribe port plus an event port each.

use std::cell::Cell;
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use shared_types::ipc::{Control, DriverStatus, FollowerStatus, Odometry, PlanBuffer, VelocityCommand};

use super::{Ipc, IpcContext, IpcError, Topic};

/// A payload with a sequence number and a monotonic timestamp.
pub trait Stamped: Debug + Copy + ZeroCopySend + 'static {
    /// The sequence number.
    fn seq(&self) -> u64;
    /// The timestamp, ns.
    fn timestamp_ns(&self) -> u64;
    /// Sets both.
    fn stamp(&mut self, seq: u64, timestamp_ns: u64);
}

macro_rules! stamped {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn seq(&self) -> u64 { self.seq }
            fn timestamp_ns(&self) -> u64 { self.timestamp_ns }
            fn stamp(&mut self, seq: u64, timestamp_ns: u64) {
                self.seq = seq;
                self.timestamp_ns = timestamp_ns;
            }
        }
    )*};
}
stamped!(PlanBuffer, VelocityCommand, Odometry, DriverStatus, FollowerStatus, Control);

fn pubsub<T: Stamped>(ctx: &IpcContext, topic: Topic) -> Result<(String, PubSubFactory<Ipc, T, ()>), IpcError> {
    let name = ctx.settings.service_name(topic);
    let service_err = |detail: String| IpcError::Service { service: name.clone(), detail };
    let sname: ServiceName = name.as_str().try_into().map_err(|e| service_err(format!("{e:?}")))?;
    let q = topic.qos();
    let factory = ctx
        .node
        .service_builder(&sname)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .history_size(q.history)
        .subscriber_max_buffer_size(q.buffer)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| service_err(format!("{e:?}")))?;
    Ok((name, factory))
}

fn event(ctx: &IpcContext, name: &str) -> Result<EventFactory<Ipc>, IpcError> {
    let service_err = |detail: String| IpcError::Service { service: format!("{name} (event)"), detail };
    let sname: ServiceName = name.try_into().map_err(|e| service_err(format!("{e:?}")))?;
    ctx.node
        .service_builder(&sname)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| service_err(format!("{e:?}")))
}

/// Publishes `T` on one topic and notifies its listeners.
pub struct Publisher<T: Stamped> {
    name: String,
    publisher: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    _pubsub: PubSubFactory<Ipc, T, ()>,
    _event: EventFactory<Ipc>,
    next_seq: u64,
    sent: u64,
}

impl<T: Stamped> Debug for Publisher<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher").field("name", &self.name).field("sent", &self.sent).finish()
    }
}

impl<T: Stamped> Publisher<T> {
    pub(super) fn open(ctx: &IpcContext, topic: Topic) -> Result<Self, IpcError> {
        let (name, pubsub) = pubsub::<T>(ctx, topic)?;
        let ev = event(ctx, &name)?;
        let port_err = |port, detail: String| IpcError::Port { port, service: name.clone(), detail };
        let publisher = pubsub
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| port_err("publisher", format!("{e:?}")))?;
        let notifier = ev.notifier_builder().create().map_err(|e| port_err("notifier", format!("{e:?}")))?;
        Ok(Self { name, publisher, notifier, _pubsub: pubsub, _event: ev, next_seq: 1, sent: 0 })
    }

    /// Stamps `value` with the next sequence number and `timestamp_ns`, sends it and wakes
    /// the listeners. Returns the sequence number used.
    pub fn publish(&mut self, mut value: T, timestamp_ns: u64) -> Result<u64, IpcError> {
        let seq = self.next_seq;
        value.stamp(seq, timestamp_ns);
        self.publisher
            .send_copy(value)
            .map_err(|e| IpcError::Send { service: self.name.clone(), detail: format!("{e:?}") })?;
        self.next_seq += 1;
        self.sent += 1;
        // A failed wake-up is not a failed send: the receiver still polls on its own period.
        if let Err(e) = self.notifier.notify() {
            tracing::debug!(service = %self.name, error = ?e, "ipc: notify failed");
        }
        Ok(seq)
    }

    /// Samples sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// Counters of a subscriber.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TopicCounters {
    /// Samples read from the queue.
    pub received: u64,
    /// Samples read but skipped because a newer one was in the queue (`take_latest`).
    pub superseded: u64,
    /// Samples never seen: gaps in the sequence numbers (the queue overflowed).
    pub lost: u64,
}

/// Receives `T` from one topic; its listener wakes a waiting thread.
pub struct Subscriber<T: Stamped> {
    name: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    _pubsub: PubSubFactory<Ipc, T, ()>,
    _event: EventFactory<Ipc>,
    last_seq: Cell<Option<u64>>,
    counters: Cell<TopicCounters>,
}

impl<T: Stamped> Debug for Subscriber<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber").field("name", &self.name).field("counters", &self.counters.get()).finish()
    }
}

impl<T: Stamped> Subscriber<T> {
    pub(super) fn open(ctx: &IpcContext, topic: Topic) -> Result<Self, IpcError> {
        let (name, pubsub) = pubsub::<T>(ctx, topic)?;
        let ev = event(ctx, &name)?;
        let port_err = |port, detail: String| IpcError::Port { port, service: name.clone(), detail };
        let q = topic.qos();
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(q.buffer)
            .create()
            .map_err(|e| port_err("subscriber", format!("{e:?}")))?;
        let listener = ev.listener_builder().create().map_err(|e| port_err("listener", format!("{e:?}")))?;
        Ok(Self {
            name,
            subscriber,
            listener,
            _pubsub: pubsub,
            _event: ev,
            last_seq: Cell::new(None),
            counters: Cell::new(TopicCounters::default()),
        })
    }

    fn note(&self, seq: u64) {
        let mut c = self.counters.get();
        c.received += 1;
        match self.last_seq.get() {
            // A restarted publisher starts again at 1: not a loss.
            Some(last) if seq > last + 1 => c.lost += seq - last - 1,
            _ => {}
        }
        self.counters.set(c);
        self.last_seq.set(Some(seq));
    }

    fn receive_one(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let v = *sample.payload();
                drop(sample);
                self.note(v.seq());
                Ok(Some(v))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::Receive { service: self.name.clone(), detail: format!("{e:?}") }),
        }
    }

    /// Clears pending wake-ups (so the next wait blocks until new data).
    fn clear_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// The newest sample in the queue, if any; older ones are counted as superseded.
    pub fn take_latest(&self) -> Result<Option<T>, IpcError> {
        self.clear_events();
        let mut newest = None;
        while let Some(v) = self.receive_one()? {
            if newest.is_some() {
                let mut c = self.counters.get();
                c.superseded += 1;
                self.counters.set(c);
            }
            newest = Some(v);
        }
        Ok(newest)
    }

    /// Every sample in the queue, oldest first.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, IpcError> {
        self.clear_events();
        let mut n = 0;
        while let Some(v) = self.receive_one()? {
            f(v);
            n += 1;
        }
        Ok(n)
    }

    /// Blocks until a publisher notifies or `timeout` passes; true if woken by a notification.
    pub fn wait(&self, timeout: Duration) -> bool {
        matches!(self.listener.timed_wait(|_| {}, timeout), Ok(n) if n > 0)
    }

    /// Whether a sample is waiting (a shared-memory check, no system call; false on error).
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// The event listener, for attaching to a [`WaitSet`].
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// The counters.
    pub fn counters(&self) -> TopicCounters {
        self.counters.get()
    }

    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A listener-less subscriber that reads samples in place: each one is borrowed from shared
/// memory, handed to a closure as `&T` and released, never copied (a `PlanBuffer` is 49 KB).
/// It opens no event listener, so publishers' `notify` wakes no one more than before; its owner
/// polls ([`Tap::drain_borrowed`]) on its own period. The recorder reads through it.
pub struct Tap<T: Stamped> {
    name: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    _pubsub: PubSubFactory<Ipc, T, ()>,
    last_seq: Option<u64>,
    counters: TopicCounters,
}

impl<T: Stamped> Debug for Tap<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tap").field("name", &self.name).field("counters", &self.counters).finish()
    }
}

impl<T: Stamped> Tap<T> {
    pub(super) fn open(ctx: &IpcContext, topic: Topic) -> Result<Self, IpcError> {
        let (name, pubsub) = pubsub::<T>(ctx, topic)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(topic.qos().buffer)
            .create()
            .map_err(|e| IpcError::Port { port: "subscriber", service: name.clone(), detail: format!("{e:?}") })?;
        Ok(Self { name, subscriber, _pubsub: pubsub, last_seq: None, counters: TopicCounters::default() })
    }

    /// Hands every queued sample, oldest first, to `f` in place (borrowed from shared memory,
    /// released when `f` returns); the number handed.
    pub fn drain_borrowed(&mut self, mut f: impl FnMut(&T)) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    let seq = sample.payload().seq();
                    f(sample.payload());
                    drop(sample);
                    self.counters.received += 1;
                    if let Some(last) = self.last_seq
                        && seq > last + 1
                    {
                        self.counters.lost += seq - last - 1;
                    }
                    self.last_seq = Some(seq);
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(IpcError::Receive { service: self.name.clone(), detail: format!("{e:?}") }),
            }
        }
    }

    /// The counters (`superseded` stays 0: a tap reads every sample).
    pub fn counters(&self) -> TopicCounters {
        self.counters
    }

    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
}
