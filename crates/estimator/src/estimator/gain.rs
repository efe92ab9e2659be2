//! The gain tracker: the complex V/F-to-RLG gain `G` on a long horizon,
//! its consistency gate and its reseed after a step of the V/F's gain.

use num_complex::Complex64;

use super::smooth::ZeroLag;
use crate::estimator::WarmStart;

/// K, phase and frequency are updated only while the V/F dither amplitude
/// is at least this fraction of what `K` makes of the RLG's
/// ([`GainTracker::gate`]).
pub(crate) const GAIN_GATE: f64 = 0.9;

/// Periods between refreshes of `K` and the phase taps (at most: after the
/// warm-up the gain learns every `super::SOLVE_EVERY` periods, and
/// refreshes at each).
pub(crate) const GAIN_EVERY: u32 = 4;

/// The complex gain at the dither frequency,
///
/// ```text
/// P <- lam^m P + w c_rlg c_vf*,   Q <- lam^m Q + w |c_vf|^2,   G1 = P / Q
/// G2 <- G2 + a (G1 - G2),       G = 2 G1 - G2
/// ```
///
/// with `c = x1 - j x2` the window's phasors (signal `Re(c e^{jp})`), `m`
/// the periods since the last learning step and `w = min(m, SOLVE_EVERY)`
/// the periods it stands for as evidence (`super::evidence`), `lam =
/// exp(-dt / gain_tau_s)` and `a = 1 - lam^M`, `M` the periods since the
/// last refresh (`>= GAIN_EVERY`): `G1` is the `|c_vf|^2`-weighted average
/// of the window ratios `c_rlg / c_vf` over time, and the second stage
/// (that of the crate's one zero-lag smoother, `ZeroLag::step_outer`, on
/// complex numbers) makes `G` zero-lag for a gain that drifts linearly
/// (temperature) with the same noise horizon. `K = |G|` and `arg G` is the
/// V/F phase lag.
///
/// Invariant: `G` (and with it `K` and the taps) is refreshed once at least
/// [`GAIN_EVERY`] periods have been learned since the last refresh, from
/// whatever `P`, `Q` hold; while
/// `Q = 0` nothing is known and the phase is the warm start's.
#[derive(Debug, Clone)]
pub(crate) struct GainTracker {
    /// `P`.
    p: Complex64,
    /// `Q`.
    q: f64,
    /// Periods learned since the last refresh, and `lam` to their power.
    since: (f64, f64),
    /// The zero-lag stages: `e1` the last `G1`, `e2` the second stage `G2`
    /// (zero: empty, seeded from the next `G1`).
    g2: ZeroLag<Complex64>,
    /// `G`.
    g: Complex64,
    /// `arg G` ([`phase_of`]), evaluated wherever `G` is set: `G` changes
    /// every [`GAIN_EVERY`] samples, the output reports the phase every
    /// sample.
    g_phase: f64,
    /// `lam` per period.
    lam: f64,
    /// Consecutive periods with the gate closed (K, phase and frequency
    /// held): the V/F's amplitude below `GAIN_GATE` of what `K` makes of the
    /// RLG's.
    gated: usize,
    /// The window's `|c_rlg| / (K |c_vf|)` one window into a closed gate.
    gate_ratio: f64,
}

/// What the gain gate sees of the estimator.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GateView {
    /// Gain, phase and frequency frozen (the health says the data cannot
    /// be trusted).
    pub frozen: bool,
    /// Still warming up.
    pub warming: bool,
    /// The window's amplitudes `(|c_vf|, |c_rlg|)`.
    pub amp: (f64, f64),
    /// `K`.
    pub k: f64,
    /// The healthy RLG amplitude ([`super::health::Health::rlg_ref`]).
    pub rlg_ref: f64,
    /// Window rows.
    pub n: usize,
}

/// The gate's verdict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Gate {
    /// Learn from this window.
    Open,
    /// Hold `K`, the phase and the frequency.
    Closed,
    /// The gain average restarted from this window; set this `G`.
    Reseeded(Complex64),
}

impl GainTracker {
    pub fn new(dt_s: f64, gain_tau_s: f64) -> Self {
        Self {
            p: Complex64::new(0.0, 0.0),
            q: 0.0,
            since: (0.0, 1.0),
            g2: ZeroLag::default(),
            g: Complex64::new(0.0, 0.0),
            g_phase: 0.0,
            lam: (-dt_s / gain_tau_s).exp(),
            gated: 0,
            gate_ratio: 0.0,
        }
    }

    /// A restart: `P`, `Q`, `G2`, `G` and the gate.
    pub fn reset(&mut self) {
        self.p = Complex64::new(0.0, 0.0);
        self.q = 0.0;
        self.g2 = ZeroLag::default();
        self.set_g(Complex64::new(0.0, 0.0));
        self.gated = 0;
        self.since = (0.0, 1.0);
    }

    /// No dither (yet) while warming: the averages start anew (`G` stays).
    pub fn forget(&mut self) {
        self.p = Complex64::new(0.0, 0.0);
        self.q = 0.0;
        self.g2 = ZeroLag::default();
    }

    /// Accumulates one window's phasors `(cv, cr)` over `(periods,
    /// weight)`: the average decays by `lam^periods` and the window enters
    /// with the weight (the periods it stands for as evidence, at most the
    /// periods); a warm start's `(K, phase)` seeds an empty average with a
    /// prior worth one gain time constant (`tau_samples = gain_tau_s
    /// rate_hz`). Returns `lam^periods` for [`Self::refresh`].
    #[inline]
    pub fn accumulate(
        &mut self,
        cv: Complex64,
        cr: Complex64,
        (periods, weight): (f64, f64),
        warm: Option<&WarmStart>,
        tau_samples: (f64, f64),
    ) -> f64 {
        let lam = if periods == 1.0 {
            self.lam
        } else {
            self.lam.powf(periods)
        };
        let x = cr * cv.conj();
        if self.q == 0.0 {
            if let Some(w) = warm {
                // warm start: prior worth one gain time constant
                let q0 = cv.norm_sqr() * tau_samples.0 * tau_samples.1;
                self.q = q0;
                self.p = Complex64::new(
                    w.k_gain * w.phase_rad.cos() * q0,
                    w.k_gain * w.phase_rad.sin() * q0,
                );
            }
        }
        self.p = self.p * lam + x * weight;
        self.q = lam * self.q + (cv.re * cv.re + cv.im * cv.im) * weight;
        lam
    }

    /// Counts a learning sample of `periods` (`lam = lam^periods` from
    /// [`Self::accumulate`]); once [`GAIN_EVERY`] periods are learned (or
    /// while `G2` is empty) recomputes `G` and returns it. K and the taps
    /// change over seconds: refreshing them every GAIN_EVERY periods keeps
    /// three divisions and a square root off most samples (R stays exact:
    /// it uses whatever K is current).
    #[inline]
    pub fn refresh(&mut self, lam: f64, periods: f64) -> Option<Complex64> {
        self.since.0 += periods;
        self.since.1 *= lam;
        let zero = Complex64::new(0.0, 0.0);
        if !(self.q > 0.0 && (self.since.0 >= f64::from(GAIN_EVERY) || self.g2.e2 == zero)) {
            return None;
        }
        // G1 = P/Q (|c_vf|^2-weighted EMA of the complex gain);
        // G = 2 G1 - EMA(G1): zero lag for a gain that drifts
        // linearly (temperature), same noise horizon
        let iq = 1.0 / self.q;
        let g1 = self.p * iq;
        let a = 1.0 - self.since.1;
        self.since = (0.0, 1.0);
        if self.g2.e2.re == 0.0 && self.g2.e2.im == 0.0 {
            self.g2.e2 = g1;
        }
        let g = self.g2.step_outer(g1, a);
        self.set_g(g);
        Some(g)
    }

    /// The gain gate: `K`, the phase and the frequency are updated only
    /// while the window's V/F dither amplitude is at least `GAIN_GATE` of
    /// what `K` makes of its RLG amplitude (`|c_rlg| / (K |c_vf|) <=
    /// 1/GAIN_GATE`). A V/F or pickoff failing turns the window's phasor
    /// ratio into nonsense before the health check calls it lost (measured:
    /// K +3.5 % by the detection without a gate); a dither that rings down
    /// or sags lowers both channels alike and keeps the gate open. A ratio
    /// that has held steady (within 2 % over a window, after a window for
    /// the change to fill it) while the RLG dither is healthy is the V/F's
    /// new gain, not a failure: the gain average restarts from the window
    /// ([`Self::reseed`]) and the gate opens.
    pub fn gate(&mut self, e: GateView, cv: Complex64, cr: Complex64, periods: usize) -> Gate {
        let (av, ar) = e.amp;
        if e.frozen {
            self.gated = 0;
            return Gate::Closed;
        }
        if e.warming || av <= 0.0 {
            self.gated = 0;
            return Gate::Open;
        }
        let ratio = ar / (av * e.k);
        if ratio <= 1.0 / GAIN_GATE {
            self.gated = 0;
            return Gate::Open;
        }
        let n = e.n;
        let before = self.gated;
        self.gated += periods;
        if before < n && self.gated >= n {
            self.gate_ratio = ratio;
        } else if self.gated >= 2 * n {
            if (ratio / self.gate_ratio - 1.0).abs() < 0.02 && ar >= GAIN_GATE * e.rlg_ref {
                let g = self.reseed(cv, cr, n);
                self.gated = 0;
                return Gate::Reseeded(g);
            }
            // not steady yet: judge the next window
            self.gated = n;
            self.gate_ratio = ratio;
        }
        Gate::Closed
    }

    /// Restarts the gain/phase average `G = P / Q` from one window
    /// (`P = n c_rlg c_vf*`, `Q = n |c_vf|^2`) and its zero-lag second
    /// stage from `G`: after a step of the V/F's gain, `K` is the new ratio
    /// at once instead of after the average's settling (seconds). Returns
    /// the new `G`.
    fn reseed(&mut self, cv: Complex64, cr: Complex64, n: usize) -> Complex64 {
        let w = n as f64;
        let x = cr * cv.conj();
        self.p = x * w;
        self.q = w * cv.norm_sqr();
        let g1 = self.p / self.q;
        self.g2 = ZeroLag::at(g1);
        self.set_g(g1);
        g1
    }

    /// Sets `G` and its phase (the invariant `g_phase = phase_of(g)`).
    #[inline]
    fn set_g(&mut self, g: Complex64) {
        self.g = g;
        self.g_phase = phase_of(g);
    }

    /// The V/F phase lag `arg G`, rad (the warm start's, or 0, before the
    /// average holds anything).
    #[inline]
    pub fn phase(&self, warm: Option<&WarmStart>) -> f64 {
        if self.q > 0.0 {
            self.g_phase
        } else {
            warm.map(|w| w.phase_rad).unwrap_or(0.0)
        }
    }
}

/// `arg g`, rad. The lag is a few degrees: `atan(t) = t - t^3/3 + t^5/5 -
/// t^7/7` (`t = im/re`; error < t^9/9 ~ 1e-10 rad for |t| < 0.1), libm's
/// `atan2` beyond.
#[inline]
fn phase_of(g: Complex64) -> f64 {
    let (x, y) = (g.re, g.im);
    let t = if x > 0.0 { y / x } else { f64::INFINITY };
    if t.abs() < 0.1 {
        let t2 = t * t;
        t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 / 7.0)))
    } else {
        y.atan2(x)
    }
}
