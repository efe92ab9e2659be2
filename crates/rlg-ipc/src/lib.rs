//! rlgd over iceoryx2: an [`IpcContext`] (which iceoryx2 instance: config,
//! prefix, access check) makes the nodes; a [`Service`] descriptor pairs a
//! service name with its payload and [`Qos`] ([`RATE`] carries the ICD §7
//! [`StrippedRate`], [`RAW`] the driver's [`RawMsg`], [`AXIS`] the workers'
//! [`AxisMsg`], [`HEALTH`], [`SOURCE`], [`STAGES`] the monitoring
//! messages); the ports take a `&Service<T>` and carry `T`: [`Outbox`] =
//! publisher + notifier, [`Inbox`] = subscriber + listener (every stage
//! sleeps in a WaitSet or on its listener), [`Subscription`] = subscriber
//! alone, [`ServiceWatch`] = who is connected. The payloads are this
//! crate's message types ([`Payload`], sealed): their ports are compiled
//! here once and not again in every crate that opens one.
//!
//! rlgd's stages open or create their services (any of them may come
//! first); monitors and `rlg-client` use `open_existing`, which never
//! creates one (a monitor that did would leave services behind and mistake
//! its own empty service for a running daemon). Errors are one type per
//! operation ([`ContextError`], [`NodeError`], [`OpenError`],
//! [`PublishError`], [`NotifyError`], [`ReceiveError`], [`WaitError`]),
//! each keeping iceoryx2's error as its source; [`IpcError`] is any of them.
//!
//! The binaries build the context once from their environment
//! ([`CONFIG_ENV`], [`PREFIX_ENV`], `HOME`) or flags; this crate reads no
//! environment.
//!
//! ```
//! use rlg_ipc::{IpcContext, Inbox, Outbox, StrippedRate, RATE};
//! # let prefix = format!("rlgipcdoc{}_", std::process::id());
//! let ctx = IpcContext::with_prefix(&prefix)?; // a binary: IpcContext::discover
//! let node = ctx.node("rlgd-fusion")?;
//! let rate = Outbox::open(&node, &RATE)?;
//! let nav = Inbox::open(&node, &RATE, 16)?;
//! rate.send(StrippedRate { seq: 1, ..Default::default() })?; // publish, then notify
//! assert_eq!(nav.receive()?.map(|m| m.seq), Some(1));
//! # Ok::<(), rlg_ipc::IpcError>(())
//! ```
//!
//! A service's payload is part of its descriptor, so a wrong pairing does
//! not compile:
//!
//! ```compile_fail
//! # use rlg_ipc::{IpcContext, Inbox, AxisMsg, RAW};
//! # let node = IpcContext::with_prefix("x_").unwrap().node("x").unwrap();
//! let axis = Inbox::<AxisMsg>::open(&node, &RAW, 16); // rlg/raw carries RawMsg
//! ```
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod access;
pub mod clock;
pub mod context;
pub mod msg;
pub mod port;
pub mod service;

pub use access::{check_access, user_name, AccessDenied};
pub use clock::monotonic_ns;
pub use context::{
    ContextError, Discovery, IpcContext, NodeError, CONFIG_ENV, INSTALLED_CONFIG, PREFIX_ENV,
};
pub use msg::{
    valid_bits, AxisHealth, AxisMsg, HealthMsg, RateFlags, RawMsg, SourceHealth, StageHealth,
    StagesMsg, StrippedRate, INTEGRITY_ALARM_PULSES, REPUBLISH, STAGE_NAMES,
    STRIPPED_RATE_TYPE_NAME,
};
pub use port::{
    Inbox, NotifyError, OpenError, Outbox, Payload, PublishError, ReceiveError, SendError,
    ServiceWatch, Subscription, WaitError, Wake,
};
pub use service::{Qos, Service, AXIS, HEALTH, RATE, RAW, SOURCE, STAGES};

/// Any error of this crate (each variant one operation's, shown as is).
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// Building the context.
    #[error(transparent)]
    Context(#[from] ContextError),
    /// Creating a node.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// Opening a service or port.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Publishing.
    #[error(transparent)]
    Publish(#[from] PublishError),
    /// Notifying.
    #[error(transparent)]
    Notify(#[from] NotifyError),
    /// Receiving.
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    /// Waiting on a listener.
    #[error(transparent)]
    Wait(#[from] WaitError),
}

impl From<SendError> for IpcError {
    fn from(e: SendError) -> Self {
        match e {
            SendError::Publish(e) => Self::Publish(e),
            SendError::Notify(e) => Self::Notify(e),
        }
    }
}
