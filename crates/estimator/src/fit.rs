//! [`Fit`]: the sliding fit with or without the ramp column behind one type.

use crate::config::WindowKind;
use crate::lse::{Row, SlidingFit, Solution, SolveError};

/// A solved window, padded to four columns (`x[c][3] = 0` without ramp):
/// the ramp fit's own solution type, so that it is returned without a
/// conversion.
pub type Fitted = Solution<4>;

impl Fitted {
    /// Complex amplitude `c = x1 - j x2` of channel `c` (signal `Re(c e^{jp})`).
    #[inline]
    pub fn phasor(&self, c: usize) -> (f64, f64) {
        (self.x[c][0], -self.x[c][1])
    }

    /// Bias of channel `c` summed over `m` periods whose ramp values sum to
    /// `tau_sum` (window units): `m x3 + tau_sum x4`.
    #[inline]
    pub fn bias_sum(&self, c: usize, m: f64, tau_sum: f64) -> f64 {
        m * self.x[c][2] + tau_sum * self.x[c][3]
    }
}

/// The fit, three columns (paper) or four (ramp).
#[derive(Debug, Clone)]
pub enum Fit {
    /// `[cos, sin, 1]`.
    Plain(SlidingFit<3>),
    /// `[cos, sin, 1, tau]`.
    Ramp(SlidingFit<4>),
}

/// A row in four-column form (the ramp fit's own row type, so that it is
/// pushed without a conversion); the plain fit drops `h[3]`.
pub type Row4 = Row<4>;

/// The plain fit's row: the four-column row without its ramp.
#[inline(always)]
fn plain(r: Row4) -> Row<3> {
    Row {
        h: [r.h[0], r.h[1], r.h[2]],
        end: r.end,
        z: r.z,
    }
}

impl Fit {
    /// A fit of `n` rows, with or without the ramp column.
    pub fn new(kind: WindowKind, n: usize, ramp: bool) -> Self {
        if ramp {
            Fit::Ramp(SlidingFit::new(kind, n))
        } else {
            Fit::Plain(SlidingFit::new(kind, n))
        }
    }

    /// Adds a row (see [`SlidingFit::push`]).
    #[inline]
    pub fn push(&mut self, r: Row4) {
        match self {
            Fit::Plain(f) => f.push(plain(r)),
            Fit::Ramp(f) => f.push(r),
        }
    }

    /// Adds a row, its sums deferred to the next solve or push (see
    /// [`SlidingFit::push_deferred`]).
    #[inline]
    pub fn push_deferred(&mut self, r: Row4) {
        match self {
            Fit::Plain(f) => f.push_deferred(plain(r)),
            Fit::Ramp(f) => f.push_deferred(r),
        }
    }

    /// Solves the window.
    #[inline]
    pub fn solve(&mut self) -> Result<Fitted, SolveError> {
        match self {
            Fit::Plain(f) => f.solve().map(|s| Fitted {
                x: [
                    [s.x[0][0], s.x[0][1], s.x[0][2], 0.0],
                    [s.x[1][0], s.x[1][1], s.x[1][2], 0.0],
                ],
                rss: s.rss,
                rows: s.rows,
            }),
            Fit::Ramp(f) => f.solve(),
        }
    }

    /// True once the window holds `n` rows.
    #[inline]
    pub fn is_full(&self) -> bool {
        match self {
            Fit::Plain(f) => f.is_full(),
            Fit::Ramp(f) => f.is_full(),
        }
    }

    /// Rows in the window.
    #[inline]
    pub fn len(&self) -> usize {
        match self {
            Fit::Plain(f) => f.len(),
            Fit::Ramp(f) => f.len(),
        }
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Window length in rows.
    pub fn n(&self) -> usize {
        match self {
            Fit::Plain(f) => f.n(),
            Fit::Ramp(f) => f.n(),
        }
    }

    /// Empties the window, ramp origin at period `now`.
    pub fn reset(&mut self, now: u64) {
        match self {
            Fit::Plain(f) => f.reset(now),
            Fit::Ramp(f) => f.reset(now),
        }
    }

    /// Becomes a copy of `other` (same shape) with window kind `kind`,
    /// without allocating.
    pub fn copy_from(&mut self, other: &Fit, kind: WindowKind) {
        match (self, other) {
            (Fit::Plain(a), Fit::Plain(b)) => a.copy_from(b, kind),
            (Fit::Ramp(a), Fit::Ramp(b)) => a.copy_from(b, kind),
            _ => debug_assert!(false, "fits of different shape"),
        }
    }

    /// Ramp sum and span of the oldest row, relative to now.
    #[inline]
    pub fn oldest_tau_m(&self) -> Option<(f64, f64)> {
        match self {
            Fit::Plain(f) => f.oldest().map(|r| (0.0, r.h[2])),
            Fit::Ramp(f) => f.oldest().map(|r| (f.ramp_sum(r), r.h[2])),
        }
    }
}
