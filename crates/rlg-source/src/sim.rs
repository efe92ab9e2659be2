//! The simulated gyro ([`gyro_sim::Simulator`]) as a [`SampleSource`].

use gyro_sim::Simulator;
use rlg_types::{RawSample, SourceStats};

use crate::{SampleSource, SourceError};

/// The time base of a simulated gyro run on a monotonic clock: sample `k`
/// latches at
///
/// ```text
/// latch_ns(k) = t0_ns + (k + 1) * period_ns
/// ```
///
/// (the simulator's own `t_s = (k + 1) / rate_hz`, shifted to `t0_ns`). A
/// restarted driver keeps its predecessor's `t0_ns`, so the periods latched
/// while no driver ran are the ones with `latch_ns(k) <= now`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimTimebase {
    /// Time origin, ns (the instant of `t_s = 0`).
    pub t0_ns: u64,
    /// Sample period, ns.
    pub period_ns: u64,
}

impl SimTimebase {
    /// The time base of a run at `rate_hz` from `t0_ns`.
    pub fn new(t0_ns: u64, rate_hz: f64) -> Self {
        Self {
            t0_ns,
            period_ns: Self::period_ns(rate_hz),
        }
    }

    /// The sample period at `rate_hz`, `round(1e9 / rate_hz)` ns: the one
    /// formula the driver paces by and the supervisor resumes by (a
    /// restarted driver's latch times must be its predecessor's).
    pub fn period_ns(rate_hz: f64) -> u64 {
        (1e9 / rate_hz).round() as u64
    }

    /// When sample `seq` latches: `t0_ns + (seq + 1) * period_ns`
    /// (saturating).
    #[inline]
    pub fn latch_ns(&self, seq: u64) -> u64 {
        seq.saturating_add(1)
            .saturating_mul(self.period_ns)
            .saturating_add(self.t0_ns)
    }
}

/// The simulated gyro as a sample source: the simulator's samples (its
/// truth dropped), with the counters a source keeps (`samples`; `gaps` and
/// `missing` for samples after dropped rows; `spans` for samples covering
/// `span > 1` periods).
///
/// [`SimSource::resume`] continues a run after a restart: the periods the
/// predecessor published are skipped, and the ones latched since, while no
/// driver ran, come first as one sample covering them all
/// ([`RawSample::latch`]: their pulses add up, `span` counts their
/// periods), so no pulse is lost and none is counted twice.
///
/// ```
/// use gyro_sim::{Scenario, Simulator};
/// use rlg_source::{SampleSource, SimSource, SimTimebase};
///
/// let mut cfg = Scenario::Static.config(7);
/// cfg.duration_s = 0.01; // 20 samples at 2 kHz
/// let tb = SimTimebase { t0_ns: 1_000, period_ns: 500_000 };
/// // the predecessor published samples 0..=4; now, sample 9 has latched
/// let now = tb.latch_ns(9);
/// let mut src = SimSource::resume(Simulator::new(&cfg)?, 4, tb, now);
/// let m = src.next_sample().unwrap().unwrap();
/// assert_eq!((m.seq, m.span), (9, 5)); // periods 5..=9 in one sample
/// assert_eq!(src.next_sample().unwrap().unwrap().seq, 10);
/// assert_eq!(src.stats().spans, 1);
/// # Ok::<(), gyro_sim::SimError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SimSource {
    sim: Simulator,
    /// Returned before the simulator's next samples, in this order: the
    /// merged sample of a resume, then the first sample after it.
    queued: [Option<RawSample>; 2],
    stats: SourceStats,
}

impl SimSource {
    /// A run from its start.
    pub fn new(sim: Simulator) -> Self {
        Self {
            sim,
            queued: [None, None],
            stats: SourceStats::default(),
        }
    }

    /// A run resumed after sample `after_seq` (the last one a predecessor
    /// published) at `now_ns` on `tb`'s clock: the samples `seq <=
    /// after_seq` are skipped, the ones with `tb.latch_ns(seq) <= now_ns`
    /// are merged into the first sample [`next_sample`](SampleSource::next_sample)
    /// returns ([`SimSource::merged`]), then the run goes on. If no period
    /// has latched since `after_seq`, nothing is merged.
    ///
    /// The merge computes the skipped and latched periods at once (the
    /// simulator is closed form: about a second per 2000 s of a 2 kHz run).
    pub fn resume(mut sim: Simulator, after_seq: u64, tb: SimTimebase, now_ns: u64) -> Self {
        let mut merged: Option<RawSample> = None;
        let mut first = None;
        for (s, _) in sim.by_ref() {
            if s.seq <= after_seq {
                continue;
            }
            if tb.latch_ns(s.seq) > now_ns {
                first = Some(s);
                break;
            }
            match merged.as_mut() {
                Some(m) => m.latch(&s),
                None => merged = Some(s),
            }
        }
        Self {
            sim,
            queued: [merged, first],
            stats: SourceStats::default(),
        }
    }

    /// The merged sample of a [`resume`](Self::resume) while it is not yet
    /// returned: it carries the periods latched since the predecessor's
    /// last sample (`span` of them, ending at its `seq`).
    pub fn merged(&self) -> Option<&RawSample> {
        self.queued[0].as_ref()
    }

    /// The counters of `s`, delivered.
    fn count(&mut self, s: &RawSample) {
        self.stats.samples += 1;
        if s.missing > 0 {
            self.stats.gaps += 1;
            self.stats.missing += u64::from(s.missing);
        }
        if s.span > 1 {
            self.stats.spans += 1;
        }
    }
}

impl SampleSource for SimSource {
    fn next_sample(&mut self) -> Option<Result<RawSample, SourceError>> {
        let s = match self.queued.iter_mut().find_map(Option::take) {
            Some(s) => s,
            None => self.sim.next()?.0,
        };
        self.count(&s);
        Some(Ok(s))
    }

    fn stats(&self) -> &SourceStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gyro_sim::{Scenario, SimConfig, StreamFaults};
    use rlg_types::SampleFlags;

    const TB: SimTimebase = SimTimebase {
        t0_ns: 7_000_000_000,
        period_ns: 500_000,
    };

    fn cfg(samples: u32) -> SimConfig {
        let mut c = Scenario::Demo.config(3);
        c.rate_hz = 2000.0;
        c.duration_s = f64::from(samples) / 2000.0;
        c
    }

    fn sim(c: &SimConfig) -> Simulator {
        Simulator::new(c).expect("valid")
    }

    /// The simulator's samples, straight.
    fn samples(c: &SimConfig) -> Vec<RawSample> {
        sim(c).map(|(s, _)| s).collect()
    }

    fn drain(src: &mut SimSource) -> Vec<RawSample> {
        std::iter::from_fn(|| src.next_sample().map(|s| s.expect("no error"))).collect()
    }

    /// The RLG and V/F pulses of `s`, per axis.
    fn pulses(s: &[RawSample]) -> [[i64; 3]; 2] {
        s.iter().fold([[0; 3]; 2], |mut a, s| {
            for (sums, incs) in a.iter_mut().zip([s.rlg, s.vf]) {
                for (sum, inc) in sums.iter_mut().zip(incs) {
                    *sum += i64::from(inc);
                }
            }
            a
        })
    }

    #[test]
    fn latch_times_are_t0_plus_the_periods_ended() {
        assert_eq!(TB.latch_ns(0), 7_000_500_000);
        assert_eq!(TB.latch_ns(9), 7_005_000_000);
        assert_eq!(TB.latch_ns(u64::MAX), u64::MAX);
    }

    #[test]
    fn a_fresh_run_is_the_simulator_counted() {
        let c = cfg(100);
        let mut src = SimSource::new(sim(&c));
        assert!(src.merged().is_none());
        let got = drain(&mut src);
        assert_eq!(got, samples(&c));
        let st = src.stats();
        assert_eq!((st.samples, st.gaps, st.missing, st.spans), (100, 0, 0, 0));
    }

    #[test]
    fn the_merge_covers_exactly_the_periods_latched_since_the_predecessor() {
        let c = cfg(200);
        let all = samples(&c);
        // predecessor published 0..=49; periods 50..=119 latched, the
        // clock is between latches 119 and 120
        let now = TB.latch_ns(119) + TB.period_ns / 2;
        let mut src = SimSource::resume(sim(&c), 49, TB, now);
        let m = *src.merged().expect("merged");
        assert_eq!((m.seq, m.span, m.missing), (119, 70, 0));
        assert!(m.flags.contains(SampleFlags::SPAN));
        assert_eq!(m.t_s, all[119].t_s);
        assert_eq!(pulses(&[m]), pulses(&all[50..120]));
        let got = drain(&mut src);
        assert_eq!(got[0], m);
        assert!(src.merged().is_none());
        // then every later period as the simulator has it
        assert_eq!(&got[1..], &all[120..]);
        // seq advances by span: every period after the predecessor once
        let mut prev = 49;
        for s in &got {
            assert_eq!(s.seq, prev + u64::from(s.missing) + u64::from(s.span));
            prev = s.seq;
        }
        assert_eq!(prev, 199);
        let st = src.stats();
        assert_eq!((st.samples, st.gaps, st.missing, st.spans), (81, 0, 0, 1));
    }

    #[test]
    fn no_pulse_is_lost_across_a_resume() {
        let c = cfg(300);
        let all = samples(&c);
        for (after, latched) in [(0, 1), (10, 12), (99, 150), (250, 299), (298, 299)] {
            let mut src = SimSource::resume(sim(&c), after, TB, TB.latch_ns(latched));
            let got = drain(&mut src);
            let want = pulses(&all[after as usize + 1..]);
            assert_eq!(pulses(&got), want, "after {after}, latched {latched}");
            assert_eq!(src.stats().samples, got.len() as u64);
            let span = latched - after;
            assert_eq!(got[0].span, span as u32, "after {after}, latched {latched}");
            assert_eq!(src.stats().spans, u64::from(span > 1));
        }
    }

    #[test]
    fn before_the_next_latch_nothing_is_merged() {
        let c = cfg(50);
        let all = samples(&c);
        let mut src = SimSource::resume(sim(&c), 20, TB, TB.latch_ns(21) - 1);
        assert!(src.merged().is_none());
        assert_eq!(drain(&mut src), &all[21..]);
        // the run ended before the predecessor's last sample: nothing
        let mut src = SimSource::resume(sim(&c), 60, TB, TB.latch_ns(100));
        assert!(src.merged().is_none());
        assert!(src.next_sample().is_none());
        // latched past the end: everything left in one sample
        let mut src = SimSource::resume(sim(&c), 20, TB, TB.latch_ns(1000));
        let got = drain(&mut src);
        assert_eq!(got.len(), 1);
        assert_eq!((got[0].seq, got[0].span), (49, 29));
    }

    #[test]
    fn gaps_are_counted_and_merged_with_their_missing_periods() {
        let mut c = cfg(4000);
        c.faults = StreamFaults {
            drop_fraction: 0.01,
            drop_burst_max: 3,
        };
        let all = samples(&c);
        let gaps = all.iter().filter(|s| s.missing > 0).count() as u64;
        assert!(gaps > 5, "{gaps}");
        let mut src = SimSource::new(sim(&c));
        drain(&mut src);
        let st = *src.stats();
        assert_eq!(st.samples, all.len() as u64);
        assert_eq!(st.gaps, gaps);
        assert_eq!(
            st.missing,
            all.iter().map(|s| u64::from(s.missing)).sum::<u64>()
        );
        // resumed after an emitted sample: the merge's pulses and missing
        // periods are those of the samples it covers; seq still advances
        // by missing + span
        let after = all.iter().rev().find(|s| s.seq <= 999).expect("some").seq;
        let mut src = SimSource::resume(sim(&c), after, TB, TB.latch_ns(2999));
        let got = drain(&mut src);
        let covered: Vec<&RawSample> = all
            .iter()
            .filter(|s| s.seq > after && s.seq <= 2999)
            .collect();
        let m = got[0];
        assert_eq!(m.seq, covered.last().expect("some").seq);
        assert_eq!(
            u64::from(m.missing),
            covered.iter().map(|s| u64::from(s.missing)).sum::<u64>()
        );
        assert_eq!(
            u64::from(m.missing) + u64::from(m.span),
            m.seq - after,
            "every period after the predecessor's once"
        );
        let tail: Vec<RawSample> = all.iter().filter(|s| s.seq > 2999).copied().collect();
        assert_eq!(&got[1..], &tail[..]);
        assert_eq!(
            pulses(&got),
            pulses(
                &all.iter()
                    .filter(|s| s.seq > after)
                    .copied()
                    .collect::<Vec<_>>()
            )
        );
    }
}
