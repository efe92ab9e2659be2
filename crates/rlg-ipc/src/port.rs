//! The ports: [`Outbox`] (publisher + notifier), [`Inbox`] (subscriber +
//! listener), [`Subscription`] (subscriber alone) and [`ServiceWatch`] (who
//! is connected). Each opens its [`Service`] with the service's [`Qos`], so
//! any process may create it and all of them agree; `open_existing` never
//! creates one.
//!
//! Each operation has its error type ([`OpenError`], [`PublishError`],
//! [`NotifyError`], [`ReceiveError`], [`WaitError`]) that names the service
//! and keeps iceoryx2's error as its source; none repeats its source's text.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{LoanError, ReceiveError as IoxReceiveError, SendError as IoxSendError};
use iceoryx2::prelude::{ipc, Node, ServiceName, ZeroCopySend};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::service_name::ServiceNameError;

use crate::service::{Qos, Service};

/// Why a service or one of its ports could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The name is not an iceoryx2 service name.
    #[error("`{service}` is not a valid iceoryx2 service name")]
    Name {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: ServiceNameError,
    },
    /// Opening or creating the publish-subscribe service failed (another
    /// opener's settings or payload differ, or iceoryx2 failed).
    #[error("opening or creating service `{service}`")]
    OpenOrCreate {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// Opening the existing publish-subscribe service failed: it does not
    /// match (see [`OpenError::is_incompatible`]) or iceoryx2 failed.
    #[error("opening service `{service}`")]
    Open {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenError,
    },
    /// An open-only constructor found no service to open, or one without a
    /// publisher: nothing publishes with this context's prefix, or it is
    /// going away.
    #[error("service `{service}`: {detail}")]
    Absent {
        /// Service name.
        service: &'static str,
        /// What was found.
        detail: &'static str,
    },
    /// Opening or creating the paired event service failed.
    #[error("opening or creating event service `{service}`")]
    EventOpenOrCreate {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// Opening the existing paired event service failed.
    #[error("opening event service `{service}`")]
    EventOpen {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: EventOpenError,
    },
    /// Creating the publisher failed (too many publishers?).
    #[error("creating a publisher on `{service}`")]
    Publisher {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: PublisherCreateError,
    },
    /// Creating the subscriber failed (too many subscribers?).
    #[error("creating a subscriber on `{service}`")]
    Subscriber {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: SubscriberCreateError,
    },
    /// Creating the notifier failed.
    #[error("creating a notifier on `{service}`")]
    Notifier {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: NotifierCreateError,
    },
    /// Creating the listener failed.
    #[error("creating a listener on `{service}`")]
    Listener {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: ListenerCreateError,
    },
}

impl OpenError {
    /// The service exists but does not match the opener (payload type,
    /// size or alignment, messaging pattern, settings): another rlgd version.
    pub fn is_incompatible(&self) -> bool {
        use EventOpenError as Ev;
        use PublishSubscribeOpenError as Ps;
        match self {
            Self::Open { source, .. } => matches!(
                source,
                Ps::IncompatibleTypes
                    | Ps::IncompatibleMessagingPattern
                    | Ps::IncompatibleAttributes
                    | Ps::IncompatibleOverflowBehavior
                    | Ps::DoesNotSupportRequestedMinBufferSize
                    | Ps::DoesNotSupportRequestedMinHistorySize
                    | Ps::DoesNotSupportRequestedMinSubscriberBorrowedSamples
                    | Ps::DoesNotSupportRequestedAmountOfPublishers
                    | Ps::DoesNotSupportRequestedAmountOfSubscribers
                    | Ps::DoesNotSupportRequestedAmountOfNodes
            ),
            Self::EventOpen { source, .. } => matches!(
                source,
                Ev::IncompatibleMessagingPattern
                    | Ev::IncompatibleAttributes
                    | Ev::DoesNotSupportRequestedAmountOfNotifiers
                    | Ev::DoesNotSupportRequestedAmountOfListeners
                    | Ev::DoesNotSupportRequestedAmountOfNodes
            ),
            _ => false,
        }
    }

    /// The service's name.
    pub fn service(&self) -> &'static str {
        match self {
            Self::Name { service, .. }
            | Self::OpenOrCreate { service, .. }
            | Self::Open { service, .. }
            | Self::Absent { service, .. }
            | Self::EventOpenOrCreate { service, .. }
            | Self::EventOpen { service, .. }
            | Self::Publisher { service, .. }
            | Self::Subscriber { service, .. }
            | Self::Notifier { service, .. }
            | Self::Listener { service, .. } => service,
        }
    }
}

/// Why a message could not be published.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// No sample could be loaned (the publisher's samples are all in use).
    #[error("loaning a sample on `{service}`")]
    Loan {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: LoanError,
    },
    /// The sample could not be delivered.
    #[error("publishing on `{service}`")]
    Send {
        /// Service name.
        service: &'static str,
        /// iceoryx2's error.
        #[source]
        source: IoxSendError,
    },
}

/// Why the listeners could not be woken.
#[derive(Debug, thiserror::Error)]
#[error("notifying the listeners of `{service}`")]
pub struct NotifyError {
    /// Service name.
    pub service: &'static str,
    /// iceoryx2's error.
    #[source]
    pub source: NotifierNotifyError,
}

/// Why [`Outbox::send`] failed: publishing or notifying.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// Publishing failed.
    #[error(transparent)]
    Publish(#[from] PublishError),
    /// Notifying failed (the message was published).
    #[error(transparent)]
    Notify(#[from] NotifyError),
}

/// Why a message could not be received (a publisher could not be connected).
#[derive(Debug, thiserror::Error)]
#[error("receiving from `{service}`")]
pub struct ReceiveError {
    /// Service name.
    pub service: &'static str,
    /// iceoryx2's error.
    #[source]
    pub source: IoxReceiveError,
}

/// Why waiting on (or draining) a listener failed.
#[derive(Debug, thiserror::Error)]
#[error("waiting on event service `{service}`")]
pub struct WaitError {
    /// Service name.
    pub service: &'static str,
    /// iceoryx2's error.
    #[source]
    pub source: ListenerWaitError,
}

/// How an [`Inbox`] wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Notifications arrived (consumed).
    Notified,
    /// None came: the timeout passed (for [`Inbox::consume_events`]: none was pending).
    TimedOut,
    /// A signal caught by the process cut the wait short.
    Interrupted,
}

/// A payload of rlgd's services: the message types of [`crate::msg`] (and
/// `u64`, for tests).
///
/// iceoryx2 is generic over the payload and its service type, and a release
/// build does not share generic instantiations between crates: every crate
/// that opened a port compiled iceoryx2's open, publish and receive paths,
/// its service configuration's (de)serialisers and the ports' drop code
/// again (85 % of `rlg-client`'s code was such copies). Each payload's ports
/// are therefore built here, in non-generic functions behind this trait
/// (the macro `payloads!`), and held as trait objects: the other crates compile a
/// call through a vtable instead (one indirect call per publish or
/// receive; neither allocates).
///
/// Sealed: the services' payloads are this crate's to define.
pub trait Payload: Debug + ZeroCopySend + Copy + 'static + sealed::Sealed {
    #[doc(hidden)]
    fn open_outbox(
        node: &Node<ipc::Service>,
        svc: &Service<Self>,
    ) -> Result<Outbox<Self>, OpenError>;
    #[doc(hidden)]
    fn open_subscription(
        node: &Node<ipc::Service>,
        svc: &Service<Self>,
        buffer: usize,
        create: bool,
    ) -> Result<Subscription<Self>, OpenError>;
    #[doc(hidden)]
    fn open_watch(
        node: &Node<ipc::Service>,
        svc: &Service<Self>,
        create: bool,
    ) -> Result<ServiceWatch<Self>, OpenError>;
}

mod sealed {
    pub trait Sealed {}
}

/// Implements [`Payload`] for each type: non-generic, never inlined, so
/// that iceoryx2's code for it is compiled in this crate only.
macro_rules! payloads {
    ($($t:ty),* $(,)?) => {$(
        impl sealed::Sealed for $t {}
        impl Payload for $t {
            #[inline(never)]
            fn open_outbox(
                node: &Node<ipc::Service>,
                svc: &Service<Self>,
            ) -> Result<Outbox<Self>, OpenError> {
                open_outbox(node, svc)
            }
            #[inline(never)]
            fn open_subscription(
                node: &Node<ipc::Service>,
                svc: &Service<Self>,
                buffer: usize,
                create: bool,
            ) -> Result<Subscription<Self>, OpenError> {
                open_subscription(node, svc, buffer, access(create))
            }
            #[inline(never)]
            fn open_watch(
                node: &Node<ipc::Service>,
                svc: &Service<Self>,
                create: bool,
            ) -> Result<ServiceWatch<Self>, OpenError> {
                Ok(ServiceWatch {
                    ports: Box::new(pubsub(node, svc, access(create))?),
                    _payload: std::marker::PhantomData,
                })
            }
        }
    )*};
}

payloads!(
    crate::msg::StrippedRate,
    crate::msg::RawMsg,
    crate::msg::AxisMsg,
    crate::msg::HealthMsg,
    crate::msg::SourceHealth,
    crate::msg::StagesMsg,
    u64,
);

fn service_name(service: &'static str) -> Result<ServiceName, OpenError> {
    ServiceName::new(service).map_err(|source| OpenError::Name { service, source })
}

/// How a constructor gets its service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    /// Open it, or create it if it does not exist (rlgd's stages).
    OpenOrCreate,
    /// Open it only if it exists (monitors, clients).
    OpenExisting,
}

fn access(create: bool) -> Access {
    if create {
        Access::OpenOrCreate
    } else {
        Access::OpenExisting
    }
}

fn pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    svc: &Service<T>,
    access: Access,
) -> Result<PubSubFactory<ipc::Service, T, ()>, OpenError> {
    use PublishSubscribeOpenError as E;
    let (service, q) = (svc.name(), svc.qos());
    let name = service_name(service)?;
    // on open, these settings are requirements the existing service must meet
    let builder = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(q.max_buffer)
        .history_size(q.history)
        .max_subscribers(q.max_subscribers)
        .max_publishers(q.max_publishers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(true);
    match access {
        Access::OpenOrCreate => builder
            .open_or_create()
            .map_err(|source| OpenError::OpenOrCreate { service, source }),
        Access::OpenExisting => builder.open().map_err(|source| match source {
            E::DoesNotExist => OpenError::Absent {
                service,
                detail: "service does not exist",
            },
            E::IsMarkedForDestruction => OpenError::Absent {
                service,
                detail: "service is being removed",
            },
            source => OpenError::Open { service, source },
        }),
    }
}

/// The event service of `service` (the same name), payload-independent.
fn event(
    node: &Node<ipc::Service>,
    service: &'static str,
    q: Qos,
    access: Access,
) -> Result<EventFactory<ipc::Service>, OpenError> {
    use EventOpenError as E;
    let name = service_name(service)?;
    let builder = node
        .service_builder(&name)
        .event()
        .max_notifiers(q.max_publishers + 2)
        .max_listeners(q.max_subscribers + 2)
        .max_nodes(q.max_nodes);
    match access {
        Access::OpenOrCreate => builder
            .open_or_create()
            .map_err(|source| OpenError::EventOpenOrCreate { service, source }),
        // the daemon creates the event service right after its publisher:
        // a missing one means it is not (yet, or any more) running
        Access::OpenExisting => builder.open().map_err(|source| match source {
            E::DoesNotExist => OpenError::Absent {
                service,
                detail: "event service does not exist",
            },
            E::IsMarkedForDestruction => OpenError::Absent {
                service,
                detail: "event service is being removed",
            },
            source => OpenError::EventOpen { service, source },
        }),
    }
}

/// What a [`ServiceWatch`] asks of its service.
trait Watch {
    fn subscribers(&self) -> usize;
    fn publishers(&self) -> usize;
}

impl<T: Debug + ZeroCopySend + 'static> Watch for PubSubFactory<ipc::Service, T, ()> {
    fn subscribers(&self) -> usize {
        self.dynamic_config().number_of_subscribers()
    }
    fn publishers(&self) -> usize {
        self.dynamic_config().number_of_publishers()
    }
}

/// A handle on a publish-subscribe service that only looks at it (who is
/// connected), for the supervisor's start-up barrier.
pub struct ServiceWatch<T: Payload> {
    ports: Box<dyn Watch>,
    _payload: std::marker::PhantomData<T>,
}

impl<T: Payload> ServiceWatch<T> {
    /// Opens (or creates) `svc`.
    pub fn open(node: &Node<ipc::Service>, svc: &Service<T>) -> Result<Self, OpenError> {
        T::open_watch(node, svc, true)
    }

    /// Opens `svc` only if it exists, never creating it.
    pub fn open_existing(node: &Node<ipc::Service>, svc: &Service<T>) -> Result<Self, OpenError> {
        T::open_watch(node, svc, false)
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.ports.subscribers()
    }

    /// Publishers connected now.
    pub fn publishers(&self) -> usize {
        self.ports.publishers()
    }
}

/// What an [`Outbox`] does with its ports.
trait Publish<T: Payload> {
    fn publish(&self, msg: T) -> Result<(), PublishError>;
    fn notify(&self) -> Result<(), NotifyError>;
    fn publisher(&self) -> &Publisher<ipc::Service, T, ()>;
}

/// An [`Outbox`]'s ports.
struct OutPorts<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    _svc: PubSubFactory<ipc::Service, T, ()>,
    _event: EventFactory<ipc::Service>,
}

impl<T: Payload> Publish<T> for OutPorts<T> {
    #[inline]
    fn publish(&self, msg: T) -> Result<(), PublishError> {
        let service = self.name;
        let s = self
            .publisher
            .loan_uninit()
            .map_err(|source| PublishError::Loan { service, source })?;
        s.write_payload(msg)
            .send()
            .map_err(|source| PublishError::Send { service, source })?;
        Ok(())
    }

    #[inline]
    fn notify(&self) -> Result<(), NotifyError> {
        self.notifier.notify().map_err(|source| NotifyError {
            service: self.name,
            source,
        })?;
        Ok(())
    }

    fn publisher(&self) -> &Publisher<ipc::Service, T, ()> {
        &self.publisher
    }
}

fn open_outbox<T: Payload>(
    node: &Node<ipc::Service>,
    svc: &Service<T>,
) -> Result<Outbox<T>, OpenError> {
    let service = svc.name();
    let ps = pubsub(node, svc, Access::OpenOrCreate)?;
    let publisher = ps
        .publisher_builder()
        .create()
        .map_err(|source| OpenError::Publisher { service, source })?;
    let ev = event(node, service, svc.qos(), Access::OpenOrCreate)?;
    let notifier = ev
        .notifier_builder()
        .create()
        .map_err(|source| OpenError::Notifier { service, source })?;
    Ok(Outbox {
        ports: Box::new(OutPorts {
            name: service,
            publisher,
            notifier,
            _svc: ps,
            _event: ev,
        }),
    })
}

/// Publisher + notifier of one service. `send` never blocks (safe overflow).
pub struct Outbox<T: Payload> {
    ports: Box<dyn Publish<T>>,
}

impl<T: Payload> Outbox<T> {
    /// Opens (or creates) `svc` and its event service for publishing.
    pub fn open(node: &Node<ipc::Service>, svc: &Service<T>) -> Result<Self, OpenError> {
        T::open_outbox(node, svc)
    }

    /// Publishes one message (zero-copy loan, no allocation); does not notify.
    #[inline]
    pub fn publish(&self, msg: T) -> Result<(), PublishError> {
        self.ports.publish(msg)
    }

    /// The publisher (for probes and tests).
    #[doc(hidden)]
    pub fn publisher(&self) -> &Publisher<ipc::Service, T, ()> {
        self.ports.publisher()
    }

    /// Wakes the listeners (once per batch is enough).
    #[inline]
    pub fn notify(&self) -> Result<(), NotifyError> {
        self.ports.notify()
    }

    /// Publishes and notifies.
    #[inline]
    pub fn send(&self, msg: T) -> Result<(), SendError> {
        self.publish(msg)?;
        self.notify()?;
        Ok(())
    }
}

/// What a [`Subscription`] does with its ports.
trait Receive<T: Payload> {
    fn receive(&self) -> Result<Option<T>, ReceiveError>;
    fn publishers(&self) -> usize;
    fn buffer_size(&self) -> usize;
}

/// A [`Subscription`]'s ports.
struct SubPorts<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    subscriber: Subscriber<ipc::Service, T, ()>,
    svc: PubSubFactory<ipc::Service, T, ()>,
}

impl<T: Payload> Receive<T> for SubPorts<T> {
    #[inline]
    fn receive(&self) -> Result<Option<T>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(s) => Ok(s.map(|s| *s)),
            Err(source) => Err(ReceiveError {
                service: self.name,
                source,
            }),
        }
    }

    fn publishers(&self) -> usize {
        self.svc.publishers()
    }

    fn buffer_size(&self) -> usize {
        self.subscriber.buffer_size()
    }
}

fn open_subscription<T: Payload>(
    node: &Node<ipc::Service>,
    svc: &Service<T>,
    buffer: usize,
    access: Access,
) -> Result<Subscription<T>, OpenError> {
    let service = svc.name();
    let ps = pubsub(node, svc, access)?;
    if access == Access::OpenExisting && ps.publishers() == 0 {
        return Err(OpenError::Absent {
            service,
            detail: "service has no publisher",
        });
    }
    let q: Qos = svc.qos();
    let subscriber = ps
        .subscriber_builder()
        .buffer_size(buffer.min(q.max_buffer))
        .create()
        .map_err(|source| OpenError::Subscriber { service, source })?;
    Ok(Subscription {
        name: service,
        ports: Box::new(SubPorts {
            name: service,
            subscriber,
            svc: ps,
        }),
    })
}

/// A subscriber without a listener: for a stream that is drained whenever
/// the process wakes for another one (no wake-ups of its own, and the
/// publisher's `notify` has no extra listener to signal).
pub struct Subscription<T: Payload> {
    name: &'static str,
    ports: Box<dyn Receive<T>>,
}

impl<T: Payload> Subscription<T> {
    /// Opens (or creates) `svc` with a buffer of `buffer` samples (at most
    /// the service's `max_buffer`; larger requests get that).
    pub fn open(
        node: &Node<ipc::Service>,
        svc: &Service<T>,
        buffer: usize,
    ) -> Result<Self, OpenError> {
        T::open_subscription(node, svc, buffer, true)
    }

    /// Opens `svc` only if it exists and has a publisher, never creating it
    /// ([`OpenError::Absent`] otherwise), with its [`Qos`] as requirements
    /// and a buffer of `buffer` samples (at most `max_buffer`).
    pub fn open_existing(
        node: &Node<ipc::Service>,
        svc: &Service<T>,
        buffer: usize,
    ) -> Result<Self, OpenError> {
        T::open_subscription(node, svc, buffer, false)
    }

    /// Publishers registered on the service now (0: its publisher is gone;
    /// a killed one is removed when some process next cleans up dead nodes).
    pub fn publishers(&self) -> usize {
        self.ports.publishers()
    }

    /// The subscriber buffer, samples.
    pub fn buffer_size(&self) -> usize {
        self.ports.buffer_size()
    }

    /// The next message, if any (copied out of shared memory).
    #[inline]
    pub fn receive(&self) -> Result<Option<T>, ReceiveError> {
        self.ports.receive()
    }
}

/// A listener and its event service: payload-independent, so compiled
/// here once.
struct Listening {
    listener: Listener<ipc::Service>,
    _event: EventFactory<ipc::Service>,
}

impl Listening {
    /// Opens the listener, already as the trait object: the coercion (and
    /// with it the vtable and the drop) happens here, in a non-generic
    /// function, not in the generic `Inbox::open` of the caller's crate.
    #[inline(never)]
    fn open(
        node: &Node<ipc::Service>,
        service: &'static str,
        q: Qos,
        access: Access,
    ) -> Result<Box<dyn Listen>, OpenError> {
        let ev = event(node, service, q, access)?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(|source| OpenError::Listener { service, source })?;
        Ok(Box::new(Self {
            listener,
            _event: ev,
        }))
    }
}

/// The listener side of an [`Inbox`] (a trait object, so that its drop is
/// compiled here).
trait Listen {
    fn listener(&self) -> &Listener<ipc::Service>;
}

impl Listen for Listening {
    fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// Subscriber + listener of one service.
pub struct Inbox<T: Payload> {
    sub: Subscription<T>,
    listen: Box<dyn Listen>,
}

impl<T: Payload> Inbox<T> {
    /// Opens (or creates) `svc` for subscribing with a buffer of `buffer`
    /// samples (at most the service's `max_buffer`; larger requests get that).
    pub fn open(
        node: &Node<ipc::Service>,
        svc: &Service<T>,
        buffer: usize,
    ) -> Result<Self, OpenError> {
        let sub = Subscription::open(node, svc, buffer)?;
        Ok(Self {
            sub,
            listen: Listening::open(node, svc.name(), svc.qos(), Access::OpenOrCreate)?,
        })
    }

    /// As [`Subscription::open_existing`], with the listener of the existing
    /// event service: never creates either.
    pub fn open_existing(
        node: &Node<ipc::Service>,
        svc: &Service<T>,
        buffer: usize,
    ) -> Result<Self, OpenError> {
        let sub = Subscription::open_existing(node, svc, buffer)?;
        Ok(Self {
            sub,
            listen: Listening::open(node, svc.name(), svc.qos(), Access::OpenExisting)?,
        })
    }

    /// The next message, if any (copied out of shared memory).
    #[inline]
    pub fn receive(&self) -> Result<Option<T>, ReceiveError> {
        self.sub.receive()
    }

    /// Consumes pending event notifications without waiting (a WaitSet
    /// callback must, or it spins).
    #[inline]
    pub fn consume_events(&self) -> Result<Wake, WaitError> {
        try_wait(self.listen.listener(), self.sub.name)
    }

    /// Sleeps until an event arrives, `timeout` passes or a signal is
    /// caught (consumes the events).
    pub fn wait(&self, timeout: Duration) -> Result<Wake, WaitError> {
        timed_wait(self.listen.listener(), self.sub.name, timeout)
    }

    /// Sleeps until an event arrives or a signal is caught (consumes the events).
    pub fn wait_blocking(&self) -> Result<Wake, WaitError> {
        blocking_wait(self.listen.listener(), self.sub.name)
    }

    /// The listener, to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        self.listen.listener()
    }

    /// The subscriber side.
    pub fn subscription(&self) -> &Subscription<T> {
        &self.sub
    }
}

fn woken(r: Result<u64, ListenerWaitError>, service: &'static str) -> Result<Wake, WaitError> {
    match r {
        Ok(0) => Ok(Wake::TimedOut),
        Ok(_) => Ok(Wake::Notified),
        Err(ListenerWaitError::InterruptSignal) => Ok(Wake::Interrupted),
        Err(source) => Err(WaitError { service, source }),
    }
}

#[inline(never)]
fn try_wait(l: &Listener<ipc::Service>, service: &'static str) -> Result<Wake, WaitError> {
    woken(l.try_wait(|_| {}), service)
}

#[inline(never)]
fn timed_wait(
    l: &Listener<ipc::Service>,
    service: &'static str,
    timeout: Duration,
) -> Result<Wake, WaitError> {
    woken(l.timed_wait(|_| {}, timeout), service)
}

#[inline(never)]
fn blocking_wait(l: &Listener<ipc::Service>, service: &'static str) -> Result<Wake, WaitError> {
    woken(l.blocking_wait(|_| {}), service)
}
