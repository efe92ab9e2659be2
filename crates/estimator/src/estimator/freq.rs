//! The frequency-locked loop: the model oscillator follows the dither.

use num_complex::Complex64;

use crate::config::EstimatorConfig;
use crate::osc::Osc;

/// A type-2 (PI) frequency-locked loop on the rotation of consecutive
/// windows' V/F phasors:
///
/// ```text
/// e   = arg(c_k c_{k-1}*) / m                 (rad per period, m periods)
/// rho <- rho + nu e m                          (integrator, rad per period^2)
/// Omega <- clamp(Omega + mu e w + rho m, Omega_lo, Omega_hi)
/// ```
///
/// (`m` periods of the per-period loop `Omega <- Omega + mu e + rho` with
/// `e` held: the loop runs on the live fit's solves, every
/// `super::SOLVE_EVERY` periods after the warm-up, every sample during it.
/// The proportional step counts `w = min(m, SOLVE_EVERY)` periods
/// (`super::evidence`): `mu w` stays far below 1, 0.008 at the defaults,
/// where `mu m` after a gap of 1000 periods would be 1, a step by the whole
/// error.)
///
/// with `mu = 1 / (freq_tau_s rate)` and `nu = w_n^2 / rate^2`,
/// `w_n = 1 / (2 zeta freq_tau_s)`, `zeta = 0.7`: a drift of the dither
/// frequency is followed without lag. `arg` is `y/x` for a small rotation
/// (`x > 0`, `|y| < 0.05 x`), `atan2` beyond.
///
/// Invariants: `Omega` stays in `[Omega_lo, Omega_hi]` (the nominal plus or
/// minus `max_freq_offset_hz`); anti-windup: at a limit the integrator only
/// moves back inwards. After any hold (gate closed, degraded, a replay)
/// the discriminator starts anew from the next phasor ([`Self::hold`]):
/// the rotation over the hold is not one sample's.
#[derive(Debug, Clone)]
pub(crate) struct FreqLoop {
    /// Frequency tracking on (`track_frequency`).
    pub track: bool,
    /// The previous window's V/F phasor.
    prev_c: Option<Complex64>,
    mu: f64,
    nu: f64,
    rho: f64,
    /// Lower limit of `Omega`, rad per period.
    pub lo: f64,
    /// Upper limit of `Omega`, rad per period.
    pub hi: f64,
    /// The frequency error smoothed over 50 ms, rad per period (infinite:
    /// reseed from the next error).
    ef_smooth: f64,
    /// Its gain per period.
    ef_alpha: f64,
}

impl FreqLoop {
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let s = &cfg.settings;
        Self {
            track: s.track_frequency,
            prev_c: None,
            mu: 1.0 / (s.freq_tau_s * s.rate_hz),
            nu: {
                let wn = 1.0 / (2.0 * 0.7 * s.freq_tau_s);
                wn * wn / (s.rate_hz * s.rate_hz)
            },
            rho: 0.0,
            lo: cfg.omega0 * (1.0 - s.max_freq_offset_hz / s.dither_hz),
            hi: cfg.omega0 * (1.0 + s.max_freq_offset_hz / s.dither_hz),
            ef_smooth: 0.0,
            ef_alpha: 1.0 / (0.05 * s.rate_hz),
        }
    }

    /// A restart: no previous phasor, integrator and error zero.
    pub fn reset(&mut self) {
        self.prev_c = None;
        self.rho = 0.0;
        self.ef_smooth = 0.0;
    }

    /// The discriminator starts anew from the next phasor.
    #[inline]
    pub fn hold(&mut self) {
        self.prev_c = None;
    }

    /// Coasts over `m = periods` without a measurement (a window over a
    /// hole in the data, `super::AxisEstimator`'s gap hold), on the drift
    /// the integrator has learned: `Omega <- clamp(Omega + rho m)`. The
    /// discriminator starts anew after it.
    #[inline]
    pub fn coast(&mut self, osc: &mut Osc, periods: f64) {
        self.prev_c = None;
        if self.track && self.rho != 0.0 {
            osc.set_omega((osc.omega() + self.rho * periods).clamp(self.lo, self.hi));
        }
    }

    /// The smoothed error reseeds from the next error (no dither yet).
    pub fn forget_error(&mut self) {
        self.ef_smooth = f64::INFINITY;
    }

    /// `|smoothed error|`, rad per period.
    pub fn error(&self) -> f64 {
        self.ef_smooth.abs()
    }

    /// `Omega` at or beyond a limit (tracking on).
    #[inline]
    pub fn at_limit(&self, omega: f64) -> bool {
        self.track && (omega <= self.lo || omega >= self.hi)
    }

    /// One step on the window's V/F phasor `cv` over `(periods, weight)`
    /// (the periods since the last step, and those it counts as evidence),
    /// steering `osc`.
    #[inline]
    pub fn step(&mut self, osc: &mut Osc, cv: Complex64, (periods, weight): (f64, f64)) {
        if !self.track {
            return;
        }
        if let Some(pc) = self.prev_c {
            let r = cv * pc.conj();
            // rotation per sample is tiny once acquired: atan(y/x) ~ y/x
            let e = if r.re > 0.0 && r.im.abs() < 0.05 * r.re {
                r.im / r.re
            } else {
                r.im.atan2(r.re)
            } / periods;
            // type-2 loop (PI on the frequency error): a drift of
            // the dither frequency is followed without lag;
            // 2 zeta w_n = 1/freq_tau_s, zeta = 0.7
            // anti-windup: at a limit the integrator only moves
            // back inwards
            let w0 = osc.omega();
            let rho = self.rho + self.nu * e * periods;
            let w_free = w0 + self.mu * e * weight + rho * periods;
            let w = w_free.clamp(self.lo, self.hi);
            if w == w_free || (w_free > w) != (rho > self.rho) {
                self.rho = rho;
            }
            osc.set_omega(w);
            let a = (self.ef_alpha * weight).min(1.0);
            if !self.ef_smooth.is_finite() {
                self.ef_smooth = e;
            }
            self.ef_smooth += a * (e - self.ef_smooth);
        }
        self.prev_c = Some(cv);
    }
}
