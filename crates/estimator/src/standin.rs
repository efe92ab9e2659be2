//! Stripping beside the estimator: fusion's stand-in for a late or dead
//! worker ([`FrozenStrip`]) and the live integrity check against trapping
//! ([`Integrity`]).

use crate::baselines::{AxisStripper, Trapping};
use crate::config::EstimatorConfig;
use crate::estimator::recon::Recon;
use crate::estimator::{AxisInput, WarmStart};

/// Strips one axis with frozen parameters (`K`, phase lag, frequency and
/// the bias trajectory), the reconstruction of [`crate::AxisEstimator`]
/// without the fit.
///
/// While the worker strips the axis, [`FrozenStrip::observe`] follows every
/// sample with the worker's output, keeping the last two bias-corrected V/F
/// increments `delta_k = vf_k - b span_k` and the worker's *effective* bias:
/// the worker's reconstruction is `R_k = sum rlg - sum dtheta` (its telescoped
/// output), so `E_k = V_k - R_k / K` (`V` the cumulative V/F count) is the
/// cumulative bias the worker removed, plus a constant and a small ripple at
/// the dither frequency (the phase taps). From [`FrozenStrip::take_over`] on,
/// the bias is the quadratic least-squares fit of `E` over the last
/// [`BIAS_HISTORY_S`] seconds, continued: `b_k = dE/dk` at the end of the
/// history plus its curvature times the periods since (a drifting bias is
/// followed, not held; the fit averages the quantization and the ripple
/// away). [`FrozenStrip::strip`] then returns
///
/// `dtheta_k = rlg_k - (R_k - R_{k-1})`, `R_k = K Theta_k + u delta_k + v delta_{k-1} + c`,
///
/// with `Theta_k` the sum of `delta` since the take-over, `(u, v)` the phase
/// taps of `G = K e^{j phi}` ([`crate::phase_taps`]) and `c` the segment
/// constants of lost periods (the increments across them predicted by the
/// sinusoid recursion, as the estimator does): the estimator's
/// reconstruction type (`estimator::recon::Recon`), in its un-anchored form
/// `Recon::angle` (no warm-up start offset: `Theta` starts at the take-over,
/// `R_{j-1}` is the worker's phase term), predicting across at most 4 s of
/// lost periods (the estimator: a window) and without the estimator's
/// backward refinement of a gap's prediction. Invariant: the sum of the outputs
/// since the take-over is `sum rlg - (R_k - R_{j-1})`, with
/// `R_{j-1} = u delta_{j-1} + v delta_{j-2}` the worker's own phase term at the hand-over, so the
/// integrated angle continues the worker's without a step; it departs from
/// the worker's only by the extrapolation error of the bias.
///
/// Allocates only in `new`; `observe` and `strip` are a few flops, the fit
/// runs once per take-over over the history ring.
#[derive(Debug, Clone)]
pub struct FrozenStrip {
    rate_hz: f64,
    omega0: f64,
    params: WarmStart,
    b: f64,
    beta: f64,
    cw: f64,
    /// `K`, the taps, `Theta`, the last two increments, `c`, `R_{k-1}`.
    recon: Recon,
    active: bool,
    // the worker's effective bias
    period: u64,
    v_sum: f64,
    r_worker: f64,
    hist: Vec<(u64, f64)>,
    head: usize,
    filled: bool,
}

/// History of the worker's effective bias fitted at a take-over, s.
pub const BIAS_HISTORY_S: f64 = 2.0;

impl FrozenStrip {
    /// With the nominal parameters of `cfg` (zero bias, no phase lag) until
    /// [`FrozenStrip::set_params`].
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let cap = (BIAS_HISTORY_S * cfg.settings.rate_hz).ceil().max(16.0) as usize;
        let mut me = Self {
            rate_hz: cfg.settings.rate_hz,
            omega0: cfg.omega0,
            params: WarmStart {
                k_gain: cfg.k_nominal,
                bias_counts: 0.0,
                freq_hz: cfg.settings.dither_hz,
                phase_rad: 0.0,
            },
            b: 0.0,
            beta: 0.0,
            cw: cfg.omega0.cos(),
            recon: Recon::new(cfg.k_nominal),
            active: false,
            period: 0,
            v_sum: 0.0,
            r_worker: 0.0,
            hist: vec![(0, 0.0); cap],
            head: 0,
            filled: false,
        };
        let p = me.params;
        me.set_params(p);
        me
    }

    /// Freezes these parameters (a worker's last healthy output). Ignored
    /// while standing in and for non-finite or non-positive gains.
    pub fn set_params(&mut self, p: WarmStart) {
        let usable = p.k_gain.is_finite()
            && p.k_gain > 0.0
            && p.bias_counts.is_finite()
            && p.phase_rad.is_finite();
        if self.active || !usable {
            return;
        }
        let omega = if p.freq_hz.is_finite() && p.freq_hz > 0.0 && p.freq_hz < self.rate_hz / 2.0 {
            std::f64::consts::TAU * p.freq_hz / self.rate_hz
        } else {
            self.omega0
        };
        let (cw, sw) = (omega.cos(), omega.sin());
        let g = (p.k_gain * p.phase_rad.cos(), p.k_gain * p.phase_rad.sin());
        self.recon.set_taps(g, p.k_gain, Some((cw, sw)));
        self.cw = cw;
        self.recon.k = p.k_gain;
        self.b = p.bias_counts;
        self.params = p;
    }

    /// The frozen parameters (the bias: the worker's last reported).
    pub fn params(&self) -> WarmStart {
        self.params
    }

    /// The bias standing in now, counts per period, and its drift per period.
    pub fn bias(&self) -> (f64, f64) {
        (self.b, self.beta)
    }

    /// Standing in.
    pub fn active(&self) -> bool {
        self.active
    }

    /// The bias-corrected increments of a sample, predicting across lost
    /// periods first; returns the sample's `delta`.
    #[inline]
    fn advance(&mut self, s: &AxisInput) -> f64 {
        let span = s.span.max(1);
        if s.missing > 0 {
            // standing in: close the segment and open one with predicted
            // increments; following: the increments only
            self.recon.open_segment(
                u64::from(s.missing),
                4 * self.rate_hz as u64,
                self.cw,
                self.active,
            );
        }
        let m = span as f64;
        // the bias over this sample's periods: level plus drift at their middle
        let b = if self.active {
            let mid = (s.missing as f64 + (m + 1.0) / 2.0).max(0.0);
            let b = self.b + self.beta * mid;
            self.b += self.beta * (s.missing as f64 + m);
            b
        } else {
            self.b
        };
        let delta = s.vf as f64 - b * m;
        self.recon.advance(delta, span, self.cw);
        delta
    }

    /// Follows a sample the worker stripped to `worker_dtheta_counts`.
    #[inline]
    pub fn observe(&mut self, s: AxisInput, worker_dtheta_counts: f64) {
        if self.active {
            return;
        }
        self.advance(&s);
        self.period = s.seq;
        self.v_sum += s.vf as f64;
        self.r_worker += s.rlg as f64 - worker_dtheta_counts;
        self.hist[self.head] = (s.seq, self.v_sum - self.r_worker / self.recon.k);
        self.head += 1;
        if self.head == self.hist.len() {
            self.head = 0;
            self.filled = true;
        }
    }

    /// The quadratic fit of the effective-bias history: `(b, beta)` at its
    /// newest period, `None` with less than a second of history.
    fn fit_bias(&self) -> Option<(f64, f64)> {
        let n = if self.filled {
            self.hist.len()
        } else {
            self.head
        };
        if (n as f64) < self.rate_hz.min(n as f64 + 1.0) || n < 16 {
            return None;
        }
        let t_end = self.period as f64;
        let scale = n as f64;
        let (mut s, mut r) = ([0.0f64; 5], [0.0f64; 3]);
        let e0 = self.hist[(self.head + self.hist.len() - 1) % self.hist.len()].1;
        for &(p, e) in self.hist.iter().take(n) {
            let x = (p as f64 - t_end) / scale;
            let y = e - e0;
            let mut xp = 1.0;
            for (j, sj) in s.iter_mut().enumerate() {
                *sj += xp;
                if j < 3 {
                    r[j] += xp * y;
                }
                xp *= x;
            }
        }
        let m = nalgebra::Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
        let c = m
            .cholesky()?
            .solve(&nalgebra::Vector3::new(r[0], r[1], r[2]));
        // E = c0 + c1 x + c2 x^2, x = (p - t_end)/scale: dE/dp at p = t_end
        let (b, beta) = (c[1] / scale, 2.0 * c[2] / (scale * scale));
        (b.is_finite() && beta.is_finite()).then_some((b, beta))
    }

    /// Stands in from the next sample on (no-op when already standing in).
    pub fn take_over(&mut self) {
        if self.active {
            return;
        }
        (self.b, self.beta) = self.fit_bias().unwrap_or((self.params.bias_counts, 0.0));
        self.active = true;
        self.recon.theta = 0.0;
        self.recon.corr = 0.0;
        self.recon.r_prev = self.recon.phase_term();
    }

    /// Hands the axis back to the worker (its next sample is the worker's):
    /// the effective-bias history starts anew. No-op when not standing in.
    pub fn release(&mut self) {
        if !self.active {
            return;
        }
        self.active = false;
        self.head = 0;
        self.filled = false;
        self.v_sum = 0.0;
        self.r_worker = 0.0;
    }

    /// Strips one sample (standing in), RLG counts. Not standing in, it
    /// takes over first.
    #[inline]
    pub fn strip(&mut self, s: AxisInput) -> f64 {
        self.take_over();
        let delta = self.advance(&s);
        self.recon.theta += delta;
        let r = self.recon.angle();
        self.recon.strip(s.rlg as f64, r)
    }
}

/// Stripped against trapped, continuously: the paper's validation (its Figs.
/// 3-4) as a live integrity check.
///
/// At every upward zero crossing `c` of the V/F dither angle (found by
/// [`Trapping`], interpolated within its sample, fraction `a`)
///
/// `D_c = (S_{k-1} + a dtheta_k) - T_c`,
///
/// `S` the cumulative stripped angle (what a consumer integrates), `T_c` the
/// trapped angle (RLG summed to the crossing). Both count the case rotation
/// alike; at whole dither cycles the trapped angle carries no dither, so `D`
/// moves only with the stripped angle's own error: a lost pulse, a wrong
/// bias (drift), a phase error. A wrong `K` is invisible here (its residue is
/// zero at the crossings) and shows in the residual dither instead.
///
/// The first second of crossings is skipped (the detector's own start-up:
/// a check started mid-stream, by a restarted fusion, begins at an arbitrary
/// dither phase). `D` is quantized to ~1 pulse per crossing: it is smoothed by an EMA over
/// `tau_s` of crossings and referenced once, after the stripped output has
/// been valid without a break over `settle_s` of crossings (the average
/// starting at the first of them); the check reports the smoothed
/// `D` minus that reference, in RLG pulses. Never re-referenced (a stand-in,
/// a restart or a gap must not hide a step).
#[derive(Debug, Clone)]
pub struct Integrity {
    trap: Trapping,
    s: f64,
    ema: f64,
    alpha: f64,
    crossings: u64,
    valid_crossings: u64,
    settle: u64,
    detector_settle: u64,
    reference: Option<f64>,
    worst: f64,
}

impl Integrity {
    /// Smoothing over `tau_s`, reference after `settle_s` of valid output.
    pub fn new(cfg: &EstimatorConfig, tau_s: f64, settle_s: f64) -> Self {
        let f = cfg.settings.dither_hz;
        Self {
            trap: Trapping::new(cfg),
            s: 0.0,
            ema: 0.0,
            alpha: 1.0 / (tau_s * f).max(1.0),
            crossings: 0,
            valid_crossings: 0,
            settle: (settle_s * f).ceil() as u64,
            detector_settle: f.ceil() as u64,
            reference: None,
            worst: 0.0,
        }
    }

    /// One sample: the raw input and the stripped increment published for it
    /// (RLG counts), valid or not.
    #[inline]
    pub fn update(&mut self, input: AxisInput, dtheta_counts: f64, valid: bool) {
        let c0 = self.trap.crossings();
        self.trap.strip(input);
        let s_prev = self.s;
        self.s += dtheta_counts;
        if self.trap.crossings() == c0 {
            return;
        }
        let d = s_prev + self.trap.crossing_fraction() * dtheta_counts - self.trap.trapped_counts();
        self.crossings += 1;
        if self.crossings <= self.detector_settle {
            // the crossing detector's own start-up (its running mean and
            // leaky integrator settle over ~0.1 s): not yet comparable
            return;
        }
        if self.reference.is_none() {
            // before the reference the average runs over valid output only,
            // from its first valid crossing (the warm-up's steps stay out)
            if !valid {
                self.valid_crossings = 0;
                return;
            }
            self.valid_crossings += 1;
            if self.valid_crossings == 1 {
                self.ema = d;
            }
        }
        self.ema += self.alpha * (d - self.ema);
        match self.reference {
            None if self.valid_crossings >= self.settle => self.reference = Some(self.ema),
            Some(r) => self.worst = self.worst.max((self.ema - r).abs()),
            None => {}
        }
    }

    /// Smoothed stripped-minus-trapped difference since the reference, RLG
    /// pulses (`None` before the reference).
    pub fn error_pulses(&self) -> Option<f64> {
        self.reference.map(|r| self.ema - r)
    }

    /// Largest `|error|` since the reference, RLG pulses.
    pub fn worst_pulses(&self) -> f64 {
        self.worst
    }

    /// Dither cycles seen (stops growing when the dither or V/F stops).
    pub fn crossings(&self) -> u64 {
        self.crossings
    }
}
