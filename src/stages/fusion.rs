//! `rlgd fusion`: aligns the three axes by sample index and publishes one
//! [`StrippedRate`] per sample on `rlg/rate` (ICD §7), notifying its event
//! service after every publish.
//!
//! The axes arrive in the same sample order (each worker processes the same
//! `rlg/raw` stream), so alignment is three FIFOs: while all three heads
//! exist and agree, one message goes out. An axis whose head is missing for
//! longer than [`LATE_MS`] (worker dead or stalled) is published without it
//! (its valid bit cleared, `STAND_IN` flagged).
//! **Interim:** the stand-in with frozen parameters that keeps its pulses
//! (DESIGN.md) replaces this in the faults issue.

use std::collections::VecDeque;
use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use rlg_ipc::{rate_flags, AxisMsg, Inbox, Outbox, Qos, StrippedRate, AXIS_SERVICES, RATE_SERVICE};

use super::monotonic_ns;
use crate::config::Config;

/// An axis later than this is published without (ms).
pub const LATE_MS: u64 = 500;

/// Fusion state (pure, no I/O): feed [`AxisMsg`]s, take [`StrippedRate`]s.
pub struct Aligner {
    queues: [VecDeque<AxisMsg>; 3],
    period_s: f64,
}

impl Aligner {
    /// For samples of `period_s`; queues preallocated for `cap` samples each.
    pub fn new(period_s: f64, cap: usize) -> Self {
        Self {
            queues: std::array::from_fn(|_| VecDeque::with_capacity(cap)),
            period_s,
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
        if !complete && !skipped && now_ns.saturating_sub(oldest) < LATE_MS * 1_000_000 {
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

/// Runs fusion until SIGINT/SIGTERM.
pub fn run(cfg: &Config) -> Result<()> {
    let node = rlg_ipc::node("rlgd-fusion")?;
    let rate = Outbox::<StrippedRate>::open(&node, RATE_SERVICE, Qos::RATE)?;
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
    let mut aligner = Aligner::new(1.0 / cfg.rate_hz, Qos::INTERNAL.max_buffer);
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
                    Ok(Some(m)) => aligner.push(m),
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
    fn a_late_axis_is_published_without_after_the_deadline() {
        let mut sut = Aligner::new(0.0005, 16);
        sut.push(m(0, 1));
        sut.push(m(1, 1));
        assert!(sut.pop(1000 + LATE_MS * 1_000_000 - 1).is_none());
        let r = sut
            .pop(1000 + LATE_MS * 1_000_000)
            .expect("deadline passed");
        assert_eq!(r.valid, 0b011);
        assert_ne!(r.flags & rate_flags::STAND_IN, 0);
    }
}
