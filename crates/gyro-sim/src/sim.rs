//! The simulator iterator and its per-sample truth.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use rlg_types::{RawSample, SampleFlags};

use crate::axis::{AxisModel, AxisStep, Latch};
use crate::config::{FlipCounter, SimConfig};
use crate::rng::{rng, Stream};
use crate::SimError;

/// Ground truth of one emitted sample (all angles in rad, cumulative from t = 0).
///
/// Everything here is what is *knowable* about the sample: the oracle
/// `case = RLG - K (VF - b)` with these `K`, `b`, phase lag and frequency
/// is the best stripping any estimator can reach; pickoff noise, latch
/// jitter and counter faults are not in it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Sample index, as in the [`RawSample`].
    pub seq: u64,
    /// Nominal latch time `t_k = (seq + 1) / rate_hz`, s.
    pub t_s: f64,
    /// Case angle `theta_c(t_k + j_k) - theta_c(0)` per axis, rad, at the
    /// true RLG latch instant (`j_k` the latch jitter, 0 by default): what
    /// the stripped output summed from the start should reproduce.
    pub case_angle_rad: [f64; 3],
    /// Block-vs-case angle at the RLG latch per axis, rad: the dither
    /// `theta_d(t_k + j_k)` plus the other axes' coupled dither.
    pub dither_angle_rad: [f64; 3],
    /// True instantaneous amplitude `E(t) A(t)` of this axis' own dither
    /// at the RLG latch, rad: the per-cycle (or per-half-cycle) draw
    /// times the envelope (cold start, sag, ring-down); 0 once stopped.
    pub dither_amplitude_rad: [f64; 3],
    /// True K per axis: RLG counts per V/F count of dither,
    /// `w_vf / (g(t) w_rlg)`; with a V/F nonlinearity `c3` the gain at the
    /// fundamental for the mean square amplitude,
    /// `w_vf / (g (1 + 3/4 c3 E^2 (1 + amp_jitter^2 / 3)) w_rlg)` (`E` the
    /// envelope; see [`crate::AxisPhysics::vf_cubic`]). Noise does not
    /// enter it.
    pub k: [f64; 3],
    /// True V/F bias of this interval in V/F counts,
    /// `(O(t_v,k) - O(t_v,k-1)) / w_vf` at the V/F latches `t_v`, with the
    /// slow flicker components (time constants >= 1 s); summed over the
    /// span of a merged sample.
    pub vf_bias_counts: [f64; 3],
    /// True dither frequency `f(t)`, Hz, without the cycle-phase noise
    /// (0 once the dither has stopped).
    pub dither_hz: [f64; 3],
    /// True V/F phase lag against the RLG at the dither frequency,
    /// `2 pi f (tau - skew)`, rad: the pure delay and the latch skew
    /// (0 once the dither has stopped).
    pub phase_lag_rad: [f64; 3],
    /// Latch jitter `j_k` of this sample, s (common to all counters).
    pub latch_jitter_s: f64,
}

/// The columns of `truth.csv` (`rlg_wire::TRUTH_HEADER`) of a truth.
impl From<&Truth> for rlg_types::TruthRow {
    fn from(t: &Truth) -> Self {
        Self {
            seq: t.seq,
            t_s: t.t_s,
            theta_rad: t.case_angle_rad,
            k: t.k,
            bias_counts: t.vf_bias_counts,
            dither_hz: t.dither_hz,
            lag_rad: t.phase_lag_rad,
        }
    }
}

/// A corrupted counter value scheduled at period `seq`.
#[derive(Debug, Clone, Copy)]
struct FlipEvent {
    seq: u64,
    axis: usize,
    counter: FlipCounter,
    bit: u32,
    latched: bool,
}

/// Bursts of skipped periods (dropped rows or lost frames): a burst of
/// `U{min..=max}` starts with probability `p / (E[L] (1 - p))` at each
/// kept period (never at period 0, never right after a burst), so a
/// fraction `p` is skipped.
#[derive(Debug, Clone)]
struct Bursts {
    rng: Pcg64,
    start_p: f64,
    min: u32,
    max: u32,
    left: u32,
    prev: bool,
}

impl Bursts {
    fn new(p: f64, min: u32, max: u32, rng: Pcg64) -> Self {
        let mean = 0.5 * (min as f64 + max as f64);
        let start_p = if p > 0.0 {
            (p / (mean * (1.0 - p))).min(1.0)
        } else {
            0.0
        };
        Self {
            rng,
            start_p,
            min,
            max,
            left: 0,
            prev: false,
        }
    }

    fn active(&self) -> bool {
        self.start_p > 0.0
    }

    /// Is period `k` skipped?
    fn skip(&mut self, k: u64) -> bool {
        if k == 0 || self.start_p == 0.0 {
            return false;
        }
        if self.left > 0 {
            self.left -= 1;
            self.prev = true;
            return true;
        }
        if std::mem::take(&mut self.prev) {
            // A burst is followed by at least one kept period.
            return false;
        }
        if self.rng.random::<f64>() < self.start_p {
            let len = self.rng.random_range(self.min..=self.max);
            self.left = len - 1;
            self.prev = true;
            return true;
        }
        false
    }
}

/// `inc + delta` as a 16-bit counter decoder reads it: an increment that
/// fitted in 16 bits is wrapped back into them.
fn decode16(inc: i32, delta: i64) -> i32 {
    const R: std::ops::RangeInclusive<i64> = -32_768..=32_767;
    let mut v = i64::from(inc) + delta;
    if R.contains(&i64::from(inc)) && !R.contains(&v) {
        v -= 65_536 * v.signum();
    }
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// Deterministic three-axis simulator: an iterator over
/// `(`[`RawSample`]`, `[`Truth`]`)`, one item per emitted sample.
///
/// Samples have `span = 1`; after dropped rows (see
/// [`crate::StreamFaults`]) the next sample has `missing > 0` and the
/// [`SampleFlags::GAP`] flag, and its increments cover only its own
/// interval; after lost frames ([`crate::CounterFaults`]) the next sample
/// has `span > 1`, [`SampleFlags::SPAN`] and all the pulses.
#[derive(Debug, Clone)]
pub struct Simulator {
    rate_hz: f64,
    n: u64,
    k: u64,
    axes: [AxisModel; 3],
    drops: Bursts,
    missing: u32,
    jitter: Option<(f64, Pcg64)>,
    adv_lead: f64,
    coupled: bool,
    losses: Bursts,
    pending: Option<(RawSample, [f64; 3])>,
    flips: Vec<FlipEvent>,
    flip_next: usize,
    random_flips: Option<(f64, bool, Pcg64)>,
    flip_return: [[i64; 2]; 3],
    cfg: SimConfig,
}

impl Simulator {
    /// Validates `cfg` and prepares the run.
    pub fn new(cfg: &SimConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let mut axes = [0, 1, 2].map(|i| AxisModel::new(cfg, i));
        let coupled = axes.iter().any(AxisModel::is_coupled);
        let refs = [0, 1, 2].map(|i| axes[i].reference_latch());
        let (cr, cv) = coupling(&axes, &refs, coupled);
        for i in 0..3 {
            axes[i].init_references(&refs[i], cr[i], cv[i]);
        }
        let f = &cfg.faults;
        let cf = &cfg.counter_faults;
        let mut flips: Vec<FlipEvent> = cf
            .bit_flips
            .iter()
            .map(|b| FlipEvent {
                seq: ((b.at_s * cfg.rate_hz).ceil() - 1.0).max(0.0) as u64,
                axis: b.axis,
                counter: b.counter,
                bit: b.bit,
                latched: b.latched,
            })
            .collect();
        flips.sort_by_key(|e| e.seq);
        Ok(Self {
            rate_hz: cfg.rate_hz,
            n: cfg.sample_count(),
            k: 0,
            axes,
            drops: Bursts::new(
                f.drop_fraction,
                1,
                f.drop_burst_max,
                rng(cfg.seed, Stream::Drops, 0),
            ),
            missing: 0,
            jitter: (cfg.latch_jitter_s > 0.0)
                .then(|| (cfg.latch_jitter_s, rng(cfg.seed, Stream::Jitter, 0))),
            adv_lead: cfg
                .axes
                .iter()
                .fold(0.0f64, |m, a| m.max(a.vf_latch_skew_s)),
            coupled,
            losses: Bursts::new(
                cf.frame_loss_fraction,
                cf.frame_loss_run_min,
                cf.frame_loss_run_max,
                rng(cfg.seed, Stream::FrameLoss, 0),
            ),
            pending: None,
            flips,
            flip_next: 0,
            random_flips: (cf.random_bit_flips_per_s > 0.0).then(|| {
                (
                    cf.random_bit_flips_per_s / cfg.rate_hz,
                    cf.random_bit_flips_latched,
                    rng(cfg.seed, Stream::BitFlips, 0),
                )
            }),
            flip_return: [[0; 2]; 3],
            cfg: cfg.clone(),
        })
    }

    /// Number of sample periods of the run (`seq` runs over `0..len()`).
    /// With dropped rows or lost frames the iterator yields fewer items.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// True if the run has no sample period at all (never, for a validated
    /// configuration).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The configuration this simulator runs.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Sample period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// A random flip at this period, if one is drawn.
    fn random_flip(&mut self, seq: u64) -> Option<FlipEvent> {
        let (p, latched, r) = self.random_flips.as_mut()?;
        if r.random::<f64>() >= *p {
            return None;
        }
        let axis = r.random_range(0..3usize);
        let counter = if r.random::<bool>() {
            FlipCounter::Rlg
        } else {
            FlipCounter::Vf
        };
        let bit = r.random_range(0..if *latched { 16u32 } else { 32 });
        Some(FlipEvent {
            seq,
            axis,
            counter,
            bit,
            latched: *latched,
        })
    }

    /// Applies the returns of last sample's latched flips and this
    /// sample's flips to the emitted sample `s` (its last period's steps).
    fn apply_flips(&mut self, s: &mut RawSample, steps: &[AxisStep; 3], random: Option<FlipEvent>) {
        for a in 0..3 {
            for c in 0..2 {
                let d = std::mem::take(&mut self.flip_return[a][c]);
                if d != 0 {
                    let inc = if c == 0 { &mut s.rlg[a] } else { &mut s.vf[a] };
                    *inc = decode16(*inc, -d);
                }
            }
        }
        while self
            .flips
            .get(self.flip_next)
            .is_some_and(|f| f.seq < s.seq)
        {
            // scheduled in a lost frame or dropped row: never arrives
            self.flip_next += 1;
        }
        while let Some(f) = self.flips.get(self.flip_next).copied() {
            if f.seq != s.seq {
                break;
            }
            self.flip_next += 1;
            self.flip(s, steps, &f);
        }
        if let Some(f) = random {
            self.flip(s, steps, &f);
        }
    }

    fn flip(&mut self, s: &mut RawSample, steps: &[AxisStep; 3], f: &FlipEvent) {
        let st = &steps[f.axis];
        let (c, inc, counter) = match f.counter {
            FlipCounter::Rlg => (0, &mut s.rlg[f.axis], st.c_rlg),
            FlipCounter::Vf => (1, &mut s.vf[f.axis], st.c_vf),
        };
        if f.latched {
            let bit_set = (counter.rem_euclid(65_536) >> f.bit) & 1 == 1;
            let delta: i64 = if bit_set { -(1 << f.bit) } else { 1 << f.bit };
            *inc = decode16(*inc, delta);
            self.flip_return[f.axis][c] += delta;
        } else {
            *inc ^= 1i32 << f.bit;
        }
    }
}

/// The other axes' dither contributions `sum_j c_ij theta_d,j` at each
/// axis' RLG latch and at the instant its V/F sees.
fn coupling(axes: &[AxisModel; 3], l: &[Latch; 3], coupled: bool) -> ([f64; 3], [f64; 3]) {
    let mut cr = [0.0; 3];
    let mut cv = [0.0; 3];
    if coupled {
        for i in 0..3 {
            let c = axes[i].coupling();
            for j in 0..3 {
                if c[j] != 0.0 {
                    cr[i] += c[j] * l[j].own_r.0;
                    cv[i] += c[j] * axes[j].dither(l[i].src).0;
                }
            }
        }
    }
    (cr, cv)
}

impl Iterator for Simulator {
    type Item = (RawSample, Truth);

    fn next(&mut self) -> Option<Self::Item> {
        while self.k < self.n {
            let seq = self.k;
            let t = (seq + 1) as f64 / self.rate_hz;
            let j = match &mut self.jitter {
                Some((sigma, r)) => {
                    let n: f64 = StandardNormal.sample(r);
                    (*sigma * n).clamp(-4.0 * *sigma, 4.0 * *sigma)
                }
                None => 0.0,
            };
            let t_r = if self.jitter.is_some() { t + j } else { t };
            let t_adv = t_r + self.adv_lead;
            let lat = [
                self.axes[0].prepare(t_r, t_adv),
                self.axes[1].prepare(t_r, t_adv),
                self.axes[2].prepare(t_r, t_adv),
            ];
            let (cr, cv) = coupling(&self.axes, &lat, self.coupled);
            let steps = [
                self.axes[0].finish(&lat[0], cr[0], cv[0]),
                self.axes[1].finish(&lat[1], cr[1], cv[1]),
                self.axes[2].finish(&lat[2], cr[2], cv[2]),
            ];
            let lost = self.losses.skip(seq);
            let drop = self.drops.skip(seq);
            let random = self.random_flip(seq);
            self.k += 1;
            let sample = RawSample {
                seq,
                t_s: t,
                span: 1,
                missing: 0,
                rlg: steps.map(|s| s.d_rlg),
                vf: steps.map(|s| s.d_vf),
                flags: SampleFlags::empty(),
            };
            let bias = steps.map(|s| s.bias_counts);
            if lost {
                match &mut self.pending {
                    Some((p, b)) => {
                        p.latch(&sample);
                        for a in 0..3 {
                            b[a] += bias[a];
                        }
                    }
                    None => self.pending = Some((sample, bias)),
                }
                continue;
            }
            if drop {
                self.missing = self.missing.saturating_add(1);
                continue;
            }
            let missing = std::mem::take(&mut self.missing);
            let (mut sample, bias) = match self.pending.take() {
                Some((mut p, mut b)) => {
                    p.latch(&sample);
                    for a in 0..3 {
                        b[a] += bias[a];
                    }
                    (p, b)
                }
                None => (sample, bias),
            };
            if missing > 0 {
                sample.missing = missing;
                sample.flags |= SampleFlags::GAP;
            }
            self.apply_flips(&mut sample, &steps, random);
            let truth = Truth {
                seq,
                t_s: t,
                case_angle_rad: steps.map(|s| s.case_angle),
                dither_angle_rad: steps.map(|s| s.dither_angle),
                dither_amplitude_rad: steps.map(|s| s.dither_amplitude),
                k: steps.map(|s| s.k),
                vf_bias_counts: bias,
                dither_hz: steps.map(|s| s.dither_hz),
                phase_lag_rad: steps.map(|s| s.phase_lag_rad),
                latch_jitter_s: j,
            };
            return Some((sample, truth));
        }
        None
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = usize::try_from(self.n - self.k).unwrap_or(usize::MAX);
        if self.drops.active() || self.losses.active() {
            (left.min(1), Some(left))
        } else {
            (left, Some(left))
        }
    }
}

impl std::iter::FusedIterator for Simulator {}
