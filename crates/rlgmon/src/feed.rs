//! The monitor's side of iceoryx2: subscribers of `rlg/health` and
//! `rlg/stages` that only ever *open* the services (never create them), so
//! that a monitor started without a daemon leaves nothing behind and says
//! "no daemon" instead of waiting on a service of its own. A service whose
//! publisher went away is let go and looked up again every
//! [`RETRY_MS`] ms, so a daemon started later is picked up.

use iceoryx2::prelude::*;
use rlg_ipc::{
    monotonic_ns, HealthMsg, IpcContext, OpenError, Service, StagesMsg, Subscription, HEALTH,
    STAGES,
};

use crate::model::Monitor;
use crate::MonError;

/// Interval between look-ups of a missing service, ms.
pub const RETRY_MS: u64 = 200;

/// Health messages buffered between two polls (6.4 s at 10 Hz).
const HEALTH_BUFFER: usize = 64;
/// Stages messages buffered between two polls.
const STAGES_BUFFER: usize = 4;

/// The two subscriptions and the node that holds them.
pub struct Feed {
    node: Node<ipc::Service>,
    health: Option<Subscription<HealthMsg>>,
    stages: Option<Subscription<StagesMsg>>,
    next_health_try_ns: u64,
    next_stages_try_ns: u64,
}

impl std::fmt::Debug for Feed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Feed")
            .field("node", &self.node.name().as_str())
            .field("health", &self.health.is_some())
            .field("stages", &self.stages.is_some())
            .finish()
    }
}

fn open<T: rlg_ipc::Payload>(
    node: &Node<ipc::Service>,
    service: &Service<T>,
    buffer: usize,
) -> Result<Result<Subscription<T>, &'static str>, MonError> {
    match Subscription::open_existing(node, service, buffer) {
        Ok(s) => Ok(Ok(s)),
        Err(OpenError::Absent { detail, .. }) => Ok(Err(detail)),
        Err(e) => Err(MonError::Ipc(e.into())),
    }
}

impl Feed {
    /// Creates the iceoryx2 node `name` in `ipc` (the daemon's instance);
    /// opens nothing yet.
    pub fn new(ipc: &IpcContext, name: &str) -> Result<Self, MonError> {
        Ok(Self {
            node: ipc.node(name).map_err(|e| MonError::Ipc(e.into()))?,
            health: None,
            stages: None,
            next_health_try_ns: 0,
            next_stages_try_ns: 0,
        })
    }

    /// `rlg/health` is open now.
    pub fn connected(&self) -> bool {
        self.health.is_some()
    }

    /// Looks the services up if they are not open (at most every
    /// [`RETRY_MS`]), lets go of one whose publisher left, and hands every
    /// pending message to `mon` with its receive time.
    pub fn poll(&mut self, mon: &mut Monitor) -> Result<(), MonError> {
        let now = monotonic_ns();
        if self.health.as_ref().is_some_and(|s| s.publishers() == 0) {
            tracing::info!("rlg/health lost its publisher");
            self.health = None;
            mon.on_absent("has no publisher (the daemon stopped)");
        }
        if self.stages.as_ref().is_some_and(|s| s.publishers() == 0) {
            self.stages = None;
        }
        if self.health.is_none() && now >= self.next_health_try_ns {
            self.next_health_try_ns = now + RETRY_MS * 1_000_000;
            match open(&self.node, &HEALTH, HEALTH_BUFFER)? {
                Ok(s) => {
                    tracing::info!("rlg/health opened");
                    self.health = Some(s);
                    mon.on_open(now);
                }
                Err(detail) => mon.on_absent(detail),
            }
        }
        if self.stages.is_none() && now >= self.next_stages_try_ns {
            self.next_stages_try_ns = now + RETRY_MS * 1_000_000;
            // no supervisor is no failure: fusion may run on its own
            if let Ok(s) = open(&self.node, &STAGES, STAGES_BUFFER)? {
                self.stages = Some(s);
            }
        }
        if !drain(&self.health, |m| mon.on_health(m, monotonic_ns())) {
            self.health = None;
        }
        if !drain(&self.stages, |m| mon.on_stages(m, monotonic_ns())) {
            self.stages = None;
        }
        Ok(())
    }
}

/// Hands every pending message to `f`; false if receiving failed (the
/// subscription is then let go and opened again later).
fn drain<T: rlg_ipc::Payload>(sub: &Option<Subscription<T>>, mut f: impl FnMut(T)) -> bool {
    let Some(s) = sub else {
        return true;
    };
    loop {
        match s.receive() {
            Ok(Some(m)) => f(m),
            Ok(None) => return true,
            Err(e) => {
                tracing::warn!(error = %e, "receive failed; opening the service again");
                return false;
            }
        }
    }
}
