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
/// increments `delta_k = vf_k - b span_k`. From [`FrozenStrip::take_over`]
/// on, the bias is the worker's last reported one, held: the estimator
/// reports its level filter's slope averaged without lag over 0.5 s (the
/// level's own jitter averaged away, a drifting bias followed to the end).
/// Measured against a fit of the worker's effective cumulative bias over
/// its last 2 s (`tests/e2e/fusion_faults.rs`, a 1 s death on z): 2.16
/// pulses, against 3.40 with the fit's slope at its end and 3.79 with a
/// line's (1.30 without the fault). [`FrozenStrip::strip`] then returns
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
/// Allocates nothing; `observe` and `strip` are a few flops.
#[derive(Debug, Clone)]
pub struct FrozenStrip {
    rate_hz: f64,
    omega0: f64,
    params: WarmStart,
    b: f64,
    cw: f64,
    /// `K`, the taps, `Theta`, the last two increments, `c`, `R_{k-1}`.
    recon: Recon,
    active: bool,
}

impl FrozenStrip {
    /// With the nominal parameters of `cfg` (zero bias, no phase lag) until
    /// [`FrozenStrip::set_params`].
    pub fn new(cfg: &EstimatorConfig) -> Self {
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
            cw: cfg.omega0.cos(),
            recon: Recon::new(cfg.k_nominal),
            active: false,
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

    /// The bias standing in now, counts per period.
    pub fn bias(&self) -> f64 {
        self.b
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
        let delta = s.vf as f64 - self.b * f64::from(span);
        self.recon.advance(delta, span, self.cw);
        delta
    }

    /// Follows a sample the worker stripped.
    #[inline]
    pub fn observe(&mut self, s: AxisInput) {
        if self.active {
            return;
        }
        self.advance(&s);
    }

    /// Stands in from the next sample on (no-op when already standing in).
    pub fn take_over(&mut self) {
        if self.active {
            return;
        }
        self.b = self.params.bias_counts;
        self.active = true;
        self.recon.theta = 0.0;
        self.recon.corr = 0.0;
        self.recon.r_prev = self.recon.phase_term();
    }

    /// Hands the axis back to the worker (its next sample is the worker's):
    /// No-op when not standing in.
    pub fn release(&mut self) {
        if !self.active {
            return;
        }
        self.active = false;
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
