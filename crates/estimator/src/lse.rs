//! Recursive windowed least squares of the dither model, both channels of an
//! axis sharing one normal matrix.
//!
//! Math note. Row k of the regressor (paper eq. 9-10, extended) is
//! `h_k = [cos p_k, sin p_k, 1, tau_k]` where `p_k` is the model dither phase
//! of the period ending at k and `tau_k = (k - k_now) / n` is a ramp in units
//! of the window length, zero at the newest period. A row that covers `m`
//! periods (latched counters after a lost frame) is the exact sum of the `m`
//! period rows. With `P = 3` the ramp column is dropped: the paper's model.
//!
//! The window keeps `M = sum h h^T` and `r_c = sum h z_c` for the channels
//! `c in {vf, rlg}`; `x_c = M^-1 r_c` (paper eq. 11) is one `L D L^T`
//! factorisation (Cholesky without square roots) and two triangular solves
//! per channel. Sliding one period:
//!
//! * the ramp origin moves: every row becomes `T h` with `T = I - delta e_3 e_2^T`
//!   (`delta = periods / n`), so `M <- T M T^T`, `r <- T r` (O(1));
//! * the new row is added and (rectangular window) the oldest removed, or
//!   (exponential forgetting) `M <- lambda^periods M` first.
//!
//! A caller that solves only every few rows may defer the sums
//! ([`SlidingFit::push_deferred`]): the row is stored, and the sums are
//! brought up to date at the next solve or push, or once [`LAZY_ROWS`] rows
//! wait: one shift by all the periods since, then the rows that left the
//! window out and the new ones in, relative to now. `T` composes (`T(d1)
//! T(d2) = T(d1 + d2)`) and a row's regressor relative to now is the same
//! whichever way it got there, so the sums are the eager ones up to
//! rounding. A batch keeps its sums in registers across its rows, where a
//! row at a time loads and stores all 21 of them, twice (the row in, the
//! oldest out).
//!
//! Invariant: `M`, `r` equal the sums over the rows in the window, up to
//! rounding, whenever they are read ([`SlidingFit::solve`] brings them up
//! to date first); the rectangular window recomputes them from its ring
//! buffer every `4 n` rows, so rounding drift stays bounded (amortised
//! O(1)).

use crate::config::WindowKind;

/// The rectangular window's sums are recomputed from the ring every
/// `REFRESH_WINDOWS * n` rows (amortised O(1); the drift between refreshes
/// stays below 1e-9 relative, `tests/integration/oracle.rs`).
pub const REFRESH_WINDOWS: usize = 4;

/// A rectangular window's sums wait for at most this many pushed rows
/// before they are brought up to date (see the module doc); the ring holds
/// as many rows beyond the window, the ones that left it since. The
/// estimator solves every 8th period (`SOLVE_EVERY`), so its pushes wait
/// for the solve.
pub const LAZY_ROWS: usize = 16;

/// Number of right-hand sides: V/F and RLG.
pub const CHANNELS: usize = 2;
/// Channel index of the V/F counter.
pub const VF: usize = 0;
/// Channel index of the RLG counter.
pub const RLG: usize = 1;

/// One stored row of the window.
#[derive(Debug, Clone, Copy)]
pub struct Row<const P: usize> {
    /// `[sum cos, sum sin, m, tau_rel]`, `tau_rel` relative to the row's own
    /// last period (`-(m(m-1)/2)/n`).
    pub h: [f64; P],
    /// Period index of the row's last period.
    pub end: u64,
    /// Observations: V/F and RLG counts of the row.
    pub z: [f64; CHANNELS],
}

impl<const P: usize> Default for Row<P> {
    fn default() -> Self {
        Self {
            h: [0.0; P],
            end: 0,
            z: [0.0; CHANNELS],
        }
    }
}

impl<const P: usize> Row<P> {
    /// The row's regressor with the ramp relative to period `now`.
    #[inline]
    fn h_at(&self, now: u64, inv_n: f64) -> [f64; P] {
        let mut h = self.h;
        if P == 4 {
            // periods end-m+1..=end, each (p - now)/n; `end - now` in
            // one signed conversion (exact: periods stay far below 2^53),
            // not two unsigned ones of five instructions each
            let back = self.end.wrapping_sub(now) as i64 as f64;
            h[3] += h[2] * back * inv_n;
        }
        h
    }
}

/// Solution of the window for both channels.
#[derive(Debug, Clone, Copy)]
pub struct Solution<const P: usize> {
    /// `x_c` per channel: `[x1, x2, bias, ramp]` in counts per period.
    pub x: [[f64; P]; CHANNELS],
    /// Residual sum of squares per channel, counts^2.
    pub rss: [f64; CHANNELS],
    /// Rows in the fit.
    pub rows: usize,
}

impl<const P: usize> Default for Solution<P> {
    fn default() -> Self {
        Self {
            x: [[0.0; P]; CHANNELS],
            rss: [0.0; CHANNELS],
            rows: 0,
        }
    }
}

/// Why a window could not be solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveError {
    /// Fewer rows than unknowns + 1.
    TooFewRows,
    /// The normal matrix is not numerically positive definite.
    IllConditioned,
}

/// The sliding fit. `P` = 3 (paper) or 4 (with ramp). Allocates only in
/// [`SlidingFit::new`].
///
/// `repr(C)` with the counts first: they sit at the same offsets in both
/// shapes, so [`crate::fit::Fit`]'s per-sample questions (`len`,
/// `is_full`) compile to one load, not a branch on the shape.
#[derive(Debug, Clone)]
#[repr(C)]
pub struct SlidingFit<const P: usize> {
    n: usize,
    len: usize,
    kind: WindowKind,
    inv_n: f64,
    lambda: f64,
    sums: Sums<P>,
    /// The last `n + LAZY_ROWS` rows, `head` the next slot.
    ring: Vec<Row<P>>,
    head: usize,
    /// Rows pushed since the sums were last brought up to date (the
    /// window's newest), rows that left the window since (the ones just
    /// before its oldest), and the periods the ramp origin moved since.
    fresh: usize,
    stale: usize,
    shift: u64,
    since_refresh: usize,
    now: u64,
}

/// The window's sums: `M = sum h h^T` (lower triangle), `r_c = sum h z_c`,
/// `zz_c = sum z_c^2` and the row count (weight).
#[derive(Debug, Clone, Copy)]
struct Sums<const P: usize> {
    m: [[f64; P]; P],
    r: [[f64; P]; CHANNELS],
    zz: [f64; CHANNELS],
    weight: f64,
}

impl<const P: usize> Sums<P> {
    const ZERO: Self = Self {
        m: [[0.0; P]; P],
        r: [[0.0; P]; CHANNELS],
        zz: [0.0; CHANNELS],
        weight: 0.0,
    };

    /// Adds (`sign` = 1) or removes (-1) the row `(h, z)`.
    #[inline(always)]
    fn accumulate(&mut self, h: &[f64; P], z: &[f64; CHANNELS], sign: f64) {
        // lower triangle only (M is symmetric)
        for i in 0..P {
            let hi = sign * h[i];
            for j in 0..=i {
                self.m[i][j] += hi * h[j];
            }
            for c in 0..CHANNELS {
                self.r[c][i] += hi * z[c];
            }
        }
        for c in 0..CHANNELS {
            self.zz[c] += sign * z[c] * z[c];
        }
        self.weight += sign;
    }

    /// Adds `sign` times the `count` rows of `ring` from slot `first` on
    /// (wrapping), relative to period `at.0` (`at.1 = 1/n`).
    #[inline(always)]
    fn add_rows(&mut self, ring: &[Row<P>], first: usize, count: usize, sign: f64, at: (u64, f64)) {
        if count == 0 {
            return;
        }
        let first = first.min(ring.len());
        let (wrapped, tail) = ring.split_at(first);
        let in_tail = count.min(tail.len());
        let mut batch = Sums::ZERO;
        batch.add_slice(&tail[..in_tail], at);
        batch.add_slice(&wrapped[..(count - in_tail).min(wrapped.len())], at);
        for i in 0..P {
            for j in 0..=i {
                self.m[i][j] += sign * batch.m[i][j];
            }
        }
        for c in 0..CHANNELS {
            for i in 0..P {
                self.r[c][i] += sign * batch.r[c][i];
            }
            self.zz[c] += sign * batch.zz[c];
        }
        self.weight += sign * count_f64(count);
    }

    /// Adds the rows of `rows`, relative to period `at.0`. The ramp
    /// regressor (`P` = 4), the estimator's, goes through
    /// [`Sums::add_slice_paired`]; the paper's (`P` = 3) a row at a time
    /// ([`Sums::accumulate`]: the same products, in the same order).
    #[inline(always)]
    fn add_slice(&mut self, rows: &[Row<P>], at: (u64, f64)) {
        if P == 4 {
            return self.add_slice_paired(rows, at);
        }
        for row in rows {
            self.accumulate(&row.h_at(at.0, at.1), &row.z, 1.0);
        }
    }

    /// [`Sums::add_slice`] for the ramp regressor (`P` = 4) in one pass:
    /// its 20 sums as ten pairs that SSE2 holds in ten registers, each
    /// pair the lane-wise product of `lo = [h_0, h_1]`, `hi = [h_2, h_3]`
    /// and `z`:
    ///
    /// ```text
    /// [M00, M11] += lo lo    [M22, M33] += hi hi     [M20, M31] += hi lo
    /// [M21, M30] += hi swap(lo)                      [M10, M32] += [h1, h3] [h0, h2]
    /// [r_c0, r_c1] += lo z_c [r_c2, r_c3] += hi z_c  [zz_0, zz_1] += z z
    /// ```
    ///
    /// Each sum gets the same products in the same order as
    /// [`Sums::accumulate`] gives it, so the results are the same to the
    /// bit.
    #[inline(always)]
    fn add_slice_paired(&mut self, rows: &[Row<P>], at: (u64, f64)) {
        #[inline(always)]
        fn mac(acc: &mut [f64; 2], a: [f64; 2], b: [f64; 2]) {
            acc[0] += a[0] * b[0];
            acc[1] += a[1] * b[1];
        }
        let (m, r) = (&mut self.m, &mut self.r);
        let mut d_lo = [m[0][0], m[1][1]];
        let mut d_hi = [m[2][2], m[3][3]];
        let mut hi_lo = [m[2][0], m[3][1]];
        let mut hi_swap = [m[2][1], m[3][0]];
        let mut odd_even = [m[1][0], m[3][2]];
        let mut r0 = [[r[0][0], r[0][1]], [r[0][2], r[0][3]]];
        let mut r1 = [[r[1][0], r[1][1]], [r[1][2], r[1][3]]];
        let mut zz = self.zz;
        for row in rows {
            let h = row.h_at(at.0, at.1);
            let (lo, hi) = ([h[0], h[1]], [h[2], h[3]]);
            let z = row.z;
            mac(&mut d_lo, lo, lo);
            mac(&mut d_hi, hi, hi);
            mac(&mut hi_lo, hi, lo);
            mac(&mut hi_swap, hi, [lo[1], lo[0]]);
            mac(&mut odd_even, [lo[1], hi[1]], [lo[0], hi[0]]);
            mac(&mut r0[0], lo, [z[0]; 2]);
            mac(&mut r0[1], hi, [z[0]; 2]);
            mac(&mut r1[0], lo, [z[1]; 2]);
            mac(&mut r1[1], hi, [z[1]; 2]);
            mac(&mut zz, z, z);
        }
        [m[0][0], m[1][1]] = d_lo;
        [m[2][2], m[3][3]] = d_hi;
        [m[2][0], m[3][1]] = hi_lo;
        [m[2][1], m[3][0]] = hi_swap;
        [m[1][0], m[3][2]] = odd_even;
        [[r[0][0], r[0][1]], [r[0][2], r[0][3]]] = r0;
        [[r[1][0], r[1][1]], [r[1][2], r[1][3]]] = r1;
        self.zz = zz;
    }
}

/// `x as f64` for a count that is far below `2^53` (a window length, a
/// row count): exact, as the unsigned conversion is, in one instruction
/// (the signed one) instead of the five of an unsigned 64-bit one.
#[inline(always)]
pub(crate) fn count_f64(x: usize) -> f64 {
    debug_assert!(x < (1usize << 53));
    x as i64 as f64
}

impl<const P: usize> SlidingFit<P> {
    /// A window of `n` rows (or effective memory `n` for exponential forgetting).
    pub fn new(kind: WindowKind, n: usize) -> Self {
        assert!(P == 3 || P == 4, "regressor has 3 or 4 columns");
        let n = n.max(P + 1);
        Self {
            kind,
            n,
            inv_n: 1.0 / n as f64,
            lambda: 1.0 - 1.0 / n as f64,
            sums: Sums::ZERO,
            ring: vec![Row::default(); n + LAZY_ROWS],
            head: 0,
            len: 0,
            fresh: 0,
            stale: 0,
            shift: 0,
            since_refresh: 0,
            now: 0,
        }
    }

    /// Window length in rows.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Rows currently in the window (rectangular), or `min(rows seen, n)`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no row was added yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True once the window holds `n` rows.
    pub fn is_full(&self) -> bool {
        self.len >= self.n
    }

    /// Period index of the newest row.
    pub fn now(&self) -> u64 {
        self.now
    }

    /// The oldest row still in the ring (rectangular windows keep the last
    /// `n` rows; exponential ones keep them too, for warm-up bookkeeping).
    pub fn oldest(&self) -> Option<&Row<P>> {
        (self.len > 0).then(|| &self.ring[self.slot_back(self.len)])
    }

    /// Ramp value (`tau`, window units) of period `p` relative to now.
    #[inline]
    pub fn tau_of(&self, p: u64) -> f64 {
        ((p as f64) - (self.now as f64)) * self.inv_n
    }

    /// The ring slot `back` rows before `head` (`1 <= back <= ring.len()`).
    #[inline(always)]
    fn slot_back(&self, back: usize) -> usize {
        let c = self.ring.len();
        let i = self.head + c - back;
        if i >= c {
            i - c
        } else {
            i
        }
    }

    /// Moves the sums' ramp origin forward by `periods` and applies
    /// forgetting.
    #[inline(always)]
    fn advance(&mut self, periods: u64) {
        let s = &mut self.sums;
        if P == 4 {
            let d = periods as f64 * self.inv_n;
            // M <- T M T^T with T = I - d e3 e2^T; r <- T r (lower triangle)
            s.m[3][3] += d * (d * s.m[2][2] - 2.0 * s.m[3][2]);
            for j in 0..3 {
                s.m[3][j] -= d * s.m[2][j];
            }
            for c in 0..CHANNELS {
                s.r[c][3] -= d * s.r[c][2];
            }
        }
        if self.kind == WindowKind::Exponential {
            let l = if periods == 1 {
                self.lambda
            } else {
                self.lambda.powi(periods.min(i32::MAX as u64) as i32)
            };
            for row in s.m.iter_mut() {
                for v in row.iter_mut() {
                    *v *= l;
                }
            }
            for rc in s.r.iter_mut() {
                for v in rc.iter_mut() {
                    *v *= l;
                }
            }
            for v in s.zz.iter_mut() {
                *v *= l;
            }
            s.weight *= l;
        }
    }

    /// Advances to period `end` (the new row's last period, `> now`), removes
    /// the oldest row if the rectangular window is full and adds `row`: the
    /// sums are up to date after it (rows deferred before it are brought in
    /// first).
    #[inline(always)]
    pub fn push(&mut self, row: Row<P>) {
        self.catch_up();
        let periods = row.end.saturating_sub(self.now).max(1);
        self.advance(periods);
        self.now = row.end;
        if self.len == self.n {
            if self.kind == WindowKind::Rectangular {
                let old = &self.ring[self.slot_back(self.n)];
                let h = old.h_at(self.now, self.inv_n);
                let z = old.z;
                self.sums.accumulate(&h, &z, -1.0);
            }
        } else {
            self.len += 1;
        }
        self.store(row);
        self.sums
            .accumulate(&row.h_at(self.now, self.inv_n), &row.z, 1.0);
        self.count_refresh();
    }

    /// [`Self::push`] with the sums deferred to the next solve or push (see
    /// the module doc): for a caller that solves every few rows. An
    /// exponential window, or [`LAZY_ROWS`] rows already waiting, push now.
    #[inline(always)]
    pub fn push_deferred(&mut self, row: Row<P>) {
        if self.kind != WindowKind::Rectangular || self.fresh >= LAZY_ROWS {
            return self.push(row);
        }
        self.shift += row.end.saturating_sub(self.now).max(1);
        self.now = row.end;
        if self.len == self.n {
            self.stale += 1;
        } else {
            self.len += 1;
        }
        self.store(row);
        self.fresh += 1;
        self.count_refresh();
    }

    /// `row` into the ring's next slot.
    #[inline(always)]
    fn store(&mut self, row: Row<P>) {
        self.ring[self.head] = row;
        self.head += 1;
        if self.head == self.ring.len() {
            self.head = 0;
        }
    }

    /// Counts a rectangular window's push towards the next refresh.
    #[inline(always)]
    fn count_refresh(&mut self) {
        if self.kind == WindowKind::Rectangular {
            self.since_refresh += 1;
            if self.since_refresh >= REFRESH_WINDOWS * self.n {
                self.refresh();
            }
        }
    }

    /// [`Self::bring_up_to_date`] if rows wait (the sums are then the
    /// eager ones).
    #[inline(always)]
    fn catch_up(&mut self) {
        if self.fresh > 0 || self.shift > 0 {
            self.bring_up_to_date();
        }
    }

    /// The deferred rows into the sums: shifted by the periods since, the
    /// rows that left the window out and the new ones in, relative to now
    /// ([`Sums::add_rows`]).
    #[inline(never)]
    fn bring_up_to_date(&mut self) {
        if self.shift > 0 {
            self.advance(self.shift);
            self.shift = 0;
        }
        // the rows that left are the ones just before the window's oldest
        let first_stale = self.slot_back(self.len + self.stale);
        let first_fresh = self.slot_back(self.fresh);
        let at = (self.now, self.inv_n);
        self.sums
            .add_rows(&self.ring, first_stale, self.stale, -1.0, at);
        self.sums
            .add_rows(&self.ring, first_fresh, self.fresh, 1.0, at);
        self.fresh = 0;
        self.stale = 0;
    }

    /// Recomputes `M`, `r` from the ring (rectangular windows only): bounds
    /// the rounding drift of the running sums.
    pub fn refresh(&mut self) {
        if self.kind != WindowKind::Rectangular {
            return;
        }
        let mut s = Sums::ZERO;
        let oldest = self.slot_back(self.len);
        s.add_rows(&self.ring, oldest, self.len, 1.0, (self.now, self.inv_n));
        self.sums = s;
        self.fresh = 0;
        self.stale = 0;
        self.shift = 0;
        self.since_refresh = 0;
    }

    /// Solves `M x_c = r_c` for both channels (`M = L D L^T`), the sums
    /// brought up to date first.
    #[inline]
    pub fn solve(&mut self) -> Result<Solution<P>, SolveError> {
        if self.len < P + 1 {
            return Err(SolveError::TooFewRows);
        }
        self.catch_up();
        let sums = &self.sums;
        // M = L D L^T (unit L, no square roots: the pivot chain is one
        // reciprocal per column); `inv` holds 1 / D_ii
        let mut l = [[0.0f64; P]; P];
        let mut d = [0.0f64; P];
        let mut inv = [0.0f64; P];
        for i in 0..P {
            for j in 0..i {
                let mut s = sums.m[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k] * d[k];
                }
                l[i][j] = s * inv[j];
            }
            let mut s = sums.m[i][i];
            for k in 0..i {
                s -= l[i][k] * l[i][k] * d[k];
            }
            // relative pivot test: guards against a singular window
            if s.is_nan() || s <= 1e-12 * sums.m[i][i].abs().max(1e-300) {
                return Err(SolveError::IllConditioned);
            }
            d[i] = s;
            inv[i] = 1.0 / s;
        }
        let mut x = [[0.0f64; P]; CHANNELS];
        for c in 0..CHANNELS {
            let mut y = [0.0f64; P];
            for i in 0..P {
                let mut s = sums.r[c][i];
                for k in 0..i {
                    s -= l[i][k] * y[k];
                }
                y[i] = s;
            }
            for i in (0..P).rev() {
                let mut s = y[i] * inv[i];
                for k in i + 1..P {
                    s -= l[k][i] * x[c][k];
                }
                x[c][i] = s;
            }
        }
        // RSS = z^T z - x^T r (x solves M x = r)
        let mut rss = [0.0; CHANNELS];
        for c in 0..CHANNELS {
            let mut xr = 0.0;
            for i in 0..P {
                xr += x[c][i] * sums.r[c][i];
            }
            rss[c] = (sums.zz[c] - xr).max(0.0);
        }
        Ok(Solution {
            x,
            rss,
            rows: self.len,
        })
    }

    /// Rows of the window in order, oldest first, with regressors relative to
    /// now (for the batch oracle and tests; allocates).
    pub fn rows_now(&self) -> Vec<([f64; P], [f64; CHANNELS], u64)> {
        (1..=self.len)
            .rev()
            .map(|back| {
                let row = self.ring[self.slot_back(back)];
                (row.h_at(self.now, self.inv_n), row.z, self.now - row.end)
            })
            .collect()
    }

    /// Sum of the ramp column over a stored row's periods, relative to now.
    #[inline]
    pub fn ramp_sum(&self, row: &Row<P>) -> f64 {
        if P == 4 {
            row.h_at(self.now, self.inv_n)[3]
        } else {
            0.0
        }
    }

    /// Becomes a copy of `other` (same `n`) with window kind `kind`, without
    /// allocating: used to hand a replayed warm-up window to the live fit.
    /// Rows `other` deferred are brought in under its own kind first: only
    /// a rectangular window defers, and the rows that left it are removed.
    pub fn copy_from(&mut self, other: &Self, kind: WindowKind) {
        debug_assert_eq!(self.n, other.n);
        self.kind = other.kind;
        self.sums = other.sums;
        self.ring.copy_from_slice(&other.ring);
        self.head = other.head;
        self.len = other.len;
        self.fresh = other.fresh;
        self.stale = other.stale;
        self.shift = other.shift;
        self.since_refresh = other.since_refresh;
        self.now = other.now;
        self.catch_up();
        self.kind = kind;
    }

    /// Empties the window.
    pub fn reset(&mut self, now: u64) {
        self.sums = Sums::ZERO;
        self.head = 0;
        self.len = 0;
        self.fresh = 0;
        self.stale = 0;
        self.shift = 0;
        self.since_refresh = 0;
        self.now = now;
    }

    /// Forgetting factor per period (exponential windows).
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Window kind.
    pub fn kind(&self) -> WindowKind {
        self.kind
    }
}

/// The paper's batch solve `x = (H^T H)^-1 H^T z` (eq. 11) with nalgebra:
/// the test oracle for [`SlidingFit`]. `w` are row weights (all 1 for the
/// rectangular window).
pub fn batch_solve<const P: usize>(
    rows: &[([f64; P], [f64; CHANNELS], u64)],
    w: &[f64],
) -> Option<[[f64; P]; CHANNELS]> {
    use nalgebra::{DMatrix, DVector};
    let n = rows.len();
    let h = DMatrix::<f64>::from_fn(n, P, |i, j| rows[i].0[j] * w[i].sqrt());
    // thin QR (Householder): H = Q R, x = R^-1 Q^T z, backward stable
    let qr = h.qr();
    let (q, r) = (qr.q(), qr.r());
    let mut out = [[0.0; P]; CHANNELS];
    for (c, o) in out.iter_mut().enumerate() {
        let z = DVector::<f64>::from_fn(n, |i, _| rows[i].1[c] * w[i].sqrt());
        let x = r.solve_upper_triangular(&(q.transpose() * z))?;
        for j in 0..P {
            o[j] = x[j];
        }
    }
    Some(out)
}
