//! The zero-lag smoother: one type for every `2 e1 - e2` of the crate.

use std::ops::{Add, Mul, Sub};

use num_complex::Complex64;

/// What [`ZeroLag`] smooths: reals (the bias) and complex numbers (the
/// gain). The operations are the componentwise ones, so a complex lane
/// rounds exactly as two real ones.
pub(crate) trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f64, Output = Self>
{
}

impl Lane for f64 {}
impl Lane for Complex64 {}

/// Zero-lag double exponential smoothing (Brown's DEMA):
///
/// ```text
/// e1 <- e1 + a (x - e1),   e2 <- e2 + a (e1 - e2),   y = 2 e1 - e2
/// ```
///
/// Unit DC gain and zero group delay at DC: a ramp `x_k = c + s k` passes
/// without lag once settled (`e1 - e2 -> s (1 - a) / a`, so `y -> x`), while
/// noise near the dither frequency is attenuated like a second-order
/// low-pass. Its slope estimate is `(e1 - e2) / tau` for `a = 1 / tau`.
///
/// The first stage may also be an average formed elsewhere
/// ([`ZeroLag::step_outer`]: the gain's `G1 = P / Q`, whose weights are the
/// V/F amplitudes), the second stage and the output being the same.
///
/// Invariant: the update is exactly the two assignments above, in that
/// order (the bias that enters `Theta` is replayed through the same
/// operations at convergence, so live and replayed values agree bit for
/// bit).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct ZeroLag<T = f64> {
    /// First stage, `EMA(x)`.
    pub e1: T,
    /// Second stage, `EMA(e1)`.
    pub e2: T,
}

impl<T: Lane> ZeroLag<T> {
    /// Both stages at `x` (settled on a constant).
    #[inline]
    pub fn at(x: T) -> Self {
        Self { e1: x, e2: x }
    }

    /// One step with gain `a`; returns the smoothed value `2 e1 - e2`.
    #[inline]
    pub fn step(&mut self, x: T, a: f64) -> T {
        self.e1 = self.e1 + (x - self.e1) * a;
        self.step_outer(self.e1, a)
    }

    /// One step of the second stage on a first stage `e1` formed elsewhere;
    /// returns `2 e1 - e2`.
    #[inline]
    pub fn step_outer(&mut self, e1: T, a: f64) -> T {
        self.e1 = e1;
        self.e2 = self.e2 + (self.e1 - self.e2) * a;
        self.value()
    }

    /// The smoothed value `2 e1 - e2`.
    #[inline]
    pub fn value(&self) -> T {
        self.e1 * 2.0 - self.e2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_passes_without_lag() {
        let a = 0.05;
        let mut z = ZeroLag::at(3.0);
        let (mut y, mut e1) = (0.0, 3.0);
        let x = |k: usize| 3.0 + 0.25 * k as f64;
        for k in 0..2000 {
            e1 += (x(k) - e1) * a;
            y = z.step_outer(e1, a);
        }
        assert!((y - x(1999)).abs() < 1e-9, "{y} against {}", x(1999));
        assert!(((z.e1 - z.e2) * a - 0.25 * (1.0 - a)).abs() < 1e-9);
    }
}
