//! `rlgd fusion`: aligns the three axes by sample index and publishes one
//! [`StrippedRate`] per sample on `rlg/rate` (ICD §7), notifying its event
//! service after every publish.
//!
//! The axes arrive in the same sample order (each worker processes the same
//! `rlg/raw` stream), so alignment is three FIFOs: while all three heads
//! exist and agree, one message goes out. An axis whose head is missing for
//! longer than the deadline (worker dead or stalled: [`LATE_MS`], at most
//! [`LATE_SAMPLES`] periods so that the backlog released then fits a
//! subscriber's 256-sample buffer) is published without it
//! (its valid bit cleared, `STAND_IN` flagged). Every [`HEALTH_MS`] it
//! publishes a [`HealthMsg`] on `rlg/health`: per-axis state, K, bias,
//! frequency, phase, residual, dither amplitudes; rate, stand-ins, restarts
//! and latch-to-publish latency percentiles.
//! **Interim:** the stand-in with frozen parameters that keeps its pulses
//! (DESIGN.md) replaces this in the faults issue.

use std::collections::VecDeque;
use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use rlg_ipc::{
    rate_flags, AxisHealth, AxisMsg, HealthMsg, Inbox, Outbox, Qos, StrippedRate, AXIS_SERVICES,
    HEALTH_SERVICE, RATE_SERVICE,
};

use super::monotonic_ns;
use crate::config::Config;

/// An axis later than this is published without (ms).
pub const LATE_MS: u64 = 100;
/// ... and at most this many sample periods.
pub const LATE_SAMPLES: f64 = 200.0;

/// Fusion state (pure, no I/O): feed [`AxisMsg`]s, take [`StrippedRate`]s.
pub struct Aligner {
    queues: [VecDeque<AxisMsg>; 3],
    period_s: f64,
    late_ns: u64,
}

impl Aligner {
    /// For samples of `period_s`; queues preallocated for `cap` samples
    /// each; an axis is late after the default deadline.
    pub fn new(period_s: f64, cap: usize) -> Self {
        Self::with_deadline(period_s, cap, None)
    }

    /// With a deadline of `late_ms` (`None`: min([`LATE_MS`], [`LATE_SAMPLES`] periods)).
    pub fn with_deadline(period_s: f64, cap: usize, late_ms: Option<f64>) -> Self {
        let late_ns = match late_ms {
            Some(ms) => (ms * 1e6) as u64,
            None => (LATE_MS as f64 * 1e6).min(LATE_SAMPLES * period_s * 1e9) as u64,
        };
        Self {
            queues: std::array::from_fn(|_| VecDeque::with_capacity(cap)),
            period_s,
            late_ns,
        }
    }

    /// Adds one axis message.
    pub fn push(&mut self, m: AxisMsg) {
        let q = &mut self.queues[usize::from(m.axis.min(2))];
        if q.len() == q.capacity() {
            q.pop_front(); // never grow on the sample path
        }
        q.push_back(m);
    }

    /// The next complete (or, past the deadline at `now_ns`, incomplete) message.
    pub fn pop(&mut self, now_ns: u64) -> Option<StrippedRate> {
        let heads: [Option<&AxisMsg>; 3] = std::array::from_fn(|a| self.queues[a].front());
        let seq = heads.iter().flatten().map(|m| m.seq).min()?;
        let complete = heads.iter().all(|h| h.is_some_and(|m| m.seq == seq));
        let oldest = heads
            .iter()
            .flatten()
            .filter(|m| m.seq == seq)
            .map(|m| m.t_ns)
            .min()
            .unwrap_or(0);
        // an axis whose head is newer than seq skipped it: publish without waiting
        let skipped = heads.iter().any(|h| h.is_some_and(|m| m.seq > seq));
        if !complete && !skipped && now_ns.saturating_sub(oldest) < self.late_ns {
            return None;
        }
        let mut out = StrippedRate {
            seq,
            t_ns: oldest,
            span: 1,
            ..Default::default()
        };
        for a in 0..3 {
            if self.queues[a].front().is_some_and(|m| m.seq == seq) {
                let Some(m) = self.queues[a].pop_front() else {
                    continue;
                };
                out.t_ns = m.t_ns;
                out.span = m.span.max(1);
                out.dtheta_rad[a] = m.dtheta_rad;
                if m.valid != 0 {
                    out.valid |= 1 << a;
                }
                if m.restarted != 0 {
                    out.flags |= rate_flags::RESTARTED;
                }
            } else {
                out.flags |= rate_flags::STAND_IN;
            }
        }
        let dt = out.span as f64 * self.period_s;
        for a in 0..3 {
            out.rate_rad_s[a] = out.dtheta_rad[a] / dt;
        }
        Some(out)
    }
}

/// Health bookkeeping (fixed buffers, no allocation after `new`).
pub struct HealthState {
    last: [AxisMsg; 3],
    lat_us: [f64; 4096],
    n_lat: usize,
    published: u64,
    stand_ins: u64,
    restarts: u64,
    period_published: u64,
    last_seq: u64,
    period_start_ns: u64,
}

impl HealthState {
    /// Empty, period starting at `now_ns`.
    pub fn new(now_ns: u64) -> Self {
        Self {
            last: [AxisMsg::default(); 3],
            lat_us: [0.0; 4096],
            n_lat: 0,
            published: 0,
            stand_ins: 0,
            restarts: 0,
            period_published: 0,
            last_seq: 0,
            period_start_ns: now_ns,
        }
    }

    /// Notes an axis message.
    pub fn axis(&mut self, m: &AxisMsg) {
        self.last[usize::from(m.axis.min(2))] = *m;
    }

    /// Notes a published message at `now_ns`.
    pub fn published(&mut self, r: &StrippedRate, now_ns: u64) {
        self.published += 1;
        self.period_published += 1;
        self.last_seq = r.seq;
        if r.flags & rate_flags::STAND_IN != 0 {
            self.stand_ins += 1;
        }
        if r.flags & rate_flags::RESTARTED != 0 {
            self.restarts += 1;
        }
        if self.n_lat < self.lat_us.len() {
            self.lat_us[self.n_lat] = now_ns.saturating_sub(r.t_ns) as f64 / 1e3;
            self.n_lat += 1;
        }
    }

    /// The health message of the period ending at `now_ns`; starts the next period.
    pub fn take(&mut self, now_ns: u64) -> HealthMsg {
        let lat = &mut self.lat_us[..self.n_lat];
        let mut q = |f: f64| -> f64 {
            if lat.is_empty() {
                return f64::NAN;
            }
            let k = ((lat.len() - 1) as f64 * f) as usize;
            *lat.select_nth_unstable_by(k, f64::total_cmp).1
        };
        let latency_us = [q(0.5), q(0.99), q(1.0)];
        let dt = now_ns.saturating_sub(self.period_start_ns) as f64 / 1e9;
        let axes = std::array::from_fn(|a| AxisHealth::from(&self.last[a]));
        let h = HealthMsg {
            t_ns: now_ns,
            seq: self.last_seq,
            published: self.published,
            stand_ins: self.stand_ins,
            restarts: self.restarts,
            rate_hz: if dt > 0.0 {
                self.period_published as f64 / dt
            } else {
                0.0
            },
            latency_us,
            axes,
        };
        self.n_lat = 0;
        self.period_published = 0;
        self.period_start_ns = now_ns;
        h
    }
}

/// Health period, ms (~10 Hz).
pub const HEALTH_MS: u64 = 100;

/// Runs fusion until SIGINT/SIGTERM.
pub fn run(cfg: &Config) -> Result<()> {
    super::apply_realtime(
        "fusion",
        &cfg.realtime[crate::config::StageKind::Fusion as usize],
    );
    let node = rlg_ipc::node("rlgd-fusion")?;
    let rate = Outbox::<StrippedRate>::open(&node, RATE_SERVICE, Qos::RATE)?;
    let health_out = Outbox::<HealthMsg>::open(&node, HEALTH_SERVICE, Qos::HEALTH)?;
    let mut health = Box::new(HealthState::new(monotonic_ns()));
    let inboxes = [
        Inbox::<AxisMsg>::open(
            &node,
            AXIS_SERVICES[0],
            Qos::INTERNAL,
            Qos::INTERNAL.max_buffer,
        )?,
        Inbox::<AxisMsg>::open(
            &node,
            AXIS_SERVICES[1],
            Qos::INTERNAL,
            Qos::INTERNAL.max_buffer,
        )?,
        Inbox::<AxisMsg>::open(
            &node,
            AXIS_SERVICES[2],
            Qos::INTERNAL,
            Qos::INTERNAL.max_buffer,
        )?,
    ];
    let mut aligner = Aligner::with_deadline(
        1.0 / cfg.rate_hz,
        Qos::INTERNAL.max_buffer,
        cfg.fusion_late_ms,
    );
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .context("waitset")?;
    let guards = [
        waitset
            .attach_notification(inboxes[0].listener())
            .context("attach x")?,
        waitset
            .attach_notification(inboxes[1].listener())
            .context("attach y")?,
        waitset
            .attach_notification(inboxes[2].listener())
            .context("attach z")?,
    ];
    let _tick = waitset
        .attach_interval(Duration::from_millis(50))
        .context("interval")?;
    tracing::info!(stage = "fusion", "running");
    let mut failure = None;
    let r = waitset.wait_and_process(|id| {
        for (g, inbox) in guards.iter().zip(&inboxes) {
            if id.has_event_from(g) {
                inbox.consume_events();
            }
        }
        for inbox in &inboxes {
            loop {
                match inbox.receive() {
                    Ok(Some(m)) => {
                        health.axis(&m);
                        aligner.push(m);
                    }
                    Ok(None) => break,
                    Err(e) => {
                        failure = Some(e);
                        return CallbackProgression::Stop;
                    }
                }
            }
        }
        let now = monotonic_ns();
        while let Some(msg) = aligner.pop(now) {
            // ICD §7: the event service is notified after every publish
            if let Err(e) = rate.send(msg) {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
            health.published(&msg, monotonic_ns());
        }
        if now.saturating_sub(health.period_start_ns) >= HEALTH_MS * 1_000_000 {
            if let Err(e) = health_out.send(health.take(now)) {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    if let Some(e) = failure {
        return Err(e.into());
    }
    tracing::info!(stage = "fusion", result = ?r, "stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(axis: u8, seq: u64) -> AxisMsg {
        AxisMsg {
            axis,
            seq,
            t_ns: 1000,
            dtheta_rad: 1.0 + axis as f64,
            span: 1,
            valid: 1,
            ..Default::default()
        }
    }

    #[test]
    fn aligns_three_axes_by_seq() {
        let mut sut = Aligner::new(0.0005, 16);
        sut.push(m(0, 5));
        sut.push(m(1, 5));
        assert!(sut.pop(1000).is_none(), "waits for z");
        sut.push(m(2, 5));
        let r = sut.pop(1000).expect("complete");
        assert_eq!((r.seq, r.valid, r.flags), (5, 0b111, 0));
        assert_eq!(r.dtheta_rad, [1.0, 2.0, 3.0]);
        assert_eq!(r.rate_rad_s[0], 1.0 / 0.0005);
    }

    #[test]
    fn health_reports_rate_latency_and_axes() {
        let mut sut = HealthState::new(0);
        let mut a = m(1, 7);
        a.k_gain = 0.86;
        sut.axis(&a);
        for k in 0..10u64 {
            let r = StrippedRate {
                seq: k,
                t_ns: k * 1_000_000,
                ..Default::default()
            };
            sut.published(&r, k * 1_000_000 + (k + 1) * 1_000); // latency 1..10 us
        }
        let h = sut.take(100_000_000);
        assert_eq!((h.seq, h.published), (9, 10));
        assert!((h.rate_hz - 100.0).abs() < 1e-9);
        assert_eq!(h.latency_us, [5.0, 9.0, 10.0]);
        assert_eq!(h.axes[1].k_gain, 0.86);
        let h2 = sut.take(200_000_000);
        assert_eq!(h2.rate_hz, 0.0);
        assert!(h2.latency_us[0].is_nan());
    }

    #[test]
    fn a_late_axis_is_published_without_after_the_deadline() {
        let mut sut = Aligner::new(0.0005, 16);
        sut.push(m(0, 1));
        sut.push(m(1, 1));
        // 2 kHz: min(100 ms, 200 periods) = 100 ms
        assert!(sut.pop(1000 + LATE_MS * 1_000_000 - 1).is_none());
        let r = sut
            .pop(1000 + LATE_MS * 1_000_000)
            .expect("deadline passed");
        assert_eq!(r.valid, 0b011);
        assert_ne!(r.flags & rate_flags::STAND_IN, 0);
    }
}
