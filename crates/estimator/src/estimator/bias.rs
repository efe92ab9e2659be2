//! The V/F bias that enters `Theta`: the window's estimate smoothed without
//! lag, and the long average held across CSV gaps.

use super::smooth::ZeroLag;
use super::warmup::Entry;
use crate::fit::Fitted;
use crate::lse::VF;

/// The zero-lag smoother's time constant, s (`alpha = 1 / (BIAS_TAU_S
/// rate)`).
///
/// Why this long: the window's bias estimate `x3` takes in the dither
/// angle's low-frequency content `d` (a pulsed drive's half-cycles of
/// unequal amplitude: `(A_h - A_{h+1}) / pi` per cycle, white up to the
/// dither frequency), and the integrated angle's error is the bias
/// filter applied to it, `E = h * d` (`h` the fit's newest-end weights
/// smoothed by this filter, `sum h = 1`). The 0.25 s window alone passes
/// ~16 Hz of `d`; a longer smoother passes less, until it lags the V/F
/// offset's random walk (`E ~ sigma_rw tau^1.5`). Measured on the
/// `realistic` preset, seeds 1-6, 60 s, worst axis max (the paper gyro's
/// beside it; `examples/ablate.rs`), and a 50-period span's transient (the
/// filter applied to the split's unknown dither; `examples/span_cost.rs`):
///
/// | tau | realistic | paper | 50-period span |
/// |---|---|---|---|
/// | 0.02 s | 6.0 | 1.4 | 1.5 |
/// | 0.1 s | 5.6 | 1.4 | 1.0 |
/// | **0.2 s** | **5.0** | **1.5** | **0.74** |
/// | 0.5 s | 4.8 | 1.9 | 0.42 |
/// | 1 s | 5.4 | 3.0 | 0.41 |
///
/// (pulses). The oracle's on the same realistic runs: 2.05.
pub(crate) const BIAS_TAU_S: f64 = 0.2;

/// The bias path of the reconstruction, after the warm-up.
///
/// Live, the bias summed over a sample's `m` periods is
///
/// ```text
/// b_sum = b_s m + tau_rel x4,   b_s = 2 e1 - e2 (ZeroLag of x3, gain alpha)
/// ```
///
/// with `x3`, `x4` the rectangular window's bias and ramp at its newest
/// period (no causal lag of a drifting bias) and `tau_rel` the ramp summed
/// back over the sample's periods. The zero-lag smoothing (`alpha = 1 /
/// (BIAS_TAU_S rate)`, [`BIAS_TAU_S`]) has unit DC gain and zero group
/// delay at DC (a ramp passes without lag, so the integrated angle keeps
/// its telescoping bound), while the estimate's jitter (the dither's
/// amplitude modulation leaking into the window's bias) is attenuated
/// before it reaches the angle.
///
/// For `hold` samples after missing periods (a CSV gap: the window has a
/// hole) the bias is instead [`LongBias::hold`], extrapolated along its
/// slope, and the smoother is fed that held value. Invariant: `now` is the
/// bias the output reports.
#[derive(Debug, Clone)]
pub(crate) struct Bias {
    /// The zero-lag smoother of the per-period bias (`None` until seeded).
    smooth: Option<ZeroLag>,
    /// Its gain per sample.
    pub alpha: f64,
    /// Zero-lag 1 s average of the smoothed bias, the bias held across CSV
    /// gaps.
    pub long: LongBias,
    /// Samples still to strip with the held bias `long` (a CSV gap less
    /// than a window ago: the window has a hole).
    pub hold: usize,
    /// The bias at the newest period, counts per period (the output's).
    pub now: f64,
}

impl Bias {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            smooth: None,
            alpha: 1.0 / (BIAS_TAU_S * rate_hz),
            long: LongBias::new(rate_hz),
            hold: 0,
            now: 0.0,
        }
    }

    /// Forgets everything but the gains; the bias reported is `now`.
    pub fn reset(&mut self, now: f64) {
        self.smooth = None;
        self.long.reset();
        self.hold = 0;
        self.now = now;
    }

    /// Seeds the smoother at `b` (a warm start's bias: the smoother's
    /// memory is long, and a seed off by `delta` leaves `~0.37 delta tau`
    /// in the integrated angle before it settles).
    pub fn seed(&mut self, b: f64) {
        self.smooth = Some(ZeroLag::at(b));
        self.now = b;
    }

    /// The hold after a gap: a window (while the window holds the gap's
    /// hole its estimates are those of a time-varying filter; the smoother
    /// is fed the held value meanwhile, so it carries none of them when the
    /// hold ends).
    #[inline]
    pub fn hold_len(&self, n: usize) -> usize {
        n
    }

    /// One step of the zero-lag smoother of the per-period bias: returns
    /// the smoothed bias (also `now`).
    #[inline]
    fn smooth(&mut self, x3: f64) -> f64 {
        let a = self.alpha;
        let b = self.smooth.get_or_insert(ZeroLag::at(x3)).step(x3, a);
        self.now = b;
        b
    }

    /// The bias summed over a sample's `m` periods (live, after the
    /// warm-up), `tau_rel` its ramp sum; `periods` the sample's periods
    /// and the missing ones before it, `gap` whether any were missing.
    /// While held, the smoother is fed the held value.
    #[inline]
    pub fn live_sum(&mut self, f: &Fitted, m: f64, tau_rel: f64, periods: u64, gap: bool) -> f64 {
        if self.hold > 0 || gap {
            self.held_sum(m, periods)
        } else {
            let b = self.smooth(f.x[VF][2]);
            self.long.push(b);
            b * m + tau_rel * f.x[VF][3]
        }
    }

    /// The held bias summed over `m` periods (after a gap), the smoother
    /// fed the held value; live and replay alike; out of line (rare).
    #[cold]
    #[inline(never)]
    fn held_sum(&mut self, m: f64, periods: u64) -> f64 {
        let h = self.long.hold(periods);
        self.smooth(h);
        self.now = h;
        h * m
    }

    /// The warm-up's biases as live would have had them, in order
    /// (`entries[i].bias` holds the replayed window's bias sum on entry,
    /// the smoothed or held one on return): the smoother seeded where a
    /// backward pass over the buffer ends (a settled estimate of the first
    /// bias: with its long memory, a seed off by `delta` would leave `~0.37
    /// delta / alpha` in the integrated angle), the holds after each gap as
    /// live, the long average leaving out the first window's (left-edge)
    /// estimates and a plain mean until it spans a second. Leaves the
    /// smoother, the long average and `hold` as live continues from them.
    pub fn replay(&mut self, entries: &mut [Entry], n: usize) {
        let mut back: Option<ZeroLag> = None;
        for e in entries.iter().rev() {
            let b = e.bias / e.span.max(1) as f64;
            back.get_or_insert(ZeroLag::at(b)).step(b, self.alpha);
        }
        self.smooth = back.map(|z| ZeroLag::at(z.value()));
        self.long.reset();
        let mut hold = 0usize;
        for (i, e) in entries.iter_mut().enumerate() {
            let m = e.span.max(1) as f64;
            if e.missing > 0 && self.long.seeded() {
                hold = self.hold_len(n);
            }
            if hold > 0 {
                e.bias = self.held_sum(m, e.missing as u64 + e.span as u64);
                hold -= 1;
            } else {
                let b = self.smooth(e.bias / m);
                e.bias = b * m;
                if i >= n {
                    self.long.push(b);
                }
            }
        }
        self.hold = hold;
    }
}

/// A zero-lag average of the per-period bias over a second, `b = 2 e1 -
/// e2` with `e1 = EMA(b)`, `e2 = EMA(e1)` ([`ZeroLag`]; a plain mean while
/// fewer samples than the horizon were seen), and its slope `(e1 - e2) /
/// tau`: the value the bias is held at, extrapolated along the slope, while
/// a CSV gap's hole is in the window. Holding a long average instead of the
/// window's estimates keeps the dither out of the bias there: the window's
/// own estimate would leak the missing rows' unknown dither (up to its
/// amplitude modulation, ~20 counts per gap) into the angle for good; the
/// hold costs `n` times the average's error (measured: ~0.1 pulse a gap,
/// `examples/gaps_trace.rs`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LongBias {
    z: ZeroLag,
    seen: f64,
    tau: f64,
    inv_tau: f64,
    /// Periods held since the last `push`.
    held: u64,
}

impl LongBias {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            z: ZeroLag::default(),
            seen: 0.0,
            tau: rate_hz.max(1.0),
            inv_tau: 1.0 / rate_hz.max(1.0),
            held: 0,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.tau);
    }

    pub fn seeded(&self) -> bool {
        self.seen > 0.0
    }

    #[inline]
    pub fn push(&mut self, b: f64) {
        let a = if self.seen < self.tau {
            self.seen += 1.0;
            1.0 / self.seen
        } else {
            self.inv_tau
        };
        self.z.step(b, a);
        self.held = 0;
    }

    /// The held bias `periods` further on.
    #[inline]
    pub fn hold(&mut self, periods: u64) -> f64 {
        self.held += periods;
        let slope = if self.seen >= self.tau {
            self.z.slope(self.tau)
        } else {
            0.0
        };
        self.z.value() + slope * self.held as f64
    }
}
