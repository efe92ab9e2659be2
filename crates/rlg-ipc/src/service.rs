//! The services: each [`Service`] descriptor pairs a service name with its
//! payload type and its [`Qos`] at compile time, so that a port opened on
//! `rlg/raw` can only carry [`RawMsg`] and every opener asks for the same
//! settings.
//!
//! Invariant: the names and payloads here are the wire contract
//! (`rlg/rate` carries [`StrippedRate`], ICD §7, `include/rlg_rate.h`,
//! `clients/python`); changing either breaks processes built against them.

use std::fmt;
use std::marker::PhantomData;

use crate::msg::{AxisMsg, HealthMsg, RawMsg, SourceHealth, StagesMsg, StrippedRate};

/// Service settings (the same for every opener).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Largest subscriber buffer (samples).
    pub max_buffer: usize,
    /// Subscribers admitted.
    pub max_subscribers: usize,
    /// Publishers admitted (2: a restarted stage may overlap its predecessor).
    pub max_publishers: usize,
    /// Nodes admitted.
    pub max_nodes: usize,
    /// Samples a publisher keeps for subscribers that connect later (a
    /// restarted stage resumes from them).
    pub history: usize,
}

impl Qos {
    /// Internal services: 2 s of buffer at 2 kHz rides out VM freezes; 1 s
    /// of history lets a restarted fusion (or worker) pick up the samples
    /// published while it was down.
    pub const INTERNAL: Qos = Qos {
        max_buffer: 4096,
        max_subscribers: 8,
        max_publishers: 2,
        max_nodes: 32,
        history: 2048,
    };
    /// `rlg/health`, `rlg/source`, `rlg/stages`: a few seconds of buffer for
    /// monitors; the newest few for late joiners (a restarted worker's warm
    /// start, a monitor's first screen).
    pub const HEALTH: Qos = Qos {
        max_buffer: 64,
        max_subscribers: 16,
        max_publishers: 2,
        max_nodes: 32,
        history: 4,
    };
    /// `rlg/rate`: >= 8 subscribers with up to 256 samples each (ICD §7); no
    /// history (a navigation process starts with the present).
    pub const RATE: Qos = Qos {
        max_buffer: 256,
        max_subscribers: 16,
        max_publishers: 2,
        max_nodes: 32,
        history: 0,
    };
}

/// A publish-subscribe service (and the event service of the same name that
/// wakes its subscribers): name, payload type `T` and settings, fixed at
/// compile time. The ports ([`Outbox`](crate::Outbox),
/// [`Inbox`](crate::Inbox), ...) take a `&Service<T>` and carry `T`, so
/// `Inbox::<AxisMsg>` cannot be opened on [`RAW`].
pub struct Service<T> {
    name: &'static str,
    qos: Qos,
    payload: PhantomData<fn() -> T>,
}

impl<T> Service<T> {
    /// The service `name` (an iceoryx2 service name) carrying `T` with settings `qos`.
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            payload: PhantomData,
        }
    }

    /// The service name, e.g. `rlg/rate`.
    pub const fn name(&self) -> &'static str {
        self.name
    }

    /// The settings every opener asks for.
    pub const fn qos(&self) -> Qos {
        self.qos
    }
}

// by hand: the derives would require `T: Clone`/`T: Debug`
impl<T> Clone for Service<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Service<T> {}

impl<T> fmt::Debug for Service<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Service")
            .field("name", &self.name)
            .field("payload", &std::any::type_name::<T>())
            .field("qos", &self.qos)
            .finish()
    }
}

/// `rlg/rate`: the navigation output (ICD §7), published by fusion.
pub const RATE: Service<StrippedRate> = Service::new("rlg/rate", Qos::RATE);

/// `rlg/raw`: the driver's raw samples (internal).
pub const RAW: Service<RawMsg> = Service::new("rlg/raw", Qos::INTERNAL);

/// `rlg/axis/{x,y,z}`: each estimator worker's stripped samples (internal),
/// indexed by axis 0, 1, 2.
pub const AXIS: [Service<AxisMsg>; 3] = [
    Service::new("rlg/axis/x", Qos::INTERNAL),
    Service::new("rlg/axis/y", Qos::INTERNAL),
    Service::new("rlg/axis/z", Qos::INTERNAL),
];

/// `rlg/health`: fusion's [`HealthMsg`], ~10 Hz.
pub const HEALTH: Service<HealthMsg> = Service::new("rlg/health", Qos::HEALTH);

/// `rlg/source`: the driver's [`SourceHealth`], ~10 Hz.
pub const SOURCE: Service<SourceHealth> = Service::new("rlg/source", Qos::HEALTH);

/// `rlg/stages`: the supervisor's [`StagesMsg`], ~1 Hz.
pub const STAGES: Service<StagesMsg> = Service::new("rlg/stages", Qos::HEALTH);
