//! The simulator iterator and its per-sample truth.

use rand::Rng;
use rand_pcg::Pcg64;
use rlg_wire::{sample_flags, RawSample};

use crate::axis::AxisModel;
use crate::config::SimConfig;
use crate::rng::{rng, Stream};
use crate::SimError;

/// Ground truth of one emitted sample (all angles in rad, cumulative from t = 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Sample index, as in the [`RawSample`].
    pub seq: u64,
    /// Latch time `t_k = (seq + 1) / rate_hz`, s.
    pub t_s: f64,
    /// Case angle `theta_c(t_k) - theta_c(0)` per axis, rad: what the stripped
    /// output summed from the start should reproduce.
    pub case_angle_rad: [f64; 3],
    /// Dither angle (block vs case) `theta_d(t_k)` per axis, rad.
    pub dither_angle_rad: [f64; 3],
    /// Amplitude `A_m` of the dither cycle running at `t_k`, rad (0 once stopped).
    pub dither_amplitude_rad: [f64; 3],
    /// True K per axis: RLG counts per V/F count of dither, `w_vf / (g(t_k) w_rlg)`.
    pub k: [f64; 3],
    /// True V/F bias of this interval in V/F counts, `(O(t_k) - O(t_{k-1})) / w_vf`.
    pub vf_bias_counts: [f64; 3],
    /// True dither frequency `f(t_k)`, Hz (0 once the dither has stopped).
    pub dither_hz: [f64; 3],
    /// True V/F phase lag `2 pi f tau`, rad (0 once the dither has stopped).
    pub phase_lag_rad: [f64; 3],
}

/// Deterministic three-axis simulator: an iterator over
/// `(`[`RawSample`]`, `[`Truth`]`)`, one item per emitted sample.
///
/// Samples have `span = 1`; after dropped rows (see
/// [`crate::StreamFaults`]) the next sample has `missing > 0` and the
/// [`sample_flags::GAP`] flag, and its increments cover only its own interval.
#[derive(Debug, Clone)]
pub struct Simulator {
    rate_hz: f64,
    n: u64,
    k: u64,
    axes: [AxisModel; 3],
    drop_rng: Pcg64,
    drop_start_p: f64,
    drop_burst_max: u32,
    drop_left: u32,
    prev_dropped: bool,
    missing: u32,
    cfg: SimConfig,
}

impl Simulator {
    /// Validates `cfg` and prepares the run.
    pub fn new(cfg: &SimConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let axes = [0, 1, 2]
            .map(|i| AxisModel::new(&cfg.axes[i], &cfg.motion, i, cfg.seed, cfg.drift_horizon()));
        let p = cfg.faults.drop_fraction;
        let mean_burst = 0.5 * (1.0 + cfg.faults.drop_burst_max as f64);
        // A burst starts with probability q at each kept row: the dropped
        // fraction is q*L/(1 + q*L) with L the mean burst length.
        let q = if p > 0.0 {
            (p / (mean_burst * (1.0 - p))).min(1.0)
        } else {
            0.0
        };
        Ok(Self {
            rate_hz: cfg.rate_hz,
            n: cfg.sample_count(),
            k: 0,
            axes,
            drop_rng: rng(cfg.seed, Stream::Drops, 0),
            drop_start_p: q,
            drop_burst_max: cfg.faults.drop_burst_max,
            drop_left: 0,
            prev_dropped: false,
            missing: 0,
            cfg: cfg.clone(),
        })
    }

    /// Number of sample periods of the run (`seq` runs over `0..len()`).
    /// With dropped rows the iterator yields fewer items.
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

    fn dropped(&mut self) -> bool {
        if self.k == 0 || self.drop_start_p == 0.0 {
            return false;
        }
        if self.drop_left > 0 {
            self.drop_left -= 1;
            self.prev_dropped = true;
            return true;
        }
        if std::mem::take(&mut self.prev_dropped) {
            // A burst is followed by at least one kept row.
            return false;
        }
        if self.drop_rng.random::<f64>() < self.drop_start_p {
            let len = self.drop_rng.random_range(1..=self.drop_burst_max);
            self.drop_left = len - 1;
            self.prev_dropped = true;
            return true;
        }
        false
    }
}

impl Iterator for Simulator {
    type Item = (RawSample, Truth);

    fn next(&mut self) -> Option<Self::Item> {
        while self.k < self.n {
            let seq = self.k;
            let t = (seq + 1) as f64 / self.rate_hz;
            let steps = [
                self.axes[0].step(t),
                self.axes[1].step(t),
                self.axes[2].step(t),
            ];
            let drop = self.dropped();
            self.k += 1;
            if drop {
                self.missing = self.missing.saturating_add(1);
                continue;
            }
            let missing = std::mem::take(&mut self.missing);
            let sample = RawSample {
                seq,
                t_s: t,
                span: 1,
                missing,
                rlg: steps.map(|s| s.d_rlg),
                vf: steps.map(|s| s.d_vf),
                flags: if missing > 0 { sample_flags::GAP } else { 0 },
            };
            let truth = Truth {
                seq,
                t_s: t,
                case_angle_rad: steps.map(|s| s.case_angle),
                dither_angle_rad: steps.map(|s| s.dither_angle),
                dither_amplitude_rad: steps.map(|s| s.dither_amplitude),
                k: steps.map(|s| s.k),
                vf_bias_counts: steps.map(|s| s.bias_counts),
                dither_hz: steps.map(|s| s.dither_hz),
                phase_lag_rad: steps.map(|s| s.phase_lag_rad),
            };
            return Some((sample, truth));
        }
        None
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = usize::try_from(self.n - self.k).unwrap_or(usize::MAX);
        if self.drop_start_p > 0.0 {
            (left.min(1), Some(left))
        } else {
            (left, Some(left))
        }
    }
}

impl std::iter::FusedIterator for Simulator {}
