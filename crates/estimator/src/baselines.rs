//! Baseline methods, kept beside the estimator for comparison and tests.
//!
//! All take the same [`AxisInput`] and return stripped increments in RLG
//! counts through [`AxisStripper`]:
//!
//! * [`PaperLse`]: the paper as published (eq. 9-12): fixed nominal
//!   frequency, regressor `[cos, sin, 1]`, rectangular window, per-sample
//!   `K = A_rlg / A_vf` from the same window, `rlg - K (vf - x3)` per sample.
//! * [`StdRatio`]: eq. (1): `K = STD(rlg)/STD(vf)` over the first 30 s, no bias
//!   compensation: `rlg - K vf`.
//! * [`Differentiation`]: the paper's reference \[8\]: the V/F is differenced
//!   (a constant bias vanishes) and the 90 deg shift undone by a two-tap
//!   filter exact at the nominal dither frequency; `K` by STD ratio.
//! * [`Trapping`]: RLG summed over whole dither cycles (between upward zero
//!   crossings of the V/F dither angle, interpolated), emitted once per cycle.
//! * [`OracleStrip`]: the estimator's reconstruction fed with the true gain,
//!   bias and phase lag (from a simulator's truth): the floor any estimator
//!   can reach on that data.

use crate::config::{EstimatorConfig, WindowKind};
use crate::estimator::{phase_taps, AxisEstimator, AxisInput};
use crate::fit::Fit;
use crate::lse::{RLG, VF};
use crate::osc::Osc;

/// One stripped increment from any method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stripped {
    /// Stripped increment, RLG counts.
    pub dtheta_counts: f64,
    /// The method considers its output valid.
    pub valid: bool,
}

/// A stripping method for one axis.
pub trait AxisStripper {
    /// Consumes one sample, returns its stripped increment.
    fn strip(&mut self, input: AxisInput) -> Stripped;
}

impl AxisStripper for AxisEstimator {
    fn strip(&mut self, input: AxisInput) -> Stripped {
        let o = self.update(input);
        Stripped {
            dtheta_counts: o.dtheta_counts,
            valid: o.valid,
        }
    }
}

/// The paper's method as published (see the module docs).
#[derive(Debug, Clone)]
pub struct PaperLse {
    fit: Fit,
    osc: Osc,
    period: u64,
    k_nominal: f64,
}

impl PaperLse {
    /// With the window of `cfg` and its nominal dither frequency.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        Self {
            fit: Fit::new(WindowKind::Rectangular, cfg.n_window, false),
            osc: Osc::new(cfg.omega0),
            period: 0,
            k_nominal: cfg.k_nominal,
        }
    }
}

impl AxisStripper for PaperLse {
    fn strip(&mut self, s: AxisInput) -> Stripped {
        let span = s.span.max(1);
        self.osc.skip(s.missing as u64);
        let (mut hc, mut hs) = (0.0, 0.0);
        for _ in 0..span {
            self.osc.step();
            hc += self.osc.re;
            hs += self.osc.im;
        }
        self.period = s.seq;
        let m = span as f64;
        self.fit.push(crate::fit::Row4 {
            h: [hc, hs, m, 0.0],
            end: s.seq,
            z: [s.vf as f64, s.rlg as f64],
        });
        let (k, b, valid) = match (self.fit.is_full(), self.fit.solve()) {
            (true, Ok(f)) => {
                let (a, bb) = f.phasor(VF);
                let (c, d) = f.phasor(RLG);
                let av = (a * a + bb * bb).sqrt();
                let ar = (c * c + d * d).sqrt();
                if av > 0.0 {
                    (ar / av, f.x[VF][2], true)
                } else {
                    (self.k_nominal, 0.0, false)
                }
            }
            _ => (self.k_nominal, 0.0, false),
        };
        Stripped {
            dtheta_counts: s.rlg as f64 - k * (s.vf as f64 - b * m),
            valid,
        }
    }
}

/// Running mean and variance (Welford).
#[derive(Debug, Clone, Copy, Default)]
struct Welford {
    n: f64,
    mean: f64,
    m2: f64,
}

impl Welford {
    fn push(&mut self, x: f64) {
        self.n += 1.0;
        let d = x - self.mean;
        self.mean += d / self.n;
        self.m2 += d * (x - self.mean);
    }
    fn std(&self) -> f64 {
        if self.n > 1.0 {
            (self.m2 / (self.n - 1.0)).sqrt()
        } else {
            0.0
        }
    }
}

/// Eq. (1): STD-ratio gain over a calibration time, no bias compensation.
#[derive(Debug, Clone)]
pub struct StdRatio {
    rlg: Welford,
    vf: Welford,
    calib_samples: f64,
    k: f64,
}

impl StdRatio {
    /// Calibrates over the first `calib_s` seconds (the paper: 30 s static).
    pub fn new(cfg: &EstimatorConfig, calib_s: f64) -> Self {
        Self {
            rlg: Welford::default(),
            vf: Welford::default(),
            calib_samples: calib_s * cfg.settings.rate_hz,
            k: cfg.k_nominal,
        }
    }
}

impl AxisStripper for StdRatio {
    fn strip(&mut self, s: AxisInput) -> Stripped {
        if self.rlg.n < self.calib_samples {
            self.rlg.push(s.rlg as f64);
            self.vf.push(s.vf as f64);
            if self.vf.std() > 0.0 {
                self.k = self.rlg.std() / self.vf.std();
            }
        }
        Stripped {
            dtheta_counts: s.rlg as f64 - self.k * s.vf as f64,
            valid: self.rlg.n >= self.calib_samples,
        }
    }
}

/// Reference \[8\]: differenced V/F, 90 deg shift undone at the nominal frequency.
#[derive(Debug, Clone)]
pub struct Differentiation {
    a: f64,
    b: f64,
    prev_vf: Option<f64>,
    prev_d: f64,
    rlg: Welford,
    rec: Welford,
    calib_samples: f64,
    k: f64,
}

impl Differentiation {
    /// Two taps `a + b e^{-j W} = 1/(1 - e^{-j W})` at the nominal `W`.
    pub fn new(cfg: &EstimatorConfig, calib_s: f64) -> Self {
        let w = cfg.omega0;
        // 1/(1 - e^{-jW}) = 1/2 + j cot(W/2)/2
        let (tr, ti) = (0.5, 0.5 / (w / 2.0).tan());
        let b = -ti / w.sin();
        let a = tr - b * w.cos();
        Self {
            a,
            b,
            prev_vf: None,
            prev_d: 0.0,
            rlg: Welford::default(),
            rec: Welford::default(),
            calib_samples: calib_s * cfg.settings.rate_hz,
            k: cfg.k_nominal,
        }
    }
}

impl AxisStripper for Differentiation {
    fn strip(&mut self, s: AxisInput) -> Stripped {
        let vf = s.vf as f64;
        let d = vf - self.prev_vf.unwrap_or(vf);
        self.prev_vf = Some(vf);
        let rec = self.a * d + self.b * self.prev_d;
        self.prev_d = d;
        if self.rlg.n < self.calib_samples {
            self.rlg.push(s.rlg as f64);
            self.rec.push(rec);
            if self.rec.std() > 0.0 {
                self.k = self.rlg.std() / self.rec.std();
            }
        }
        Stripped {
            dtheta_counts: s.rlg as f64 - self.k * rec,
            valid: self.rlg.n >= self.calib_samples,
        }
    }
}

/// Trapping: RLG summed between upward zero crossings of the dither angle.
///
/// The dither angle is the V/F cumulative count with its mean rate removed
/// (a running mean of the V/F increments over `~0.1 s`) and a leaky
/// integrator (`~0.1 s`) against wander. At a crossing between samples
/// `k-1` and `k` (fraction `a` of the interval) the trapped cumulative angle
/// is `S_{k-1} + a rlg_k`; its difference from the previous crossing is
/// emitted at sample `k`, zero elsewhere.
#[derive(Debug, Clone)]
pub struct Trapping {
    mean_vf: f64,
    alpha_mean: f64,
    leak: f64,
    y: f64,
    s: f64,
    trapped: f64,
    emitted: f64,
    started: bool,
    crossings: u64,
    fraction: f64,
}

impl Trapping {
    /// With time constants of `0.1 s` at the configured rate.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let n = 0.1 * cfg.settings.rate_hz;
        Self {
            mean_vf: 0.0,
            alpha_mean: 1.0 / n,
            leak: 1.0 - 1.0 / n,
            y: 0.0,
            s: 0.0,
            trapped: 0.0,
            emitted: 0.0,
            started: false,
            crossings: 0,
            fraction: 0.0,
        }
    }

    /// Trapped cumulative angle at the last crossing, RLG counts.
    pub fn trapped_counts(&self) -> f64 {
        self.trapped
    }

    /// Crossings seen.
    pub fn crossings(&self) -> u64 {
        self.crossings
    }

    /// Where in its sample the last crossing fell: `a` in `S_{k-1} + a rlg_k`.
    pub fn crossing_fraction(&self) -> f64 {
        self.fraction
    }
}

impl AxisStripper for Trapping {
    fn strip(&mut self, s: AxisInput) -> Stripped {
        let vf = s.vf as f64;
        let rlg = s.rlg as f64;
        if !self.started {
            self.started = true;
            self.mean_vf = vf;
        }
        self.mean_vf += self.alpha_mean * (vf - self.mean_vf);
        let y_prev = self.y;
        self.y = self.leak * self.y + (vf - self.mean_vf);
        let s_prev = self.s;
        self.s += rlg;
        if y_prev < 0.0 && self.y >= 0.0 && self.crossings < u64::MAX {
            let a = -y_prev / (self.y - y_prev);
            self.trapped = s_prev + a * rlg;
            self.fraction = a;
            self.crossings += 1;
        }
        let out = self.trapped - self.emitted;
        self.emitted = self.trapped;
        Stripped {
            dtheta_counts: out,
            valid: self.crossings > 1,
        }
    }
}

/// Truth parameters of one sample for [`OracleStrip`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueParams {
    /// True gain, RLG counts per V/F count.
    pub k_gain: f64,
    /// True V/F bias over this sample's interval, V/F counts.
    pub bias_counts: f64,
    /// True V/F phase lag at the dither frequency, rad.
    pub phase_rad: f64,
    /// True dither frequency, Hz.
    pub freq_hz: f64,
}

/// The reconstruction of [`AxisEstimator`] with true parameters.
#[derive(Debug, Clone)]
pub struct OracleStrip {
    rate_hz: f64,
    theta: f64,
    theta_sum: f64,
    a0: Option<(f64, f64)>,
    corr0: Option<f64>,
    d: [f64; 2],
    first: [f64; 2],
    n: u64,
    r_prev: f64,
    /// Segment constants of the phase taps across CSV gaps (as
    /// `AxisEstimator`'s: the virtual increments around each gap).
    corr_gap: f64,
    refine: Option<(f64, f64)>,
}

impl OracleStrip {
    /// At the configured sample rate.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        Self {
            rate_hz: cfg.settings.rate_hz,
            theta: 0.0,
            theta_sum: 0.0,
            a0: None,
            corr0: None,
            d: [0.0; 2],
            first: [0.0; 2],
            n: 0,
            r_prev: 0.0,
            corr_gap: 0.0,
            refine: None,
        }
    }

    /// Strips one sample with its true parameters. Across a CSV gap
    /// (`missing > 0`) the phase taps' increments are bridged as
    /// `AxisEstimator` bridges them: forward prediction over the gap, then
    /// the backward recursion from the two increments after it.
    pub fn strip_with(&mut self, s: AxisInput, p: TrueParams) -> Stripped {
        let w = std::f64::consts::TAU * p.freq_hz / self.rate_hz;
        let (cw, sw) = (w.cos(), w.sin());
        let delta = s.vf as f64 - p.bias_counts * s.span.max(1) as f64;
        let g = (p.k_gain * p.phase_rad.cos(), p.k_gain * p.phase_rad.sin());
        let k = p.k_gain;
        let (u, v) = phase_taps(g, k, (cw, sw));
        if self.n >= 2 {
            if let Some((p1, p2)) = self.refine.take() {
                if s.span <= 1 && s.missing == 0 {
                    let da = self.d[1];
                    let dm1 = 2.0 * cw * da - delta;
                    let dm2 = 2.0 * cw * dm1 - da;
                    self.corr_gap += u * (p1 - dm1) + v * (p2 - dm2);
                }
            }
            if s.missing > 0 {
                self.corr_gap += u * self.d[1] + v * self.d[0];
                let (p1, p2) =
                    crate::estimator::predict(self.d[0], self.d[1], s.missing as u64, cw);
                self.corr_gap -= u * p1 + v * p2;
                self.d = [p2, p1];
                self.refine = Some((p1, p2));
            }
        }
        self.theta += delta;
        self.d = [self.d[1], delta];
        if self.n < 2 {
            self.first[self.n as usize] = delta;
        }
        self.n += 1;
        // the start constants: a_0 = -mean Theta over the first second,
        // taken with the gain and taps of that time (see AxisEstimator::converge)
        self.theta_sum += self.theta;
        if self.a0.is_none() && self.n as f64 >= self.rate_hz {
            let a0 = -self.theta_sum / self.n as f64;
            self.a0 = Some((a0, k * a0));
        }
        if self.corr0.is_none() && self.n >= 2 {
            let dm1 = 2.0 * cw * self.first[0] - self.first[1];
            let dm2 = 2.0 * cw * dm1 - self.first[0];
            self.corr0 = Some(u * dm1 + v * dm2);
        }
        let (a0, k0a0) = self.a0.unwrap_or((0.0, 0.0));
        let r = k * (self.theta + a0) - k0a0 + u * self.d[1] + v * self.d[0]
            - self.corr0.unwrap_or(0.0)
            + self.corr_gap;
        let out = s.rlg as f64 - (r - self.r_prev);
        self.r_prev = r;
        Stripped {
            dtheta_counts: out,
            valid: true,
        }
    }
}
