//! The V/F bias that enters `Theta`: the dither-free V/F angle tracked at
//! the dither's zero crossings.

use num_complex::Complex64;

use super::smooth::ZeroLag;
use super::warmup::Entry;
use crate::fit::Fitted;
use crate::lse::VF;

/// Process noise of the level filter per zero crossing of the dither, as
/// a fraction of the dither amplitude squared: a pulsed drive's half-cycle
/// amplitudes, uniform within +-20 % (`0.115^2`).
const Q_JUMP: f64 = 0.0133;

/// Process noise of the amplitude per period, relative to the amplitude
/// squared: a smooth amplitude modulation of up to 20 % per cycle
/// (`0.022^2`).
const Q_AMP: f64 = 5e-4;

/// The amplitude's process noise (`Q_JUMP`, `Q_AMP`) is scaled by `gamma`
/// in `[GAMMA_MIN, GAMMA_MAX]`, adapted per sample near the dither's peaks
/// by `gamma <- gamma (1 + GAMMA_RATE (nu^2 / S - 1))` (covariance matching
/// on the normalised innovation): a steady drive lets the level use every
/// sample, a pulsed one the crossings. Measured (random gyros, seeds 1-20;
/// `realistic` seeds 1-3 worst axis): fixed 57 of 60 axes and 2.22 pulses,
/// adapted 58 and 2.14.
const GAMMA_RATE: f64 = 1e-3;
const GAMMA_MIN: f64 = 0.01;
const GAMMA_MAX: f64 = 10.0;

/// Process noise of the quadrature amplitude per period, relative to the
/// amplitude squared: the phase's random walk and the window's phase lag
/// (`0.0022^2`, a few degrees per second).
const Q_QUAD: f64 = 5e-6;

/// Process noise of the bias per period, counts^2 per period^3: the V/F
/// offset's random walk (ICD ranges: < 1e-9).
const Q_RATE: f64 = 1e-9;

/// Measurement noise of the V/F angle, counts^2: the counter's quantization
/// (`1/12` if it were white) plus a fraction of the amplitude squared
/// (latch jitter, another axis' coupled dither, the V/F's cubic: `0.003^2`),
/// both five times over: near an integer number of samples per dither
/// cycle the quantization error repeats from cycle to cycle, and the
/// filter must not follow it. Measured on the random gyros (seeds 1-20, 60
/// axes within the oracle's max + 0.5 and RMS + 0.3 pulse) and the
/// `realistic` preset's worst axis (120 s): 1x 55 axes and 1.98 pulses, 5x
/// 57 and 2.22, 10x 58 and 2.42, 20x 58 and 2.66.
const R_QUANT: f64 = 5.0 / 12.0;
const R_REL: f64 = 4.5e-5;

/// The level's variance added at missing periods (a CSV gap: the V/F angle
/// moved by counts that are gone), and the measured samples after it whose
/// level corrections re-anchor `y` instead of entering the bias.
const ANCHOR_VAR: f64 = 1e8;
const ANCHOR_SAMPLES: u32 = 300;

/// A quarter of what a latched span's heal allows beyond the window's
/// two, s (see [`crate::EstimatorConfig::span_heal_periods`]): the level
/// filter settling on the window's phasor once the split's model rows have
/// left it. Measured (`tests/integration/longspan.rs`, spans up to 6 s):
/// the error heals to the fault-free run's at 0.05 s, not at 0.
pub(crate) const SETTLE_S: f64 = 0.1;

/// The passes over the warm-up buffer at convergence alternate forward and
/// backward, at least three and an odd number (the last, forward, one's
/// biases are the buffer's), until they have covered `REPLAY_ENTRIES`
/// entries: a warm start's buffer (one window) left the bias ~2e-3 counts
/// per period off after three passes, ~2 pulses in the angle once live.
const REPLAY_ENTRIES: usize = 12000;

/// The bias path of the reconstruction, after the warm-up.
///
/// **Why not the window's bias.** The window's `x3` is the mean V/F rate
/// not explained by a constant-amplitude sinusoid; its integral is the
/// window mean of the dither angle. A real drive's half-cycles differ in
/// amplitude (a pulsed drive: `(A_h - A_{h+1}) / pi` of angle per cycle),
/// so the dither angle has low-frequency content, which the window's bias
/// takes in and which then stays in the angle (`E = h * d`: 0.6-1.0 pulse
/// RMS, 5 max, on the `realistic` preset against the oracle's 1.5-1.8).
/// The dither angle is zero at its zero crossings whatever the amplitude:
/// that, not its mean, defines the dither-free angle.
///
/// **The filter.** A Kalman filter on the V/F angle `S_k` (counts) with the
/// state `[l, r, A, Q]`: the dither-free angle `l` (the level), the bias
/// `r` (counts per period), the in-phase and quadrature dither amplitudes:
///
/// ```text
/// S_k = l_k + A_k s_k + Q_k q_k + v_k,   s = Re(D^ e^{j p_k}),  q = -Im(D^ e^{j p_k})
/// l_k = l_{k-1} + r m,   r, A, Q random walks,   A jumps at each sign change of s
/// ```
///
/// with `D^ = D / |D|`, `D = c_vf / (1 - e^{-jW})` the V/F's dither angle
/// phasor (the fit's rate phasor integrated) and `p_k` the model phase.
/// The amplitude's freedom (a jump at every crossing, `Q_JUMP`, and a walk,
/// `Q_AMP`) leaves the level to the samples near the crossings when the
/// amplitude moves, and to all of them when it is steady. The state kept is
/// `y = S - l` (bounded: the dither angle) rather than `l`. The bias summed
/// over a sample is the level's increment, `b = r m + K_l nu`, so
/// `sum (vf - b) = y - y_0`: with `a_0 = y_0 - Theta_0`, `Theta + a_0 = y` and every
/// correction of the level enters the angle once.
///
/// **Faults.** A synthetic row (a latched span's split, an implausible
/// counter) is predicted only (its `S` is the model's). Missing periods (a
/// CSV gap) move the V/F angle by counts that are gone: the level's
/// variance grows by `ANCHOR_VAR`, and the next `ANCHOR_SAMPLES` measured
/// samples' level corrections re-anchor `y` without entering the bias.
///
/// **The bias reported** (and handed to fusion's stand-in and a warm
/// start) is the level's slope averaged over `REPORT_TAU_S`, `now` =
/// ZeroLag(`b / m`).
///
/// Invariant: `now` is the bias the output reports (counts per period).
#[derive(Debug, Clone)]
pub(crate) struct Bias {
    /// Dither angle estimate `S - l`, counts.
    y: f64,
    /// Bias `r` (counts per period), amplitudes `A`, `Q` (counts).
    r: f64,
    amp: f64,
    quad: f64,
    /// Covariance of `[l, r, A, Q]`, the upper triangle packed row by row
    /// (`[00, 01, 02, 03, 11, 12, 13, 22, 23, 33]`).
    p: [f64; 10],
    /// The previous measured sample's `s` (0: none).
    prev_s: f64,
    /// Measured samples still re-anchoring `y` after a gap.
    anchor: u32,
    /// Scale of the amplitude's process noise, adapted to the innovations.
    gamma: f64,
    /// The bias at the newest period, counts per period (the output's).
    pub now: f64,
    /// The zero-lag average `now` comes from, and its gain per sample.
    report: Option<ZeroLag>,
    alpha: f64,
}

/// The reported bias's averaging time, s.
const REPORT_TAU_S: f64 = 0.5;

/// The covariance a replay starts from: level and amplitudes unknown, the
/// bias known to ~1e-3 counts per period (the window's estimate).
const P0: [f64; 10] = [1e8, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 1e8, 0.0, 1e8];

impl Bias {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            y: 0.0,
            r: 0.0,
            amp: 0.0,
            quad: 0.0,
            p: P0,
            prev_s: 0.0,
            anchor: 0,
            gamma: 1.0,
            now: 0.0,
            report: None,
            alpha: 1.0 / (REPORT_TAU_S * rate_hz).max(1.0),
        }
    }

    /// The filter before any sample, with this one's reporting gain.
    fn fresh(&self) -> Self {
        Self {
            alpha: self.alpha,
            ..Self::new(1.0)
        }
    }

    /// Forgets everything; the bias reported is `now`.
    pub fn reset(&mut self, now: f64) {
        *self = self.fresh();
        self.r = now;
        self.now = now;
    }

    /// Seeds the bias at `b` (a warm start's).
    pub fn seed(&mut self, b: f64) {
        self.r = b;
        self.now = b;
        self.report = Some(ZeroLag::at(b));
    }

    /// The dither angle estimate `y` (`Theta + a_0`).
    pub fn angle(&self) -> f64 {
        self.y
    }

    /// Averages the bias `b` of a sample of `m` periods into `now`.
    #[inline]
    fn report(&mut self, b: f64, m: f64) {
        let x = if m == 1.0 { b } else { b / m };
        let a = self.alpha;
        self.now = self.report.get_or_insert(ZeroLag::at(x)).step(x, a);
    }

    /// Missing periods before the next sample: the level is unknown again.
    #[inline]
    fn gap(&mut self) {
        self.p[0] += ANCHOR_VAR;
        self.anchor = ANCHOR_SAMPLES;
        self.prev_s = 0.0;
    }

    /// The prediction over a sample of `m` periods with V/F count `vf`,
    /// forward (`dir` = 1) or back (`dir` = -1): `l += dir r m`, `y += dir
    /// (vf - r m)`, `P <- F P F^T + Q_n`. Returns `r m`.
    #[inline]
    fn predict(&mut self, vf: f64, m: f64, dir: f64) -> f64 {
        let rm = self.r * m;
        self.y += dir * (vf - rm);
        let dm = dir * m;
        let p = &mut self.p;
        // F = I + dm e_l e_r^T: row and column l gain dm times r's
        p[0] += dm * (2.0 * p[1] + dm * p[4]);
        p[1] += dm * p[4];
        p[2] += dm * p[5];
        p[3] += dm * p[6];
        let a2 = (self.amp * self.amp).max(1.0);
        p[4] += Q_RATE * m;
        p[7] += Q_AMP * self.gamma * a2 * m;
        p[9] += Q_QUAD * a2 * m;
        rm
    }

    /// The measurement of a sample whose end has `z = D^ e^{jp}` (NaN: not
    /// a measurement): returns the level's correction `K_l nu` (0 while
    /// re-anchoring after a gap, when it goes to `y` only).
    #[inline]
    fn measure(&mut self, z: (f64, f64)) -> f64 {
        if !(z.0.is_finite() && z.1.is_finite()) {
            self.prev_s = 0.0;
            return 0.0;
        }
        let (s, q) = (z.0, -z.1);
        let a2 = (self.amp * self.amp).max(1.0);
        let p = &mut self.p;
        if s * self.prev_s < 0.0 {
            p[7] += Q_JUMP * self.gamma * a2;
        }
        self.prev_s = s;
        // h = [1, 0, s, q]: ph = P h
        let nu = self.y - self.amp * s - self.quad * q;
        let ph = [
            p[0] + p[2] * s + p[3] * q,
            p[1] + p[5] * s + p[6] * q,
            p[2] + p[7] * s + p[8] * q,
            p[3] + p[8] * s + p[9] * q,
        ];
        let sv = ph[0] + ph[2] * s + ph[3] * q + R_QUANT + R_REL * a2;
        // `sv` positive and finite (NaN fails both tests; `1 / sv` is 0
        // only for an infinite `sv`, and positive for every finite
        // positive one): two compares, where `sv.is_finite()` compiles to
        // a classification of the bits
        let inv = 1.0 / sv;
        if !(sv > 0.0 && inv > 0.0) {
            return 0.0;
        }
        if s * s > 0.5 {
            // near the peaks the amplitude dominates the innovation: its
            // normalised square above 1 says the amplitude moves more than
            // the model lets it, below 1 less
            let nis = (nu * nu * inv).min(5.0);
            self.gamma =
                (self.gamma * (1.0 + GAMMA_RATE * (nis - 1.0))).clamp(GAMMA_MIN, GAMMA_MAX);
        }
        let k = ph.map(|v| v * inv);
        let dl = k[0] * nu;
        self.y -= dl;
        self.r += k[1] * nu;
        self.amp += k[2] * nu;
        self.quad += k[3] * nu;
        // P -= k ph^T (symmetric: the upper triangle)
        let p = &mut self.p;
        p[0] -= k[0] * ph[0];
        p[1] -= k[0] * ph[1];
        p[2] -= k[0] * ph[2];
        p[3] -= k[0] * ph[3];
        p[4] -= k[1] * ph[1];
        p[5] -= k[1] * ph[2];
        p[6] -= k[1] * ph[3];
        p[7] -= k[2] * ph[2];
        p[8] -= k[2] * ph[3];
        p[9] -= k[3] * ph[3];
        if self.anchor > 0 {
            self.anchor -= 1;
            0.0
        } else {
            dl
        }
    }

    /// One live sample: `vf` its V/F count over `m` periods, `z` the
    /// dither phasor at its end (NaN: none), `gap` whether periods were
    /// missing before it. Returns the bias summed over the sample (see
    /// [`Bias`]).
    #[inline]
    pub fn live_sum(&mut self, vf: f64, m: f64, z: (f64, f64), gap: bool) -> f64 {
        if gap {
            self.gap();
        }
        let b = self.predict(vf, m, 1.0) + self.measure(z);
        self.report(b, m);
        b
    }

    /// The warm-up's biases: alternating passes over the buffer (forward,
    /// backward, ..., forward) from the level unknown and the bias `r0`, so
    /// that the filter has settled where the last pass starts; that pass
    /// writes each entry's bias sum (`entries[i].bias`) and leaves the
    /// filter as live continues from it ([`Bias::angle`] then the dither
    /// angle at the buffer's end).
    pub fn replay(&mut self, entries: &mut [Entry], r0: f64) {
        *self = self.fresh();
        self.r = r0;
        let passes = (REPLAY_ENTRIES.div_ceil(entries.len().max(1)) | 1).clamp(3, 41);
        for pass in 0..passes {
            self.prev_s = 0.0;
            self.anchor = 0;
            if pass % 2 == 1 {
                // backward: measure at the entry's end, then step back over
                // it (and lose the level across the gap before it)
                for e in entries.iter().rev() {
                    self.measure(e.dither);
                    self.predict(e.vf, f64::from(e.span.max(1)), -1.0);
                    if e.missing > 0 {
                        self.gap();
                    }
                }
                continue;
            }
            let last = pass + 1 == passes;
            self.report = Some(ZeroLag::at(self.r));
            for e in entries.iter_mut() {
                let m = f64::from(e.span.max(1));
                if e.missing > 0 {
                    self.gap();
                }
                let b = self.predict(e.vf, m, 1.0) + self.measure(e.dither);
                if last {
                    e.bias = b;
                    self.report(b, m);
                }
            }
        }
    }
}

/// The V/F dither angle's unit phasor `D / |D|`, `D = c_vf / (1 - e^{-jW})`
/// (the window's rate phasor integrated over a period of `W` rad, `cs =
/// (cos W, sin W)`), or `None` without a dither.
#[inline]
pub(crate) fn angle_phasor(f: &Fitted, cs: (f64, f64)) -> Option<Complex64> {
    let c = Complex64::new(f.x[VF][0], -f.x[VF][1]);
    let d = c / Complex64::new(1.0 - cs.0, cs.1);
    let n = d.norm();
    (n > 0.0 && n.is_finite()).then(|| d / n)
}

/// The V/F dither phasor `D^ e^{jp}` at the model phasor `ph = e^{jp}`
/// (`(re, im)`, NaN without a dither): its real part is the normalised
/// dither angle.
#[inline]
pub(crate) fn phasor_at(f: &Fitted, cs: (f64, f64), ph: (f64, f64)) -> (f64, f64) {
    phasor_with(angle_phasor(f, cs), ph)
}

/// `D^ e^{jp}` for a known `D^` (see [`phasor_at`]).
#[inline]
pub(crate) fn phasor_with(d: Option<Complex64>, ph: (f64, f64)) -> (f64, f64) {
    d.map_or((f64::NAN, f64::NAN), |d| {
        (d.re * ph.0 - d.im * ph.1, d.re * ph.1 + d.im * ph.0)
    })
}
