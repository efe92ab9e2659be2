//! Seed derivation and the piecewise-linear random walk.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

/// SplitMix64 finaliser: a bijective 64-bit mixer.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Purpose tags of the independent random streams.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    /// Initial phases, micro-motion and vibration parameters of an axis.
    Init = 1,
    /// Dither frequency random walk of an axis.
    Freq = 2,
    /// V/F offset random walk of an axis.
    Offset = 3,
    /// Per-cycle dither amplitudes of an axis (counter-based, see [`unit_hash`]).
    Amplitude = 4,
    /// Dropped rows of the stream.
    Drops = 5,
    /// Parameter draws of the `random` scenario.
    Scenario = 6,
    /// Cycle-phase noise walk of an axis.
    PhaseNoise = 7,
    /// White V/F pickoff noise of an axis.
    VfWhite = 8,
    /// Flicker V/F pickoff noise of an axis.
    VfFlicker = 9,
    /// Latch jitter (common to all axes).
    Jitter = 10,
    /// Lost CAN frames.
    FrameLoss = 11,
    /// Random bit flips.
    BitFlips = 12,
}

/// Independent 64-bit key for (seed, stream, axis).
pub(crate) fn sub_seed(seed: u64, stream: Stream, axis: usize) -> u64 {
    mix64(mix64(seed ^ mix64(stream as u64)) ^ mix64(0x100 + axis as u64))
}

/// A PCG64 generator for (seed, stream, axis): every random process has its
/// own stream so that switching one on or off leaves the others unchanged.
pub(crate) fn rng(seed: u64, stream: Stream, axis: usize) -> Pcg64 {
    Pcg64::seed_from_u64(sub_seed(seed, stream, axis))
}

/// Counter-based uniform number in [0, 1) for index `m` under `key`: the
/// amplitude of dither cycle `m` does not depend on the sample rate or on
/// which cycles happened to be sampled.
pub(crate) fn unit_hash(key: u64, m: i64) -> f64 {
    let h = mix64(key ^ mix64(m as u64));
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Piecewise-linear random walk `w(t)` with knots `w_j = w(j*step)`, `w_0 = 0`,
/// `w_{j+1} = reflect(w_j + clamp(sigma_step * N(0,1), +-max_step), +-bound)`,
/// and its exact integral `W(t) = integral_0^t w`. For `t < 0`, `w = 0`.
///
/// It is evaluated lazily for non-decreasing times; the segment before the
/// current one is kept so a slightly earlier time (a delay shorter than
/// `step`) can still be evaluated.
#[derive(Debug, Clone)]
pub(crate) struct PwlWalk {
    step: f64,
    sigma_step: f64,
    max_step: f64,
    bound: f64,
    rng: Pcg64,
    /// Current segment index `j`: `[j*step, (j+1)*step)`.
    seg: u64,
    /// Knots `w_{j-1}, w_j, w_{j+1}`.
    v: [f64; 3],
    /// Integrals `W((j-1)*step), W(j*step)`.
    integ: [f64; 2],
    /// `(j+1)*step`.
    next_knot_t: f64,
}

impl PwlWalk {
    /// `sigma_step` is the knot-to-knot standard deviation.
    pub(crate) fn new(step: f64, sigma_step: f64, max_step: f64, bound: f64, rng: Pcg64) -> Self {
        let mut w = Self {
            step,
            sigma_step,
            max_step,
            bound,
            rng,
            seg: 0,
            v: [0.0; 3],
            integ: [0.0; 2],
            next_knot_t: step,
        };
        w.v[2] = w.draw(0.0);
        w
    }

    fn draw(&mut self, prev: f64) -> f64 {
        if self.sigma_step == 0.0 {
            return prev;
        }
        let n: f64 = StandardNormal.sample(&mut self.rng);
        let d = (self.sigma_step * n).clamp(-self.max_step, self.max_step);
        let mut x = prev + d;
        let b = self.bound;
        if x > b {
            x = 2.0 * b - x;
        } else if x < -b {
            x = -2.0 * b - x;
        }
        x.clamp(-b, b)
    }

    /// Moves the current segment forward so that it contains `t`.
    pub(crate) fn advance_to(&mut self, t: f64) {
        while t >= self.next_knot_t {
            let w_new = self.draw(self.v[2]);
            self.integ[0] = self.integ[1];
            self.integ[1] += 0.5 * (self.v[1] + self.v[2]) * self.step;
            self.v = [self.v[1], self.v[2], w_new];
            self.seg += 1;
            self.next_knot_t = (self.seg + 1) as f64 * self.step;
        }
    }

    /// `(w(s), W(s))` for `s` in the previous or current segment (or `s < 0`).
    pub(crate) fn eval(&self, s: f64) -> (f64, f64) {
        if s < 0.0 {
            return (0.0, 0.0);
        }
        let start = self.seg as f64 * self.step;
        let (a, b, i0, x) = if s >= start || self.seg == 0 {
            (self.v[1], self.v[2], self.integ[1], (s - start).max(0.0))
        } else {
            let prev_start = start - self.step;
            debug_assert!(s >= prev_start - 1e-9, "walk evaluated too far back");
            (
                self.v[0],
                self.v[1],
                self.integ[0],
                (s - prev_start).max(0.0),
            )
        };
        let slope = (b - a) / self.step;
        (a + slope * x, i0 + a * x + 0.5 * slope * x * x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walk_integral_matches_trapezoids_and_respects_bounds() {
        let mut w = PwlWalk::new(1.0, 0.05, 0.02, 0.1, rng(7, Stream::Freq, 0));
        let mut prev = (0.0, 0.0);
        let dt = 0.01;
        let mut integ = 0.0;
        for k in 1..=100_000 {
            let t = k as f64 * dt;
            w.advance_to(t);
            let cur = w.eval(t);
            assert!(cur.0.abs() <= 0.1 + 1e-12);
            assert!((cur.0 - prev.0).abs() <= 0.02 * dt + 1e-12, "slope bound");
            integ += 0.5 * (cur.0 + prev.0) * dt;
            prev = cur;
        }
        // Linear pieces: trapezoids with knots on the grid are exact.
        assert!((integ - prev.1).abs() < 1e-9, "{integ} vs {}", prev.1);
    }

    #[test]
    fn unit_hash_is_uniformish() {
        let n = 100_000;
        let mean: f64 = (0..n).map(|m| unit_hash(42, m)).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01);
        assert!((0..n).all(|m| (0.0..1.0).contains(&unit_hash(42, m))));
    }
}
