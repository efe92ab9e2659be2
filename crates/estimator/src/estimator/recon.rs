//! The reconstruction of the dither angle in RLG counts, shared by
//! [`crate::AxisEstimator`] and [`crate::FrozenStrip`].
//!
//! With `Theta_k = sum_i (vf_i - b_i)` the bias-corrected V/F dither angle
//! since the start of the segment and `delta_k` its per-period increments,
//! the dither angle in RLG counts is reconstructed as
//!
//! ```text
//! R_k = K Theta_k + u (delta_k - delta_{-1}) + v (delta_{k-1} - delta_{-2})
//! ```
//!
//! where `K = |G|`, `G = E[c_rlg c_vf*] / E[|c_vf|^2]` the complex V/F-to-RLG
//! gain at the dither frequency (magnitude: the paper's amplitude ratio;
//! argument: the V/F phase lag), and `u + v e^{-j Omega} = (G - K)/(1 - e^{-j Omega})`
//! ([`phase_taps`]) makes `R` carry exactly the gain `G` at the dither
//! frequency and `K` at DC (bias residue and quantisation are not
//! phase-shifted, so they cannot drift). `delta_{-1}, delta_{-2}` are the
//! (unobserved) increments before the segment start, continued backwards by
//! the sinusoid recursion `delta_{k-1} = 2 cos(Omega) delta_k - delta_{k+1}`;
//! their terms, and those of every segment boundary (missing periods), are
//! the constant `c` ([`Recon::corr`]), except the converged estimator's
//! start, whose term follows the taps ([`Recon::refresh_start`]).
//!
//! The output increment is `dtheta_k = rlg_k - (R_k - R_{k-1})`, so
//! `sum dtheta = sum rlg - R_k` **exactly**: no pulse is ever lost, and any
//! later improvement of `K`, `G` or `Theta` corrects the integrated angle at
//! once instead of accumulating (invariant tested by proptest).

/// The reconstruction state: gain, taps, `Theta`, the last two increments
/// and the segment constant, and the last `R`.
///
/// The two users differ in the form of `R` (each kept as it was, bit for
/// bit):
///
/// * [`crate::AxisEstimator`], converged: `R_k = K_k (Theta_k + a_0) - K_0
///   a_0 + u delta_k + v delta_{k-1} - (K_0 / K) (u delta_{-1} + v
///   delta_{-2}) + c` ([`Recon::angle_anchored`]; `a_0`
///   the warm-up's start offset, see `AxisEstimator::converge`); while
///   warming `R_k = K Theta_k` ([`Recon::angle_warming`]); it refines a
///   gap's forward prediction by the backward recursion from the two
///   increments after it ([`Recon::refine`]) and predicts across at most a
///   window;
/// * [`crate::FrozenStrip`]: `R_k = K Theta_k + u delta_k + v delta_{k-1} +
///   c` ([`Recon::angle`]), `Theta` from its take-over, predicting across at
///   most 4 s; it follows the increments while not standing in without
///   closing segments.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Recon {
    /// `K`, RLG counts per V/F count.
    pub k: f64,
    /// Phase tap on `delta_k`.
    pub u: f64,
    /// Phase tap on `delta_{k-1}`.
    pub v: f64,
    /// `Theta_k`, V/F counts.
    pub theta: f64,
    /// `delta_k`.
    pub d_last: f64,
    /// `delta_{k-1}`.
    pub d_prev: f64,
    /// The segment constant `c`, RLG counts.
    pub corr: f64,
    /// The start offset `a_0` (estimator only).
    pub a0: f64,
    /// `K_0 a_0` (estimator only).
    pub k0a0: f64,
    /// `K_0` (estimator only).
    pub k0: f64,
    /// The virtual increments `(delta_{-1}, delta_{-2})` before the
    /// warm-up's start (estimator only).
    pub start: (f64, f64),
    /// The start's phase term `(K_0 / K) (u delta_{-1} + v delta_{-2})`
    /// (estimator only; [`Recon::refresh_start`]).
    pub start_term: f64,
    /// The forward prediction `(delta_{a-1}, delta_{a-2})` across the last
    /// gap, until the next sample refines it (estimator only).
    pub refine: Option<(f64, f64)>,
    /// `R_{k-1}`.
    pub r_prev: f64,
}

impl Recon {
    /// Everything zero, gain `k`.
    pub fn new(k: f64) -> Self {
        Self {
            k,
            ..Self::default()
        }
    }

    /// Sets the taps of the complex gain `g` (`|g| = k`) at the frequency
    /// whose `(cos, sin)` is `cs`, or zero (no phase compensation).
    #[inline]
    pub fn set_taps(&mut self, g: (f64, f64), k: f64, cs: Option<(f64, f64)>) {
        (self.u, self.v) = match cs {
            Some(cs) => phase_taps(g, k, cs),
            None => (0.0, 0.0),
        };
    }

    /// The phase terms `u delta_k + v delta_{k-1}`.
    #[inline]
    pub fn phase_term(&self) -> f64 {
        self.u * self.d_last + self.v * self.d_prev
    }

    /// `missing` periods lost before the next sample: the increments across
    /// them are predicted by the sinusoid recursion (none beyond `limit`
    /// periods: the recursion has lost the phase); `close` also closes the
    /// segment and opens a new one (`c += u delta_k + v delta_{k-1} - (u p1
    /// + v p2)`, so `R` does not step). Returns the prediction `(p1, p2)`.
    #[inline]
    pub fn open_segment(&mut self, missing: u64, limit: u64, cw: f64, close: bool) -> (f64, f64) {
        if close {
            self.corr += self.u * self.d_last + self.v * self.d_prev;
        }
        let (p1, p2) = if missing <= limit {
            predict(self.d_prev, self.d_last, missing, cw)
        } else {
            (0.0, 0.0)
        };
        if close {
            self.corr -= self.u * p1 + self.v * p2;
        }
        self.d_last = p1;
        self.d_prev = p2;
        (p1, p2)
    }

    /// The sample after a gap: if it is a clean one-period sample
    /// (`clean`), the backward recursion from `delta_a` (the gap sample)
    /// and `delta` (this one) replaces the gap's forward prediction in `c`.
    #[inline]
    pub fn refine(&mut self, delta: f64, cw: f64, clean: bool) {
        if let Some((p1, p2)) = self.refine.take() {
            if clean {
                let da = self.d_last;
                let dm1 = 2.0 * cw * da - delta;
                let dm2 = 2.0 * cw * dm1 - da;
                self.corr += self.u * (p1 - dm1) + self.v * (p2 - dm2);
            }
        }
    }

    /// Adds a sample's increment `delta` over `span` periods to `Theta` and
    /// the last two increments.
    #[inline]
    pub fn push(&mut self, delta: f64, span: u32, cw: f64) {
        self.theta += delta;
        self.advance(delta, span, cw);
    }

    /// The last two increments only (`Theta` untouched).
    #[inline]
    pub fn advance(&mut self, delta: f64, span: u32, cw: f64) {
        (self.d_prev, self.d_last) = advance_increments(self.d_prev, self.d_last, delta, span, cw);
    }

    /// `R_k = K Theta_k` (the estimator while warming).
    #[inline]
    pub fn angle_warming(&self) -> f64 {
        self.k * self.theta
    }

    /// `R_k = K (Theta_k + a_0) - K_0 a_0 + u delta_k + v delta_{k-1} -
    /// (K_0 / K) (u delta_{-1} + v delta_{-2}) + c` (the estimator,
    /// converged), `c` the constants of the gaps since.
    #[inline]
    pub fn angle_anchored(&self) -> f64 {
        self.k * (self.theta + self.a0) - self.k0a0 + self.u * self.d_last + self.v * self.d_prev
            - self.start_term
            + self.corr
    }

    /// The start's phase term with the taps of now, at the start's gain:
    /// `(K_0 / K) (u delta_{-1} + v delta_{-2})` (the taps are `K` times
    /// the phase lag's part; called whenever they change).
    ///
    /// The lag is a property of the pickoff's electronics, constant or
    /// slowly changing, and its estimate at convergence the worst it will
    /// be: 0.115 deg off on random gyro 14's z axis (1 kHz sampling of a
    /// 320 Hz dither, 2-arcsec V/F pulses), 0.005 deg after 10 s. Kept
    /// from the convergence, that error stayed in the angle as `A
    /// delta_phi`, 0.36 of its 180-pulse dither; the start's gain is `K_0`
    /// for the same reason as in `K_0 a_0`. The taps move little at each
    /// refresh, so the term never steps.
    #[inline]
    pub fn refresh_start(&mut self) {
        self.start_term = if self.k > 0.0 {
            self.k0 / self.k * (self.u * self.start.0 + self.v * self.start.1)
        } else {
            0.0
        };
    }

    /// `R_k = K Theta_k + u delta_k + v delta_{k-1} + c` (the stand-in).
    #[inline]
    pub fn angle(&self) -> f64 {
        self.k * self.theta + self.u * self.d_last + self.v * self.d_prev + self.corr
    }

    /// The stripped increment `rlg - (R_k - R_{k-1})`, RLG counts; `R_k`
    /// becomes the last.
    #[inline]
    pub fn strip(&mut self, rlg: f64, r: f64) -> f64 {
        let d = rlg - (r - self.r_prev);
        self.r_prev = r;
        d
    }
}

/// The two phase taps of a complex gain `g = K e^{j phi}` at the dither
/// frequency `Omega` (`(cw, sw) = (cos Omega, sin Omega)`):
/// `u + v e^{-j Omega} = (G - K) / (1 - e^{-j Omega})`.
///
/// Applied to the bias-corrected V/F increments, `K a_k + u delta_k + v
/// delta_{k-1}` equals `G a_k` for a sinusoidal dither angle `a` at `Omega`
/// (`delta_k = a_k - a_{k-1}`): the phase-lagged V/F angle is turned into the
/// RLG's, while a constant (bias residue) passes with the real gain `K` only.
#[inline]
pub fn phase_taps(g: (f64, f64), k: f64, (cw, sw): (f64, f64)) -> (f64, f64) {
    let (dr, di) = (1.0 - cw, sw);
    let (nr, ni) = (g.0 - k, g.1);
    let iden = 1.0 / (dr * dr + di * di);
    let (wr, wi) = ((nr * dr + ni * di) * iden, (ni * dr - nr * di) * iden);
    let v = -wi / sw;
    (wr - v * cw, v)
}

/// The per-period increments `(delta_{k-1}, delta_k)` after a sample whose
/// bias-corrected increment `total` covers `span` periods: for `span > 1` the
/// sinusoid recursion `x_{j+1} = 2 cos(Omega) x_j - x_{j-1}` continues the last
/// two and the mismatch to `total` is spread evenly (only the next two
/// samples' phase terms use them, so an error here is transient).
#[inline]
pub(crate) fn advance_increments(
    d_prev: f64,
    d_last: f64,
    total: f64,
    span: u32,
    cw: f64,
) -> (f64, f64) {
    if span <= 1 {
        return (d_last, total);
    }
    let (mut a, mut b) = (d_prev, d_last);
    let mut sum = 0.0;
    for _ in 0..span {
        let c = 2.0 * cw * b - a;
        a = b;
        b = c;
        sum += c;
    }
    let e = (total - sum) / span as f64;
    (a + e, b + e)
}

/// The two increments `(delta_{a-1}, delta_{a-2})` at the end of `steps`
/// unobserved periods, continued forward by the sinusoid recursion.
#[inline]
pub(crate) fn predict(d_prev: f64, d_last: f64, steps: u64, cw: f64) -> (f64, f64) {
    let (mut a, mut b) = (d_prev, d_last);
    for _ in 0..steps {
        let c = 2.0 * cw * b - a;
        a = b;
        b = c;
    }
    (b, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outputs_telescope_and_a_segment_does_not_step_r() {
        let omega: f64 = 0.9;
        let (cw, sw) = (omega.cos(), omega.sin());
        let mut r = Recon::new(0.8);
        let g = (0.8 * 0.02f64.cos(), 0.8 * 0.02f64.sin());
        r.set_taps(g, 0.8, Some((cw, sw)));
        let (mut sum_out, mut sum_rlg) = (0.0, 0.0);
        for k in 0..400u32 {
            let p = omega * k as f64;
            let delta = 90.0 * p.sin() + 0.3;
            if k == 200 {
                // closing and reopening a segment moves no pulse
                let before = r.angle();
                r.open_segment(3, 100, cw, true);
                assert!((r.angle() - before).abs() < 1e-9);
            }
            r.push(delta, 1, cw);
            let rlg = (0.8 * delta + 5.0).round();
            let a = r.angle();
            sum_out += r.strip(rlg, a);
            sum_rlg += rlg;
        }
        assert!((sum_out - (sum_rlg - r.r_prev)).abs() < 1e-6);
    }

    #[test]
    fn the_taps_turn_the_v_f_angle_into_g_times_it() {
        // K a_k + u delta_k + v delta_{k-1} = Re(G A e^{j p_k}) for a = Re(A e^{j p})
        let omega: f64 = 1.1;
        let (k, phi) = (0.8, 0.03f64);
        let (u, v) = phase_taps(
            (k * phi.cos(), k * phi.sin()),
            k,
            (omega.cos(), omega.sin()),
        );
        let a = |p: f64| 50.0 * p.cos();
        for j in 2..20 {
            let p = omega * j as f64;
            let (d0, d1) = (a(p) - a(p - omega), a(p - omega) - a(p - 2.0 * omega));
            let got = k * a(p) + u * d0 + v * d1;
            let want = k * 50.0 * (p + phi).cos();
            assert!((got - want).abs() < 1e-9, "{got} against {want}");
        }
    }
}
