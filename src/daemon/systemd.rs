//! systemd readiness, watchdog and status for `rlgd run` (`sd_notify(3)`,
//! through the `sd-notify` crate), fed from what the supervisor sees on
//! `rlg/rate`:
//!
//! * `READY=1` once every stage runs and the first `rlg/rate` message has
//!   arrived (not when the processes merely started: a unit that depends on
//!   rlgd, e.g. the navigation process, starts when samples flow);
//! * `WATCHDOG=1` every half `WatchdogSec` (systemd passes `WATCHDOG_USEC`),
//!   only if `rlg/rate` messages arrived since the last ping: a stalled
//!   pipeline (driver, fusion or the CAN bus) lets the watchdog expire and
//!   systemd restarts the service, although every process is alive;
//! * `STATUS=` once a second: samples, seq, valid axes, restarts;
//! * `STOPPING=1` at shutdown.
//!
//! Without `NOTIFY_SOCKET` (not under systemd) every call does nothing.
//! [`Plan`] holds the decisions and is tested without a socket.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// The pipeline as the supervisor sees it at one loop iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Progress {
    /// `rlg/rate` messages received since the start.
    pub samples: u64,
    /// `seq` of the last one.
    pub seq: u64,
    /// Its valid mask.
    pub valid: u16,
    /// Every stage process is running (or its source ended).
    pub stages_up: bool,
    /// Stage restarts so far.
    pub restarts: u32,
}

/// What to tell the service manager now.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Message {
    /// Send `READY=1`.
    pub ready: bool,
    /// Send `WATCHDOG=1`.
    pub watchdog: bool,
    /// Send `STATUS=...`.
    pub status: Option<String>,
}

impl Message {
    fn is_empty(&self) -> bool {
        !self.ready && !self.watchdog && self.status.is_none()
    }
}

/// The decisions: when to be ready, when to feed the watchdog, when to
/// update the status.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Ping interval (half of `WATCHDOG_USEC`), `None`: no watchdog.
    ping_every: Option<Duration>,
    ready: bool,
    next_ping: Option<Instant>,
    samples_at_ping: u64,
    next_status: Option<Instant>,
    starved: bool,
}

impl Plan {
    /// A plan with the watchdog timeout `watchdog` (`WATCHDOG_USEC`).
    pub fn new(watchdog: Option<Duration>) -> Self {
        Self {
            ping_every: watchdog.map(|w| (w / 2).max(Duration::from_millis(1))),
            ready: false,
            next_ping: None,
            samples_at_ping: 0,
            next_status: None,
            starved: false,
        }
    }

    /// Ready already.
    pub fn is_ready(&self) -> bool {
        self.ready
    }

    /// Samples did not arrive in the last watchdog interval (the ping was skipped).
    pub fn is_starved(&self) -> bool {
        self.starved
    }

    /// What to send at `now` given `p`.
    pub fn step(&mut self, now: Instant, p: &Progress) -> Message {
        let mut m = Message::default();
        if !self.ready {
            if !(p.stages_up && p.samples > 0) {
                return m;
            }
            self.ready = true;
            m.ready = true;
            m.watchdog = self.ping_every.is_some();
            self.samples_at_ping = p.samples;
            self.next_ping = self.ping_every.map(|d| now + d);
        } else if let (Some(every), Some(t)) = (self.ping_every, self.next_ping) {
            if now >= t {
                // fed only if samples arrived during the interval
                m.watchdog = p.samples > self.samples_at_ping;
                self.starved = !m.watchdog;
                self.samples_at_ping = p.samples;
                self.next_ping = Some(now + every);
            }
        }
        if self.next_status.is_none_or(|t| now >= t) {
            self.next_status = Some(now + Duration::from_secs(1));
            let valid = rlg_config::valid_axes(p.valid);
            m.status = Some(format!(
                "{}samples {} (seq {}), valid {valid}, restarts {}",
                if self.starved { "NO SAMPLES; " } else { "" },
                p.samples,
                p.seq,
                p.restarts
            ));
        }
        m
    }
}

/// The supervisor's connection to the service manager.
#[derive(Debug)]
pub struct Notifier {
    enabled: bool,
    plan: Plan,
    warned: bool,
}

impl Notifier {
    /// From the environment systemd sets (`NOTIFY_SOCKET`, `WATCHDOG_USEC`,
    /// `WATCHDOG_PID`); disabled without `NOTIFY_SOCKET`.
    pub fn from_env() -> Self {
        let enabled = std::env::var_os("NOTIFY_SOCKET").is_some();
        let watchdog = if enabled {
            sd_notify::watchdog_enabled()
        } else {
            None
        };
        if enabled {
            tracing::info!(
                watchdog_ms = watchdog.map(|w| w.as_millis() as u64),
                "systemd notification enabled"
            );
        }
        Self {
            enabled,
            plan: Plan::new(watchdog),
            warned: false,
        }
    }

    /// One supervisor loop iteration.
    pub fn tick(&mut self, p: &Progress) {
        if !self.enabled {
            return;
        }
        let was_starved = self.plan.is_starved();
        let m = self.plan.step(Instant::now(), p);
        if m.ready {
            tracing::info!(samples = p.samples, seq = p.seq, "ready: samples flow");
        }
        if self.plan.is_starved() && !was_starved {
            tracing::warn!(
                seq = p.seq,
                "no rlg/rate message in the last watchdog interval: watchdog not fed"
            );
        } else if was_starved && !self.plan.is_starved() {
            tracing::info!(seq = p.seq, "samples flow again: watchdog fed");
        }
        if m.is_empty() {
            return;
        }
        let mut states = Vec::with_capacity(3);
        if m.ready {
            states.push(NotifyState::Ready);
        }
        if m.watchdog {
            states.push(NotifyState::Watchdog);
        }
        if let Some(s) = &m.status {
            states.push(NotifyState::Status(s));
        }
        self.send(&states);
    }

    /// Tells the service manager that the pipeline is stopping.
    pub fn stopping(&mut self) {
        if self.enabled {
            self.send(&[NotifyState::Stopping, NotifyState::Status("stopping")]);
        }
    }

    fn send(&mut self, states: &[NotifyState]) {
        if let Err(e) = sd_notify::notify(states) {
            if !std::mem::replace(&mut self.warned, true) {
                tracing::warn!(error = %e, "sd_notify failed (further failures not logged)");
            }
        }
    }
}

/// Removes the service manager's variables from a stage's environment: the
/// supervisor alone talks to systemd (`NotifyAccess=main`).
pub fn scrub_child_env(cmd: &mut std::process::Command) -> &mut std::process::Command {
    cmd.env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .env_remove("WATCHDOG_PID")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn progress(samples: u64, stages_up: bool) -> Progress {
        Progress {
            samples,
            seq: samples.saturating_sub(1),
            valid: 0b101,
            stages_up,
            restarts: 0,
        }
    }

    #[test]
    fn ready_only_once_stages_run_and_samples_arrived() {
        let t0 = Instant::now();
        let mut sut = Plan::new(Some(Duration::from_secs(2)));
        assert!(!sut.step(t0, &progress(0, true)).ready, "no sample yet");
        assert!(
            !sut.step(t0, &progress(5, false)).ready,
            "a stage is not running"
        );
        let m = sut.step(t0, &progress(5, true));
        assert!(m.ready && m.watchdog, "{m:?}");
        assert_eq!(
            m.status.as_deref(),
            Some("samples 5 (seq 4), valid x-z, restarts 0")
        );
        assert!(!sut.step(t0, &progress(9, true)).ready, "READY once");
    }

    #[test]
    fn watchdog_fed_only_while_samples_flow() {
        let t0 = Instant::now();
        let s = Duration::from_millis(500);
        let mut sut = Plan::new(Some(Duration::from_secs(1)));
        assert!(sut.step(t0, &progress(1, true)).ready);
        // before the interval ends: nothing
        assert!(!sut.step(t0 + s / 2, &progress(100, true)).watchdog);
        // interval ended, samples arrived: fed
        assert!(sut.step(t0 + s, &progress(1000, true)).watchdog);
        // next interval without a sample: not fed, status says so
        let m = sut.step(t0 + 2 * s + Duration::from_millis(1), &progress(1000, true));
        assert!(!m.watchdog && sut.is_starved());
        assert!(
            m.status
                .as_deref()
                .is_some_and(|t| t.starts_with("NO SAMPLES")),
            "{m:?}"
        );
        // samples again: fed again
        assert!(sut.step(t0 + 4 * s, &progress(1001, true)).watchdog);
        assert!(!sut.is_starved());
    }

    #[test]
    fn no_watchdog_without_watchdog_usec() {
        let t0 = Instant::now();
        let mut sut = Plan::new(None);
        let m = sut.step(t0, &progress(1, true));
        assert!(m.ready && !m.watchdog);
        for k in 1..10 {
            let m = sut.step(t0 + Duration::from_secs(k), &progress(k * 1000, true));
            assert!(!m.watchdog && m.status.is_some());
        }
    }
}
