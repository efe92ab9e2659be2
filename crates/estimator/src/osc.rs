//! The model dither oscillator: phasor `e^{j p_k}` of the period ending at k.

/// Phasor of the model dither phase, advanced one period at a time.
///
/// Invariant: `re^2 + im^2 = 1` (renormalised every step) and
/// `(cw, sw) = (cos omega, sin omega)` to rounding.
#[derive(Debug, Clone, Copy)]
pub struct Osc {
    /// `cos p`.
    pub re: f64,
    /// `sin p`.
    pub im: f64,
    omega: f64,
    cw: f64,
    sw: f64,
    steps: u32,
}

impl Osc {
    /// Phase 0, advance `omega` rad per period.
    pub fn new(omega: f64) -> Self {
        Self {
            re: 1.0,
            im: 0.0,
            omega,
            cw: omega.cos(),
            sw: omega.sin(),
            steps: 0,
        }
    }

    /// Phase advance per period, rad.
    #[inline]
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// `(cos omega, sin omega)`.
    #[inline]
    pub fn cs(&self) -> (f64, f64) {
        (self.cw, self.sw)
    }

    /// Sets the advance per period. Small changes rotate `(cw, sw)` to first
    /// order and renormalise (no trig per sample); every 256th change
    /// recomputes them exactly, so the first-order error cannot accumulate.
    #[inline]
    pub fn set_omega(&mut self, omega: f64) {
        let e = omega - self.omega;
        self.omega = omega;
        self.steps = self.steps.wrapping_add(1);
        if e.abs() < 1e-4 && !self.steps.is_multiple_of(256) {
            let (c, s) = (self.cw - e * self.sw, self.sw + e * self.cw);
            let g = 1.5 - 0.5 * (c * c + s * s);
            self.cw = c * g;
            self.sw = s * g;
        } else {
            self.exact();
        }
    }

    /// `(cw, sw)` recomputed from `omega` (every 256th change, or a large
    /// one): out of line, so that the per-sample path keeps its registers
    /// across the libm call it does not make.
    #[cold]
    #[inline(never)]
    fn exact(&mut self) {
        self.cw = self.omega.cos();
        self.sw = self.omega.sin();
    }

    /// Advances one period.
    #[inline]
    pub fn step(&mut self) {
        let re = self.re * self.cw - self.im * self.sw;
        let im = self.re * self.sw + self.im * self.cw;
        let g = 1.5 - 0.5 * (re * re + im * im);
        self.re = re * g;
        self.im = im * g;
    }

    /// Advances `n` periods (exact rotation for long skips).
    pub fn skip(&mut self, n: u64) {
        if n <= 32 {
            for _ in 0..n {
                self.step();
            }
        } else {
            let a = (self.omega * (n % (1u64 << 52)) as f64).rem_euclid(std::f64::consts::TAU);
            let (s, c) = a.sin_cos();
            let re = self.re * c - self.im * s;
            let im = self.re * s + self.im * c;
            self.re = re;
            self.im = im;
        }
    }
}
