//! When the driver publishes a sample: each sample's latch time `t_ns`
//! (CLOCK_MONOTONIC, the `t_ns` of `rlg/raw`), how it is waited for, and
//! when `rlg/raw`'s listeners are notified.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Result;
use rlg_ipc::{Inbox, Outbox, RawMsg, StrippedRate};
use rlg_source::SimTimebase;
use rlg_types::RawSample;

use crate::daemon::realtime::{monotonic_ns, wait_until_ns};

/// Samples the fast replay may run ahead of `rlg/rate`.
pub const MAX_IN_FLIGHT: u64 = 256;

/// Samples the fast replay publishes per notification of `rlg/raw` (every
/// other pacing notifies each sample).
pub const NOTIFY_BATCH: u32 = 64;

/// How each sample's latch time is chosen and waited for.
pub enum Pacing {
    /// The simulated gyro: sample `k` latches at `tb.latch_ns(k)`, i.e.
    /// `t0 + (k + 1) T`, an absolute deadline waited for (`spin`: polling
    /// the clock); a deadline already past (a resume's merged sample) is
    /// met at once.
    Deadline {
        /// The run's time base.
        tb: SimTimebase,
        /// Poll the clock instead of sleeping.
        spin: bool,
    },
    /// A live bus: the latch is when the bus delivered the sample, now.
    Now,
    /// A recording at its recorded pace: `t = t0 + (t_s - t_s0)`, where the
    /// first sample published (recording time `t_s0`) latches now (`t0`);
    /// a recording time before `t_s0` latches at `t0`.
    Recorded {
        /// `(t_s0, t0)`, once the first sample is out.
        origin: Option<(f64, u64)>,
        /// Poll the clock instead of sleeping.
        spin: bool,
    },
    /// A recording as fast as the pipeline takes it: never more than
    /// [`MAX_IN_FLIGHT`] samples ahead of `rlg/rate` (credit-based flow
    /// control, so nothing is dropped), latching now; notified every
    /// [`NOTIFY_BATCH`] samples.
    Credit(Box<Credit>),
}

/// The fast replay's flow control state.
pub struct Credit {
    rate: Inbox<StrippedRate>,
    /// Newest `seq` seen on `rlg/rate`.
    acked: u64,
    /// Samples paced so far.
    sent: u64,
    /// Samples published since the last notification.
    unnotified: u32,
}

impl Pacing {
    /// The fast replay's pacing, credited by `rate` (`rlg/rate`).
    pub fn credit(rate: Inbox<StrippedRate>) -> Self {
        Self::Credit(Box::new(Credit {
            rate,
            acked: 0,
            sent: 0,
            unnotified: 0,
        }))
    }

    /// Chooses the latch time of `s`, ns, and waits for it; the driver
    /// publishes `s` with it next. The fast replay first waits for credit
    /// (notifying `out`, so the pipeline sees what it holds back, until
    /// `stop`).
    pub fn pace(&mut self, s: &RawSample, out: &Outbox<RawMsg>, stop: &AtomicBool) -> Result<u64> {
        if let Self::Credit(c) = self {
            c.wait(s.seq, out, stop)?;
        }
        let (t_ns, wait) = self.latch_ns(s, monotonic_ns);
        if let Some(spin) = wait {
            wait_until_ns(t_ns, spin);
        }
        Ok(t_ns)
    }

    /// The latch time of `s` (`now` read only if the pacing needs the
    /// clock) and, if it is to be waited for, whether by spinning.
    fn latch_ns(&mut self, s: &RawSample, now: impl FnOnce() -> u64) -> (u64, Option<bool>) {
        match self {
            Self::Deadline { tb, spin } => (tb.latch_ns(s.seq), Some(*spin)),
            Self::Now | Self::Credit(_) => (now(), None),
            Self::Recorded { origin, spin } => match *origin {
                Some((t_s0, t0)) => (t0 + ((s.t_s - t_s0).max(0.0) * 1e9) as u64, Some(*spin)),
                None => {
                    let t0 = now();
                    *origin = Some((s.t_s, t0));
                    (t0, None)
                }
            },
        }
    }

    /// After a sample is published: whether to notify `rlg/raw` now (each
    /// sample, except the fast replay's batches of [`NOTIFY_BATCH`]).
    pub fn notify_now(&mut self) -> bool {
        match self {
            Self::Credit(c) => {
                c.unnotified += 1;
                if c.unnotified >= NOTIFY_BATCH {
                    c.unnotified = 0;
                    true
                } else {
                    false
                }
            }
            _ => true,
        }
    }
}

impl Credit {
    /// Waits until `seq` is within [`MAX_IN_FLIGHT`] of the newest `seq` on
    /// `rlg/rate` (the first [`MAX_IN_FLIGHT`] samples go at once), or
    /// `stop`.
    fn wait(&mut self, seq: u64, out: &Outbox<RawMsg>, stop: &AtomicBool) -> Result<()> {
        loop {
            while let Some(m) = self.rate.receive()? {
                self.acked = self.acked.max(m.seq);
            }
            if seq <= self.acked.saturating_add(MAX_IN_FLIGHT)
                || self.sent < MAX_IN_FLIGHT
                || stop.load(Ordering::Relaxed)
            {
                break;
            }
            out.notify()?;
            self.rate.wait(Duration::from_millis(20))?;
        }
        self.sent += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(seq: u64, t_s: f64) -> RawSample {
        RawSample {
            seq,
            t_s,
            span: 1,
            ..RawSample::default()
        }
    }

    fn no_clock() -> u64 {
        panic!("the clock is not read")
    }

    #[test]
    fn the_simulated_gyro_waits_for_its_absolute_deadlines() {
        let tb = SimTimebase {
            t0_ns: 1_000,
            period_ns: 500_000,
        };
        let mut p = Pacing::Deadline { tb, spin: false };
        assert_eq!(p.latch_ns(&at(0, 0.0005), no_clock), (501_000, Some(false)));
        assert_eq!(
            p.latch_ns(&at(41, 0.021), no_clock),
            (21_001_000, Some(false))
        );
        assert!(p.notify_now());
    }

    #[test]
    fn the_bus_latches_now() {
        let mut p = Pacing::Now;
        assert_eq!(p.latch_ns(&at(5, 0.0), || 77), (77, None));
        assert!(p.notify_now());
    }

    #[test]
    fn a_recording_keeps_its_pace_from_its_first_sample_published() {
        let mut p = Pacing::Recorded {
            origin: None,
            spin: true,
        };
        // the first sample latches now, without a wait
        assert_eq!(p.latch_ns(&at(100, 10.0), || 5_000), (5_000, None));
        // the others at their recorded offset, waited for
        assert_eq!(
            p.latch_ns(&at(101, 10.25), no_clock),
            (250_005_000, Some(true))
        );
        assert_eq!(
            p.latch_ns(&at(102, 12.0), no_clock),
            (2_000_005_000, Some(true))
        );
        // a recording time before the first: at the first's latch
        assert_eq!(p.latch_ns(&at(103, 9.0), no_clock), (5_000, Some(true)));
        assert!(p.notify_now());
    }
}
