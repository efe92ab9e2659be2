//! The pure core of `rlgd fusion` (no I/O, no clock: times are passed in):
//! [`Fusion`] aligns the three axes by sample index and makes one
//! [`StrippedRate`] per raw sample (ICD §7); [`HealthState`] keeps the
//! figures of `rlg/health`; [`Pacer`] spreads a backlog; [`axis_msg`] is the
//! worker's message for one estimator output.
//!
//! The raw stream is the master sequence (one output per raw sample, so a
//! consumer summing `dtheta_rad` loses nothing), and it feeds per axis
//!
//! * a stand-in ([`FrozenStrip`]): while the worker's output arrives, it
//!   follows the worker (last healthy `K`, phase, frequency and bias); when an axis' output is later than the deadline (its
//!   worker died or stalled: [`LATE_MS`], at most [`LATE_SAMPLES`] periods, so
//!   that the backlog then released fits a subscriber's 256-sample buffer),
//!   or the worker skipped the sample (a restarted worker starts later),
//!   fusion strips the axis itself with the frozen parameters, clears its
//!   valid bit and flags `STAND_IN`; it hands back at the second *valid*
//!   worker output in a row for a sample not yet published (a restarted
//!   worker is valid within one window of its warm start);
//! * the integrity check ([`Integrity`]): trapping beside stripping, the
//!   difference of the integrated angles at whole dither cycles.
//!
//! Increments are RLG counts throughout (the workers' [`AxisMsg`]
//! `dtheta_counts`, the stand-in's, the integrity check's); each axis'
//! `dtheta_rad` is made once, `dtheta_counts * rlg_pulse_rad`, the product
//! the estimator makes, so that an axis its worker stripped is published
//! with the estimator's `dtheta_rad` bit for bit (as `rlgd strip` writes it).
//!
//! Every [`HEALTH_MS`] the stage publishes [`HealthState::take`]'s
//! [`HealthMsg`]: per-axis state, K, bias, frequency, phase, residual,
//! dither amplitudes, stand-in and integrity; the driver's source counters;
//! rate, stand-ins, restarts, gaps and latch-to-publish latency percentiles.
//! Nothing here allocates after `new` (`tests/alloc_stages.rs`).

use std::collections::VecDeque;

use hdrhistogram::Histogram;
use rlg_estimator::{AxisInput, AxisOutput, EstimatorConfig, FrozenStrip, Integrity, WarmStart};
use rlg_ipc::{
    AxisHealth, AxisMsg, HealthMsg, RateFlags, RawMsg, SourceHealth, StrippedRate,
    INTEGRITY_ALARM_PULSES,
};
use rlg_types::{Axis, SampleFlags};

/// Latency histogram bounds, ns: 1 ns .. 10 s, 2 significant digits (a
/// value is known to 1 %; ~26 KB).
const LATENCY_MIN_NS: u64 = 1;
const LATENCY_MAX_NS: u64 = 10_000_000_000;

/// The message a worker publishes for one estimator output of `raw`: the
/// estimator's output (the increment in RLG counts, as the estimator made
/// it), and valid only if the estimator says so and the
/// sample's counters were unambiguous ([`AxisOutput::valid_for`], the rule
/// `rlgd strip` applies too).
pub fn axis_msg(axis: usize, raw: &RawMsg, o: &AxisOutput) -> AxisMsg {
    AxisMsg {
        seq: raw.seq,
        t_ns: raw.t_ns,
        dtheta_counts: o.dtheta_counts,
        k_gain: o.k_gain,
        bias_counts: o.bias_counts,
        freq_hz: o.freq_hz,
        phase_rad: o.phase_rad,
        residual_counts: o.residual_counts,
        amp_vf_counts: o.amp_vf_counts,
        amp_rlg_counts: o.amp_rlg_counts,
        span: raw.span,
        axis: axis as u8,
        state: o.state.code(),
        reason: o.reason.code(),
        valid: u8::from(o.valid_for(SampleFlags::from_bits_retain(raw.flags))),
        restarted: u8::from(o.restarted),
        pad: [0; 7],
    }
}

/// An axis later than this is stood in for (ms).
pub const LATE_MS: u64 = 100;
/// ... and at most this many sample periods.
pub const LATE_SAMPLES: f64 = 200.0;

/// How one axis of a published sample was stripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisSource {
    /// By its worker.
    Worker,
    /// By fusion's stand-in.
    StandIn,
}

/// Fusion state (pure, no I/O): feed [`RawMsg`]s and [`AxisMsg`]s, take
/// [`StrippedRate`]s. Allocates only in `new`.
pub struct Fusion {
    raw: VecDeque<(RawMsg, u64)>,
    queues: [VecDeque<AxisMsg>; 3],
    stand: [FrozenStrip; 3],
    integrity: [Integrity; 3],
    pulse_rad: [f64; 3],
    period_s: f64,
    late_ns: u64,
    restarted: [bool; 3],
    worker_valid: [bool; 3],
    last_source: [AxisSource; 3],
    stand_in_samples: [u64; 3],
    raw_dropped: u64,
    floor: Option<u64>,
    resumed: Option<u64>,
    last_seq: Option<u64>,
}

impl Fusion {
    /// For the axes of `cfgs`; queues preallocated for `cap` samples each;
    /// the deadline is `late_ms` (`None`: min([`LATE_MS`], [`LATE_SAMPLES`] periods)).
    pub fn new(cfgs: &[EstimatorConfig; 3], cap: usize, late_ms: Option<f64>) -> Self {
        let period_s = cfgs[0].dt_s;
        let late_ns = match late_ms {
            Some(ms) => (ms * 1e6) as u64,
            None => (LATE_MS as f64 * 1e6).min(LATE_SAMPLES * period_s * 1e9) as u64,
        };
        Self {
            raw: VecDeque::with_capacity(cap),
            queues: std::array::from_fn(|_| VecDeque::with_capacity(cap)),
            stand: std::array::from_fn(|a| FrozenStrip::new(&cfgs[a])),
            integrity: std::array::from_fn(|a| Integrity::new(&cfgs[a], 1.0, 2.0)),
            pulse_rad: std::array::from_fn(|a| cfgs[a].rlg_pulse_rad),
            period_s,
            late_ns,
            restarted: [false; 3],
            worker_valid: [false; 3],
            last_source: [AxisSource::Worker; 3],
            stand_in_samples: [0; 3],
            raw_dropped: 0,
            floor: None,
            resumed: None,
            last_seq: None,
        }
    }

    /// The deadline of a late axis, ns of [`RunClock`] time.
    pub fn late_ns(&self) -> u64 {
        self.late_ns
    }

    /// Continues after sample `seq` (a restarted fusion: the last sample its
    /// predecessor published), republishing the [`rlg_ipc::REPUBLISH`]
    /// samples up to `seq` from the services' history, flagged `REPEAT`: a
    /// subscriber that had not read them lost them with the dead publisher's
    /// memory. Older raw samples are skipped; if the first one published
    /// after `seq` is not `seq + 1`, it is flagged `GAP` (the history did
    /// not reach back).
    pub fn resume_after(&mut self, seq: u64) {
        self.floor = Some(seq.saturating_sub(rlg_ipc::REPUBLISH));
        self.resumed = Some(seq);
    }

    /// Adds a raw sample (the driver's), received at `now_ns` ([`RunClock`]
    /// time).
    pub fn push_raw(&mut self, m: RawMsg, now_ns: u64) {
        if self.floor.is_some_and(|f| m.seq <= f) {
            return;
        }
        if self.raw.len() == self.raw.capacity() {
            // never grow on the sample path; the oldest sample's pulses are lost
            self.raw.pop_front();
            self.raw_dropped += 1;
        }
        self.raw.push_back((m, now_ns));
    }

    /// Adds one axis message (a worker's).
    /// A message naming no axis (a broken peer) is dropped, with a warning.
    pub fn push(&mut self, m: AxisMsg) {
        let Some(axis) = Axis::from_index(usize::from(m.axis)) else {
            tracing::warn!(
                stage = "fusion",
                axis = m.axis,
                seq = m.seq,
                "an axis message naming no axis: dropped"
            );
            return;
        };
        let a = axis.index();
        if m.restarted != 0 {
            self.restarted[a] = true;
        }
        let q = &mut self.queues[a];
        if q.len() == q.capacity() {
            q.pop_front();
        }
        q.push_back(m);
    }

    /// The next sample to publish, if all axes have it, or the deadline
    /// passed at `now_ns` (counted from the raw sample's arrival at fusion,
    /// so that a driver catching up after a freeze is not mistaken for late
    /// workers, in [`RunClock`] time, so that neither is a pause of fusion
    /// itself), or a worker skipped it.
    pub fn pop(&mut self, now_ns: u64) -> Option<StrippedRate> {
        let (r, arrived) = *self.raw.front()?;
        let mut ready = true;
        let mut skipped = false;
        for q in &mut self.queues {
            // messages of samples already published (stood in) or older than
            // fusion's start
            while q.front().is_some_and(|m| m.seq < r.seq) {
                q.pop_front();
            }
            match q.front() {
                Some(m) if m.seq == r.seq => {}
                Some(_) => skipped = true,
                None => ready = false,
            }
        }
        if !ready && !skipped && now_ns.saturating_sub(arrived) < self.late_ns {
            return None;
        }
        self.raw.pop_front();
        let mut out = StrippedRate {
            seq: r.seq,
            t_ns: r.t_ns,
            span: r.span.max(1),
            ..Default::default()
        };
        let sample = r.sample();
        for a in 0..3 {
            let i = AxisInput::from_sample(&sample, rlg_types::Axis::ALL[a]);
            let m = match self.queues[a].front() {
                Some(m) if m.seq == r.seq => self.queues[a].pop_front(),
                _ => None,
            };
            let st = &mut self.stand[a];
            // a worker's first valid output after warming carries the switch
            // of its reconstruction (the start constants): hand back from
            // the second valid output in a row on
            let steady = m.is_some_and(|m| m.valid != 0) && self.worker_valid[a];
            if let Some(m) = m {
                self.worker_valid[a] = m.valid != 0;
            }
            let (counts, valid) = match m {
                Some(_) if st.active() && !steady => (st.strip(i), false),
                Some(m) => {
                    st.release();
                    st.observe(i);
                    if m.valid != 0 {
                        st.set_params(WarmStart {
                            k_gain: m.k_gain,
                            bias_counts: m.bias_counts,
                            freq_hz: m.freq_hz,
                            phase_rad: m.phase_rad,
                        });
                    }
                    (m.dtheta_counts, m.valid != 0)
                }
                None => (st.strip(i), false),
            };
            // the one conversion to rad: for the worker's counts the product
            // the estimator made (`AxisOutput::dtheta_rad`), bit for bit
            out.dtheta_rad[a] = counts * self.pulse_rad[a];
            let source = if st.active() {
                out.insert_flags(RateFlags::STAND_IN);
                self.stand_in_samples[a] += 1;
                AxisSource::StandIn
            } else {
                AxisSource::Worker
            };
            if source != self.last_source[a] {
                // transitions only: nothing is logged per sample
                tracing::info!(
                    stage = "fusion",
                    axis = rlg_types::Axis::ALL[a].name(),
                    seq = r.seq,
                    "{}",
                    match source {
                        AxisSource::StandIn => "stand-in starts (worker late or dead)",
                        AxisSource::Worker => "stand-in ends: the worker's output is used again",
                    }
                );
            }
            self.last_source[a] = source;
            if valid {
                out.valid |= 1 << a;
            }
            if std::mem::take(&mut self.restarted[a]) {
                out.insert_flags(RateFlags::RESTARTED);
            }
            self.integrity[a].update(i, counts, valid);
        }
        if r.missing > 0
            || sample
                .flags
                .intersects(SampleFlags::GAP | SampleFlags::RESYNC)
        {
            out.insert_flags(RateFlags::GAP);
        }
        // raw samples that never reached fusion (its own input overflowed
        // during a stall): their periods are covered by no message
        if let Some(last) = self.last_seq {
            let expected = last + u64::from(r.span.max(1)) + u64::from(r.missing);
            if r.seq > expected {
                self.raw_dropped += r.seq - expected;
                out.insert_flags(RateFlags::GAP);
            }
        }
        self.last_seq = Some(r.seq);
        let first = self.floor.take().is_some();
        if let Some(last) = self.resumed {
            if r.seq <= last {
                out.insert_flags(RateFlags::REPEAT);
            } else {
                self.resumed = None;
                // (a later first: the check of `last_seq` above has seen it)
                if first && r.seq.saturating_sub(u64::from(r.span.max(1))) > last {
                    tracing::warn!(
                        stage = "fusion",
                        after = last,
                        first = r.seq,
                        "resumed: the samples between are not in the history (pulses lost)"
                    );
                    out.insert_flags(RateFlags::GAP);
                }
            }
        }
        if sample.flags.intersects(SampleFlags::COUNTER_AMBIGUITY) {
            out.insert_flags(RateFlags::AMBIGUOUS);
            out.valid = 0;
        }
        let dt = out.span as f64 * self.period_s;
        for a in 0..3 {
            out.rate_rad_s[a] = out.dtheta_rad[a] / dt;
        }
        Some(out)
    }

    /// The stand-in of axis `a`.
    pub fn stand_in(&self, a: usize) -> &FrozenStrip {
        &self.stand[a]
    }

    /// How axis `a` of the last published sample was stripped.
    pub fn source(&self, a: usize) -> AxisSource {
        self.last_source[a]
    }

    /// Fills the stand-in and integrity fields of `h` (axis `a`).
    pub fn axis_health(&self, a: usize, h: &mut AxisHealth) {
        let ig = &self.integrity[a];
        h.stand_in = u8::from(self.last_source[a] == AxisSource::StandIn);
        h.stand_in_samples = self.stand_in_samples[a];
        h.integrity_pulses = ig.error_pulses().unwrap_or(f64::NAN);
        h.integrity_worst_pulses = ig.worst_pulses();
        h.integrity_alarm = u8::from(
            ig.error_pulses()
                .is_some_and(|e| e.abs() > INTEGRITY_ALARM_PULSES),
        );
        h.dither_cycles = ig.crossings();
    }

    /// Raw samples lost to a full input queue.
    pub fn raw_dropped(&self) -> u64 {
        self.raw_dropped
    }
}

/// Health bookkeeping (no allocation after `new`).
pub struct HealthState {
    last: [AxisMsg; 3],
    /// Latch-to-publish latency of the period, ns: every sample of it, 2
    /// significant digits, up to 10 s (allocated once in `new`; a value
    /// beyond is clamped to the top, so recording never allocates).
    latency_ns: Histogram<u64>,
    published: u64,
    stand_ins: u64,
    restarts: u64,
    gaps: u64,
    period_published: u64,
    last_seq: u64,
    period_start_ns: u64,
}

impl HealthState {
    /// Empty, period starting at `now_ns`.
    pub fn new(now_ns: u64) -> Self {
        Self {
            last: [AxisMsg::default(); 3],
            latency_ns: Histogram::new_with_bounds(LATENCY_MIN_NS, LATENCY_MAX_NS, 2)
                .expect("constant bounds are valid"),
            published: 0,
            stand_ins: 0,
            restarts: 0,
            gaps: 0,
            period_published: 0,
            last_seq: 0,
            period_start_ns: now_ns,
        }
    }

    /// Whether the health period that started at the last [`take`](Self::take)
    /// has ended at `now_ns` ([`HEALTH_MS`]).
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns.saturating_sub(self.period_start_ns) >= HEALTH_MS * 1_000_000
    }

    /// Notes an axis message.
    pub fn axis(&mut self, m: &AxisMsg) {
        if let Some(a) = Axis::from_index(usize::from(m.axis)) {
            self.last[a.index()] = *m;
        }
    }

    /// Notes a published message at `now_ns` (a `REPEAT` is not new: each
    /// `seq` counts once, in the process that published it first).
    pub fn published(&mut self, r: &StrippedRate, now_ns: u64) {
        if r.rate_flags().contains(RateFlags::REPEAT) {
            // republished after a restart: the predecessor counted it
            return;
        }
        self.published += 1;
        self.period_published += 1;
        self.last_seq = r.seq;
        if r.rate_flags().contains(RateFlags::STAND_IN) {
            self.stand_ins += 1;
        }
        if r.rate_flags().contains(RateFlags::RESTARTED) {
            self.restarts += 1;
        }
        if r.rate_flags().contains(RateFlags::GAP) {
            self.gaps += 1;
        }
        self.latency_ns
            .saturating_record(now_ns.saturating_sub(r.t_ns));
    }

    /// The health message of the period ending at `now_ns` (stand-in and
    /// integrity from `fusion`, the driver's counters `source`); starts the
    /// next period.
    pub fn take(&mut self, now_ns: u64, fusion: &Fusion, source: &SourceHealth) -> HealthMsg {
        let lat = &self.latency_ns;
        let q = |f: f64| -> f64 {
            if lat.is_empty() {
                return f64::NAN;
            }
            lat.value_at_quantile(f) as f64 / 1e3
        };
        let latency_us = [q(0.5), q(0.99), lat.max() as f64 / 1e3];
        let dt = now_ns.saturating_sub(self.period_start_ns) as f64 / 1e9;
        let axes = std::array::from_fn(|a| {
            let mut h = AxisHealth::from(&self.last[a]);
            fusion.axis_health(a, &mut h);
            h
        });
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
            source: *source,
            fusion_dropped: fusion.raw_dropped(),
            gap_samples: self.gaps,
        };
        self.latency_ns.reset();
        self.period_published = 0;
        self.period_start_ns = now_ns;
        h
    }
}

/// Health period, ms (~10 Hz).
pub const HEALTH_MS: u64 = 100;

/// Fusion's running time, the clock of its deadline: CLOCK_MONOTONIC, with
/// each pause of the stage counted as at most `cap` ns.
///
/// A worker is late when its output is [`Fusion`]'s deadline behind the raw
/// sample's arrival *while fusion ran*. A pause of fusion itself (the VM
/// frozen, its CPU taken by the host, a `SIGSTOP`) stops the workers too,
/// or at least does not tell that they are late; on the wall clock, the
/// samples that were waiting at the pause would be past their deadline at
/// its end and stood in for before the workers could run. With passes of
/// the stage's loop at `t_k`, the running time is
///
/// `v_k = v_{k-1} + min(t_k - t_{k-1}, cap)`,
///
/// so a pause costs at most `cap` of a deadline. Invariants: `v` never
/// exceeds the wall time elapsed, and it advances by `min(gap, cap)` at
/// every pass, so a deadline `D` passes within `ceil(D / cap)` passes
/// whatever the loop's cadence: a dead worker is always stood in for. The
/// stage passes at least every `cap` (its tick), so that `v` runs with the
/// wall clock while it is not paused.
#[derive(Debug, Clone)]
pub struct RunClock {
    last_ns: u64,
    run_ns: u64,
    cap_ns: u64,
}

impl RunClock {
    /// Starting at wall time `now_ns`, pauses counted as at most `cap_ns`.
    pub fn new(now_ns: u64, cap_ns: u64) -> Self {
        Self {
            last_ns: now_ns,
            run_ns: 0,
            cap_ns,
        }
    }

    /// The running time at a pass at wall time `now_ns` (a time before the
    /// last pass counts as that pass).
    pub fn now(&mut self, now_ns: u64) -> u64 {
        let gap = now_ns.saturating_sub(self.last_ns);
        self.last_ns = self.last_ns.max(now_ns);
        self.run_ns += gap.min(self.cap_ns);
        self.run_ns
    }
}

/// Paces publishing after an outage: a token bucket that refills at
/// `CATCH_UP` times the sample rate and holds `BURST` samples.
///
/// A restarted fusion (or one whose input stalled) has a backlog of a few
/// hundred samples: sent at once they overflow a subscriber's 256-sample
/// buffer unless it happens to run within that millisecond. Paced, a
/// subscriber receives at most `BURST + CATCH_UP * rate * D` samples in any
/// `D` seconds, so one that drains every 30 ms loses nothing, and the
/// backlog `B` drains in `B / ((CATCH_UP - 1) * rate)` (~60 ms for 300 at 2
/// kHz). In steady state (one sample a period) the bucket stays full and
/// never delays a sample.
#[derive(Debug, Clone)]
pub struct Pacer {
    tokens: f64,
    per_ns: f64,
    last_ns: u64,
}

impl Pacer {
    /// Samples sent back to back at most.
    pub const BURST: f64 = 32.0;
    /// Catch-up speed, in multiples of the sample rate.
    pub const CATCH_UP: f64 = 3.0;

    /// A full bucket at `now_ns` for samples at `rate_hz`.
    pub fn new(rate_hz: f64, now_ns: u64) -> Self {
        Self {
            tokens: Self::BURST,
            per_ns: Self::CATCH_UP * rate_hz * 1e-9,
            last_ns: now_ns,
        }
    }

    /// Whether a sample may go out at `now_ns` (the bucket refilled first).
    pub fn ready(&mut self, now_ns: u64) -> bool {
        let dt = now_ns.saturating_sub(self.last_ns) as f64;
        self.last_ns = self.last_ns.max(now_ns);
        self.tokens = (self.tokens + dt * self.per_ns).min(Self::BURST);
        self.tokens >= 1.0
    }

    /// One sample went out.
    pub fn spend(&mut self) {
        self.tokens -= 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(axis: u8, seq: u64) -> AxisMsg {
        AxisMsg {
            axis,
            seq,
            t_ns: 1000,
            dtheta_counts: 1.0 + axis as f64,
            span: 1,
            valid: 1,
            ..Default::default()
        }
    }

    fn cfgs() -> [EstimatorConfig; 3] {
        [412.0, 467.0, 523.0].map(|f| {
            EstimatorConfig::new(rlg_estimator::EstimatorSettings::with_defaults(
                2000.0, f, 1.5, 2.0,
            ))
            .expect("valid")
        })
    }

    fn raw(seq: u64) -> RawMsg {
        RawMsg {
            seq,
            t_ns: 1000,
            span: 1,
            rlg: [100, 100, 100],
            vf: [50, 50, 50],
            ..Default::default()
        }
    }

    #[test]
    fn aligns_three_axes_by_seq() {
        let c = cfgs();
        let mut sut = Fusion::new(&c, 16, None);
        sut.push_raw(raw(5), 1000);
        sut.push(m(0, 5));
        sut.push(m(1, 5));
        assert!(sut.pop(1000).is_none(), "waits for z");
        sut.push(m(2, 5));
        let r = sut.pop(1000).expect("complete");
        assert_eq!((r.seq, r.valid, r.flags), (5, 0b111, 0));
        let p = c.each_ref().map(|c| c.rlg_pulse_rad);
        assert_eq!(r.dtheta_rad, [p[0], 2.0 * p[1], 3.0 * p[2]]);
        assert_eq!(r.rate_rad_s[0], p[0] / 0.0005);
        assert!(sut.pop(u64::MAX).is_none(), "one message per raw sample");
    }

    #[test]
    fn a_worker_stripped_axis_is_published_with_the_estimators_rad_bit_for_bit() {
        // dither plus a slow rate, the V/F following the dither: the
        // estimator warms up and converges; every output's rad is its own
        let c = cfgs();
        let mut est = c.clone().map(rlg_estimator::AxisEstimator::new);
        let mut sut = Fusion::new(&c, 16, None);
        let angle = |k: u64, a: usize| -> (f64, f64) {
            let t = k as f64 / 2000.0;
            let f = [412.0, 467.0, 523.0][a];
            let dither = 900.0 * (std::f64::consts::TAU * f * t).sin();
            // K = 2.0 / 1.5 RLG counts per V/F count, the nominal one
            (dither + 37.3 * t, dither * 0.75)
        };
        let mut last = [(0.0f64, 0.0f64); 3];
        let mut valid = 0;
        for k in 1..=10_000u64 {
            let mut r = raw(k);
            for (a, last) in last.iter_mut().enumerate() {
                let (rlg, vf) = angle(k, a);
                r.rlg[a] = (rlg.floor() - last.0.floor()) as i32;
                r.vf[a] = (vf.floor() - last.1.floor()) as i32;
                *last = (rlg, vf);
            }
            sut.push_raw(r, 1000);
            let sample = r.sample();
            let o: [_; 3] = std::array::from_fn(|a| {
                est[a].update(AxisInput::from_sample(&sample, rlg_types::Axis::ALL[a]))
            });
            for (a, o) in o.iter().enumerate() {
                sut.push(axis_msg(a, &r, o));
            }
            let out = sut.pop(1000).expect("complete");
            assert!(!out.rate_flags().contains(RateFlags::STAND_IN));
            for (a, o) in o.iter().enumerate() {
                assert_eq!(
                    out.dtheta_rad[a].to_bits(),
                    o.dtheta_rad.to_bits(),
                    "{k} {a}"
                );
            }
            valid += u32::from(out.valid == 0b111);
        }
        assert!(valid > 1000, "converged: {valid} valid samples");
    }

    #[test]
    fn a_late_axis_is_stood_in_for_after_the_deadline_and_handed_back_when_valid() {
        let c = cfgs();
        let mut sut = Fusion::new(&c, 16, None);
        sut.push_raw(raw(1), 1000);
        sut.push(m(0, 1));
        sut.push(m(1, 1));
        // 2 kHz: min(100 ms, 200 periods) = 100 ms
        assert!(sut.pop(1000 + LATE_MS * 1_000_000 - 1).is_none());
        let r = sut
            .pop(1000 + LATE_MS * 1_000_000)
            .expect("deadline passed");
        assert_eq!(r.valid, 0b011);
        assert!(r.rate_flags().contains(RateFlags::STAND_IN));
        assert_eq!(sut.source(2), AxisSource::StandIn);
        // nominal parameters, no phase lag: rlg - K (vf - 0)
        let k = c[2].k_nominal;
        let want = (100.0 - k * 50.0) * c[2].rlg_pulse_rad;
        assert!((r.dtheta_rad[2] - want).abs() < 1e-15, "{r:?}");
        // the worker comes back warming: still stood in
        sut.push_raw(raw(2), 1000);
        sut.push(m(0, 2));
        sut.push(m(1, 2));
        sut.push(AxisMsg {
            valid: 0,
            restarted: 1,
            ..m(2, 2)
        });
        let r = sut.pop(1000).expect("all there");
        assert_eq!(r.valid, 0b011);
        assert!(r.rate_flags().contains(RateFlags::STAND_IN));
        assert!(r.rate_flags().contains(RateFlags::RESTARTED));
        // valid once: still stood in (the worker's switch to converged);
        // valid twice in a row: handed back
        for seq in [3, 4] {
            sut.push_raw(raw(seq), 1000);
            for a in 0..3 {
                sut.push(m(a, seq));
            }
        }
        let r = sut.pop(1000).expect("all there");
        assert_eq!(r.valid, 0b011);
        assert_eq!(sut.source(2), AxisSource::StandIn);
        let r = sut.pop(1000).expect("all there");
        assert_eq!((r.valid, r.flags), (0b111, 0));
        assert_eq!(r.dtheta_rad[2], 3.0 * c[2].rlg_pulse_rad);
        assert_eq!(sut.source(2), AxisSource::Worker);
    }

    #[test]
    fn a_pause_of_fusion_is_not_taken_for_late_workers() {
        const MS: u64 = 1_000_000;
        let mut sut = Fusion::new(&cfgs(), 16, None);
        let mut clock = RunClock::new(0, sut.late_ns() / 2);
        // sample 1 arrives; fusion passes every 10 ms, then stops for 1 s
        sut.push_raw(raw(1), clock.now(0));
        for a in 0..2 {
            sut.push(m(a, 1));
        }
        for t in [10, 20, 30] {
            assert!(sut.pop(clock.now(t * MS)).is_none(), "{t} ms");
        }
        // 1 s later: 30 + 50 ms of running time, within the deadline; the
        // worker's output arrives at the next pass
        assert!(sut.pop(clock.now(1030 * MS)).is_none(), "after the pause");
        sut.push(m(2, 1));
        let r = sut.pop(clock.now(1031 * MS)).expect("complete");
        assert_eq!((r.valid, r.flags), (0b111, 0));
        // a dead worker is stood in for whatever the cadence: with a pass
        // only every 1 s, after ceil(100 / 50) = 2 passes
        sut.push_raw(raw(2), clock.now(2031 * MS));
        for a in 0..2 {
            sut.push(m(a, 2));
        }
        assert!(sut.pop(clock.now(3031 * MS)).is_none());
        let r = sut.pop(clock.now(4031 * MS)).expect("deadline passed");
        assert_eq!(r.valid, 0b011);
        assert!(r.rate_flags().contains(RateFlags::STAND_IN));
        // and on the wall clock while fusion passes often
        let mut wall = RunClock::new(0, sut.late_ns() / 2);
        assert_eq!(wall.now(40 * MS), 40 * MS);
        assert_eq!(wall.now(80 * MS), 80 * MS);
        assert_eq!(wall.now(70 * MS), 80 * MS, "a time before the last pass");
    }

    #[test]
    fn a_sample_a_worker_skipped_is_stood_in_for_at_once() {
        let mut sut = Fusion::new(&cfgs(), 16, None);
        sut.push_raw(raw(7), 1000);
        sut.push_raw(raw(8), 1000);
        for a in 0..2 {
            sut.push(m(a, 7));
        }
        sut.push(m(2, 8)); // a restarted worker began after 7
        let r = sut.pop(1000).expect("no wait");
        assert_eq!((r.seq, r.valid), (7, 0b011));
        assert!(r.rate_flags().contains(RateFlags::STAND_IN));
    }

    #[test]
    fn raw_samples_fusion_never_saw_are_flagged_and_counted() {
        let mut sut = Fusion::new(&cfgs(), 16, None);
        for seq in [1, 2, 6] {
            sut.push_raw(raw(seq), 1000);
            for a in 0..3 {
                sut.push(m(a, seq));
            }
        }
        assert_eq!(sut.pop(1000).expect("1").flags, 0);
        assert_eq!(sut.pop(1000).expect("2").flags, 0);
        let r = sut.pop(1000).expect("6");
        assert!(
            r.rate_flags().contains(RateFlags::GAP),
            "3, 4, 5 never arrived"
        );
        assert_eq!(sut.raw_dropped(), 3);
    }

    #[test]
    fn a_resumed_fusion_continues_after_its_predecessor() {
        // the predecessor's last REPUBLISH samples again, flagged, then on
        let last = 300;
        let first = last - rlg_ipc::REPUBLISH + 1;
        for from in [40, 250] {
            let mut sut = Fusion::new(&cfgs(), 512, None);
            sut.resume_after(last);
            for seq in from..last + 3 {
                sut.push_raw(raw(seq), 1000);
                for a in 0..3 {
                    sut.push(m(a, seq));
                }
            }
            for seq in from.max(first)..=last {
                let r = sut.pop(1000).expect("a repeat");
                assert_eq!(
                    (r.seq, r.rate_flags()),
                    (seq, RateFlags::REPEAT),
                    "from {from}"
                );
            }
            let r = sut.pop(1000).expect("the next");
            assert_eq!((r.seq, r.flags), (last + 1, 0));
            assert_eq!(sut.pop(1000).expect("and on").seq, last + 2);
            assert!(sut.pop(1000).is_none());
        }
        // history that does not reach back: flagged
        let mut sut = Fusion::new(&cfgs(), 16, None);
        sut.resume_after(5);
        sut.push_raw(raw(9), 1000);
        for a in 0..3 {
            sut.push(m(a, 9));
        }
        let r = sut.pop(1000).expect("9");
        assert!(r.rate_flags().contains(RateFlags::GAP));
    }

    #[test]
    fn the_pacer_lets_a_burst_through_then_three_times_the_sample_rate() {
        let mut p = Pacer::new(2000.0, 0);
        let mut sent = 0;
        while p.ready(0) {
            p.spend();
            sent += 1;
        }
        assert_eq!(sent, Pacer::BURST as u32);
        // 5 ms later: 30 more (6 kHz); after a pause, never more than a burst
        for (now, n) in [(5_000_000, 30), (1_000_000_000, Pacer::BURST as u32)] {
            let mut sent = 0;
            while p.ready(now) {
                p.spend();
                sent += 1;
            }
            assert_eq!(sent, n);
        }
        // one sample a period never waits
        let mut p = Pacer::new(2000.0, 0);
        for k in 1..10_000u64 {
            assert!(p.ready(k * 500_000));
            p.spend();
        }
    }

    #[test]
    fn health_reports_rate_latency_axes_and_source() {
        let fusion = Fusion::new(&cfgs(), 16, None);
        let mut sut = HealthState::new(0);
        let mut a = m(1, 7);
        a.k_gain = 0.86;
        sut.axis(&a);
        for k in 0..10u64 {
            let r = StrippedRate {
                seq: k,
                t_ns: k * 1_000_000,
                flags: if k == 3 { RateFlags::GAP.bits() } else { 0 },
                ..Default::default()
            };
            sut.published(&r, k * 1_000_000 + (k + 1) * 1_000); // latency 1..10 us
        }
        let mut src = SourceHealth::default();
        src.stats.lost_frames = 4;
        let h = sut.take(100_000_000, &fusion, &src);
        assert_eq!((h.seq, h.published, h.gap_samples), (9, 10, 1));
        assert!((h.rate_hz - 100.0).abs() < 1e-9);
        // median, p99 and max of 1..10 us, each within the histogram's 1 %
        for (got, want) in h.latency_us.iter().zip([5.0, 10.0, 10.0]) {
            assert!((got - want).abs() <= 0.01 * want, "{:?}", h.latency_us);
        }
        assert_eq!(h.axes[1].k_gain, 0.86);
        assert!(h.axes[1].integrity_pulses.is_nan(), "no reference yet");
        assert_eq!(h.source.stats.lost_frames, 4);
        let h2 = sut.take(200_000_000, &fusion, &src);
        assert_eq!(h2.rate_hz, 0.0);
        assert!(h2.latency_us[0].is_nan());
    }
}
