//! The per-axis estimator: recursive windowed LSE on both channels, gain and
//! phase on a long horizon, frequency-locked loop, causal stripping.
//!
//! # Stripping, in RLG counts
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
//! makes `R` carry exactly the gain `G` at the dither frequency and `K` at DC
//! (bias residue and quantisation are not phase-shifted, so they cannot
//! drift). `delta_{-1}, delta_{-2}` are the (unobserved) increments before the
//! segment start, continued backwards by the sinusoid recursion
//! `delta_{k-1} = 2 cos(Omega) delta_k - delta_{k+1}`.
//!
//! The output increment is `dtheta_k = w_rlg (rlg_k - (R_k - R_{k-1}))`, so
//! `sum dtheta = w_rlg (sum rlg - R_k)` **exactly**: no pulse is ever lost,
//! and any later improvement of `K`, `G` or `Theta` corrects the integrated
//! angle at once instead of accumulating (invariant tested by proptest).
//!
//! # Bias without lag or jitter build-up
//!
//! `b_k` is the fitted V/F bias at the newest period (ramp column: no causal
//! lag of a drifting bias), re-estimated every sample so that its jitter
//! telescopes in `Theta`. During warm-up, samples are buffered; at
//! convergence `Theta` is recomputed by replaying the buffer through a
//! rectangular fit at the acquired frequency (first window: left-edge
//! estimates, then causal ones), so warm-up errors do not stay in the angle.

use crate::config::{EstimatorConfig, WindowKind};
use crate::fit::{Fit, Fitted, Row4};
use crate::lse::{RLG, VF};
use crate::osc::Osc;

/// One axis' raw sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisInput {
    /// Sample index at the end of the interval (unwrapped).
    pub seq: u64,
    /// Periods covered by the increments (>= 1).
    pub span: u32,
    /// Periods before this sample whose pulses are lost (CSV gap).
    pub missing: u32,
    /// RLG pulse increment.
    pub rlg: i32,
    /// V/F pulse increment.
    pub vf: i32,
    /// The RLG count cannot be trusted (an increment beyond the physical
    /// maximum: a corrupted or reset counter; `RawSample::untrusted`): the
    /// model's prediction of its periods stands in for it.
    pub rlg_implausible: bool,
    /// The V/F count cannot be trusted: the model's prediction stands in
    /// for it in the fit and in the dither angle.
    pub vf_implausible: bool,
}

impl AxisInput {
    /// Axis `axis` (0, 1, 2) of a raw sample (ICD §3).
    #[inline]
    pub fn from_sample(s: &rlg_wire::RawSample, axis: usize) -> Self {
        Self {
            seq: s.seq,
            span: s.span,
            missing: s.missing,
            rlg: s.rlg[axis],
            vf: s.vf[axis],
            rlg_implausible: s.untrusted(axis).0,
            vf_implausible: s.untrusted(axis).1,
        }
    }
}

/// Estimator state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not yet converged since (re)start.
    Warming,
    /// Converged and healthy: output valid.
    Converged,
    /// Was converged, now unhealthy; stripping continues with frozen gain,
    /// phase and frequency.
    Degraded,
}

/// Why the state is what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// Healthy.
    Ok,
    /// Fewer rows than the window.
    WindowFilling,
    /// Frequency loop and gain average settling.
    Settling,
    /// Both channels lost their dither (dither stopped: lock-in risk).
    DitherLost,
    /// V/F channel lost its dither while the RLG still has it (V/F failed).
    VfLost,
    /// `K` out of the accepted range around nominal.
    GainOutOfRange,
    /// Dither frequency at the tracking limit.
    FrequencyAtLimit,
    /// Window not solvable (singular normal matrix).
    IllConditioned,
    /// Samples were missing (CSV gap) less than a window ago: the window has
    /// a hole, its bias filter is not time-invariant and the integrated
    /// angle may pick up some of the dither's leakage (see ARCHITECTURE.md);
    /// or a latched sample covered more than [`SPAN_VALID_MAX`] periods
    /// less than two windows ago: the window holds model rows for them and
    /// the integrated angle carries a transient of a few pulses until they
    /// have left it (no pulse is lost).
    Gap,
}

impl Reason {
    /// Every reason, in the order of their wire [`code`](Reason::code)s.
    pub const ALL: [Reason; 9] = [
        Reason::Ok,
        Reason::WindowFilling,
        Reason::Settling,
        Reason::DitherLost,
        Reason::VfLost,
        Reason::GainOutOfRange,
        Reason::FrequencyAtLimit,
        Reason::IllConditioned,
        Reason::Gap,
    ];

    /// The reason of a wire code (`None` for a code this version does not know).
    pub fn from_code(code: u8) -> Option<Reason> {
        Reason::ALL.get(usize::from(code)).copied()
    }

    /// Stable code of the reason on the wire (`rlg/axis/*`, `rlg/health`):
    /// 0 ok, 1 window-filling, 2 settling, 3 dither-lost, 4 vf-lost,
    /// 5 gain-out-of-range, 6 frequency-at-limit, 7 ill-conditioned, 8 gap.
    pub fn code(&self) -> u8 {
        match self {
            Reason::Ok => 0,
            Reason::WindowFilling => 1,
            Reason::Settling => 2,
            Reason::DitherLost => 3,
            Reason::VfLost => 4,
            Reason::GainOutOfRange => 5,
            Reason::FrequencyAtLimit => 6,
            Reason::IllConditioned => 7,
            Reason::Gap => 8,
        }
    }

    /// Short lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Reason::Ok => "ok",
            Reason::WindowFilling => "window-filling",
            Reason::Settling => "settling",
            Reason::DitherLost => "dither-lost",
            Reason::VfLost => "vf-lost",
            Reason::GainOutOfRange => "gain-out-of-range",
            Reason::FrequencyAtLimit => "frequency-at-limit",
            Reason::IllConditioned => "ill-conditioned",
            Reason::Gap => "gap",
        }
    }
}

/// Parameters to warm-start from (a restarted worker).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    /// Gain, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag at the dither frequency, rad.
    pub phase_rad: f64,
}

/// Per-sample result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisOutput {
    /// Stripped angle increment, rad.
    pub dtheta_rad: f64,
    /// Stripped increment, RLG counts.
    pub dtheta_counts: f64,
    /// Converged and healthy.
    pub valid: bool,
    /// First sample after a (re)start.
    pub restarted: bool,
    /// State.
    pub state: State,
    /// Reason for the state.
    pub reason: Reason,
    /// Gain `K`, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias at the newest period, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// Estimated V/F phase lag, rad.
    pub phase_rad: f64,
    /// RMS residual of the V/F fit, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude (per-sample increment), counts.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude (per-sample increment), counts.
    pub amp_rlg_counts: f64,
}

/// A sample as processed internally (increments as reals: split samples
/// carry fractional shares).
#[derive(Debug, Clone, Copy)]
struct In {
    seq: u64,
    span: u32,
    missing: u32,
    /// A period of a split or predicted sample: the model's increments
    /// (plus a share of the observed totals), not a measurement of the
    /// dither, so the gain, phase and frequency do not learn from it.
    synthetic: bool,
    /// The RLG count is not data: the output is this case increment
    /// (RLG counts) instead, the rate of the sample before (`rlg` still
    /// feeds the fit).
    hold_case: Option<f64>,
    rlg: f64,
    vf: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    vf: f64,
    rlg: f64,
    span: u32,
    missing: u32,
    bias: f64,
}

/// The per-axis estimator. Allocates only in [`AxisEstimator::new`]; `update`
/// never fails and never allocates.
#[derive(Debug, Clone)]
pub struct AxisEstimator {
    cfg: EstimatorConfig,
    fit: Fit,
    replay_fit: Fit,
    osc: Osc,
    // warm-up buffer
    wbuf: Vec<Entry>,
    wfit_idx: Vec<u32>,
    theta_frozen: f64,
    // gain/phase average
    p_re: f64,
    p_im: f64,
    q: f64,
    g_every: u32,
    g2: (f64, f64),
    g: (f64, f64),
    lam_k: f64,
    // frequency loop
    prev_c: Option<(f64, f64)>,
    mu_f: f64,
    nu_f: f64,
    rho_f: f64,
    omega_lo: f64,
    omega_hi: f64,
    ef_smooth: f64,
    // reconstruction
    theta: f64,
    d_last: f64,
    d_prev: f64,
    corr_off: f64,
    /// Zero-lag double exponential smoothing of the per-period bias,
    /// `b_s = 2 e1 - e2`, `e1 = EMA(b)`, `e2 = EMA(e1)`: unit DC gain and zero
    /// group delay at DC (a ramp passes without lag, so the integrated angle
    /// keeps its telescoping bound), while the estimate's jitter near the
    /// dither frequency (AM leakage) is attenuated ~25x before it reaches the
    /// output.
    bsm: (f64, f64),
    bsm_init: bool,
    bsm_alpha: f64,
    a0: f64,
    k0a0: f64,
    refine: Option<(f64, f64)>,
    r_prev: f64,
    k_gain: f64,
    tap_u: f64,
    tap_v: f64,
    // state
    state: State,
    reason: Reason,
    started: bool,
    period: u64,
    start_period: u64,
    /// Entries the warm-up buffer holds.
    wcap: usize,
    /// Period before the warm-up buffer's first entry (the replay's start).
    wbuf_start: u64,
    restarted: bool,
    warm: Option<WarmStart>,
    /// 1 s averages of the window amplitudes (V/F, RLG) while converged
    /// and healthy, counts.
    amp_avg: (f64, f64),
    /// The healthy RLG dither amplitude: the highest 1 s average since
    /// convergence. It never follows the amplitude down, so a ring-down or
    /// a drive sagging over minutes is seen against the level it fell
    /// from, counts.
    rlg_ref: f64,
    /// Absolute floor of the RLG dither amplitude, `min_dither_fraction`
    /// of the configured peak rate's (`dither_peak_rate_dps`), counts: no
    /// reference moves it.
    rlg_floor: f64,
    /// Consecutive samples with the gain gate closed (K, phase and
    /// frequency held): the V/F's amplitude below `GAIN_GATE` of what `K`
    /// makes of the RLG's.
    gated: usize,
    /// The window's `|c_rlg| / (K |c_vf|)` one window into a closed gate.
    gate_ratio: f64,
    /// Samples still to output not valid (reason settling): the
    /// convergence sample, which carries the warm-up's correction.
    settle_hold: usize,
    /// After a drain of the warm-up buffer: the last two frozen increments
    /// `(delta_{k-1}, delta_k)`.
    frozen_tail: Option<(f64, f64)>,
    /// The last output's case increment per period, RLG counts: what an
    /// implausible RLG count's periods are stripped to.
    case_rate: f64,
    /// The one before `case_rate`.
    case_prev: f64,
    /// Samples still to strip with the held bias `b_long` (a CSV gap less
    /// than a window ago: the window has a hole).
    bias_hold: usize,
    /// Zero-lag 1 s average of the smoothed bias, the bias held across CSV
    /// gaps.
    b_long: LongBias,
    /// Centre of `Theta - M` (the V/F angle less the model's sinusoid),
    /// a one-window average, counts.
    theta_c: f64,
    /// The taps' start constant, taken before the first drain.
    start_corr: f64,
    healthy_run: usize,
    gap_hold: usize,
    last: Fitted,
    bias_now: f64,
    amp: (f64, f64),
}

/// A sample covering up to this many periods (latched counters after lost
/// frames or a driver restart) is split into one-period samples (see
/// `update_split`: about 0.1 us a period, so 2^21 periods, 17 min at 2 kHz,
/// cost 0.2 s once); a longer one is stripped whole with the bias held,
/// left out of the fit.
pub const MAX_SPLIT_PERIODS: u32 = 1 << 21;

/// A latched sample covering more periods than this leaves the axis not
/// valid (reason [`Reason::Gap`]) for two windows: the transient after a
/// span grows with its length (the dither's motion inside it is not
/// observable; measured on the static preset against the same run without
/// the span, worst axis: 0.4 pulse at 10 periods, 0.7 at 30, 1.8 at 50;
/// `examples/span_cost.rs`, `tests/longspan.rs`). Up to this many (a run
/// of up to 50 lost samples and the one that ends it), lost CAN frames keep
/// the axis valid.
pub const SPAN_VALID_MAX: u32 = 51;

/// K, phase and frequency are updated only while the V/F dither amplitude
/// is at least this fraction of what `K` makes of the RLG's
/// (`AxisEstimator::gain_gate`).
const GAIN_GATE: f64 = 0.9;

/// A window whose amplitude ratio `|c_rlg| / |c_vf|` differs from `K` by
/// more than this (relative) leaves the axis not valid (reason settling):
/// `K` error `e` leaves `e` times the dither angle (~100 counts) in the
/// output, so 3 % is ~3 pulses of residual dither.
const GAIN_AGREEMENT: f64 = 0.03;

/// A dither or V/F declared lost below `min_dither_fraction` counts as
/// back only above this multiple of it.
const RECOVER: f64 = 5.0 / 3.0;

/// Samples between refreshes of `K` and the phase taps.
const GAIN_EVERY: u32 = 4;

#[inline]
fn cmul_conj(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 + a.1 * b.1, a.1 * b.0 - a.0 * b.1)
}

impl AxisEstimator {
    /// A cold-started estimator.
    pub fn new(cfg: EstimatorConfig) -> Self {
        let s = &cfg.settings;
        let n = cfg.n_window;
        // the warm-up buffer holds ~10 s at the defaults: a dither building
        // up over seconds and a frequency loop acquiring from its limit
        let wcap =
            ((2.0 * s.converge_s + 4.0 * s.window_s + 6.0) * s.rate_hz).ceil() as usize + 2 * n;
        let mut me = Self {
            fit: Fit::new(s.window, n, s.ramp),
            replay_fit: Fit::new(WindowKind::Rectangular, n, s.ramp),
            osc: Osc::new(cfg.omega0),
            wbuf: Vec::with_capacity(wcap),
            wfit_idx: Vec::with_capacity(wcap),
            theta_frozen: 0.0,
            p_re: 0.0,
            p_im: 0.0,
            q: 0.0,
            g_every: 0,
            g2: (0.0, 0.0),
            g: (0.0, 0.0),
            lam_k: (-cfg.dt_s / s.gain_tau_s).exp(),
            prev_c: None,
            mu_f: 1.0 / (s.freq_tau_s * s.rate_hz),
            nu_f: {
                let wn = 1.0 / (2.0 * 0.7 * s.freq_tau_s);
                wn * wn / (s.rate_hz * s.rate_hz)
            },
            rho_f: 0.0,
            omega_lo: cfg.omega0 * (1.0 - s.max_freq_offset_hz / s.dither_hz),
            omega_hi: cfg.omega0 * (1.0 + s.max_freq_offset_hz / s.dither_hz),
            ef_smooth: 0.0,
            theta: 0.0,
            d_last: 0.0,
            d_prev: 0.0,
            corr_off: 0.0,
            bsm: (0.0, 0.0),
            bsm_init: false,
            bsm_alpha: 1.0 / (0.02 * s.rate_hz),
            a0: 0.0,
            k0a0: 0.0,
            refine: None,
            r_prev: 0.0,
            k_gain: cfg.k_nominal,
            tap_u: 0.0,
            tap_v: 0.0,
            state: State::Warming,
            reason: Reason::WindowFilling,
            started: false,
            period: 0,
            start_period: 0,
            wcap,
            wbuf_start: 0,
            restarted: true,
            warm: None,
            amp_avg: (0.0, 0.0),
            rlg_ref: 0.0,
            rlg_floor: {
                // increments of A sin(p): amplitude 2 sin(Omega/2) A, with
                // A = peak rate / (2 pi f) the angle amplitude
                let a_rad =
                    s.dither_peak_rate_dps.to_radians() / (std::f64::consts::TAU * s.dither_hz);
                s.min_dither_fraction * 2.0 * (0.5 * cfg.omega0).sin() * a_rad / cfg.rlg_pulse_rad
            },
            gated: 0,
            gate_ratio: 0.0,
            settle_hold: 0,
            frozen_tail: None,
            case_rate: 0.0,
            case_prev: 0.0,
            bias_hold: 0,
            b_long: LongBias::new(s.rate_hz),
            theta_c: 0.0,
            start_corr: 0.0,
            healthy_run: 0,
            gap_hold: 0,
            last: Fitted::default(),
            bias_now: 0.0,
            amp: (0.0, 0.0),
            cfg,
        };
        me.restart(None);
        me
    }

    /// The configuration.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// Restarts the estimator, cold (`None`) or from given parameters. The
    /// next output has `restarted` set; the integrated angle stays continuous.
    pub fn restart(&mut self, warm: Option<WarmStart>) {
        let s = &self.cfg.settings;
        self.warm = warm;
        let omega = match warm {
            Some(w) if w.freq_hz.is_finite() => 2.0 * std::f64::consts::PI * w.freq_hz / s.rate_hz,
            _ => self.cfg.omega0,
        };
        self.osc = Osc::new(omega.clamp(self.omega_lo, self.omega_hi));
        self.fit.reset(self.period);
        self.replay_fit.reset(self.period);
        self.wbuf.clear();
        self.wfit_idx.clear();
        self.theta_frozen = 0.0;
        self.p_re = 0.0;
        self.p_im = 0.0;
        self.q = 0.0;
        self.g2 = (0.0, 0.0);
        self.g = (0.0, 0.0);
        self.prev_c = None;
        self.rho_f = 0.0;
        self.ef_smooth = 0.0;
        self.theta = 0.0;
        self.d_last = 0.0;
        self.d_prev = 0.0;
        self.corr_off = 0.0;
        self.bsm_init = false;
        self.b_long.reset();
        self.bias_hold = 0;
        self.a0 = 0.0;
        self.k0a0 = 0.0;
        self.refine = None;
        self.r_prev = 0.0;
        self.k_gain = match warm {
            Some(w) if w.k_gain.is_finite() && w.k_gain > 0.0 => w.k_gain,
            _ => self.cfg.k_nominal,
        };
        self.tap_u = 0.0;
        self.tap_v = 0.0;
        self.state = State::Warming;
        self.reason = Reason::WindowFilling;
        self.started = false;
        self.restarted = true;
        self.amp_avg = (0.0, 0.0);
        self.rlg_ref = 0.0;
        self.gated = 0;
        self.settle_hold = 0;
        self.frozen_tail = None;
        self.start_corr = 0.0;
        self.healthy_run = 0;
        self.bias_now = warm
            .map(|w| w.bias_counts)
            .filter(|b| b.is_finite())
            .unwrap_or(0.0);
    }

    /// The reconstructed dither angle `R_k`, RLG counts: `sum dtheta_counts =
    /// sum rlg - R_k` since the last (re)start.
    pub fn reconstruction_counts(&self) -> f64 {
        self.r_prev
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Builds the row of a sample: advances the oscillator over the missing
    /// periods and the covered ones, summing the covered phasors.
    #[inline]
    fn build_row(osc: &mut Osc, n: usize, end: u64, s: &Entry, rlg: f64) -> Row4 {
        osc.skip(s.missing as u64);
        let (mut hc, mut hs) = (0.0, 0.0);
        for _ in 0..s.span {
            osc.step();
            hc += osc.re;
            hs += osc.im;
        }
        let m = s.span as f64;
        Row4 {
            h: [hc, hs, m, -(m * (m - 1.0) / 2.0) / n as f64],
            end,
            z: [s.vf, rlg],
        }
    }

    /// Updates with one sample and returns the stripped increment.
    ///
    /// Never fails and never panics; an input with `span == 0` is treated
    /// as `span == 1`. Once the window holds a solved fit (the model):
    ///
    /// * an [`implausible`](AxisInput::implausible) sample is replaced by
    ///   the model's prediction of its periods (fit, `Theta` and output
    ///   alike): its counts are not data;
    /// * after missing periods (a CSV gap: their pulses are gone), the
    ///   dither angle is stripped with the bias held for a window (see
    ///   `bias_hold`);
    /// * a latched sample covering `span > 1` periods is split into
    ///   one-period samples ([`Self::update_split`]).
    ///
    /// Before that (the first window of a warm-up), an implausible sample
    /// is skipped (its periods count as missing for the next one), and
    /// spans enter the fit as they are.
    pub fn update(&mut self, input: AxisInput) -> AxisOutput {
        let span = input.span.max(1);
        let modelled = self.started && self.fit.is_full() && self.last.rows > 0;
        let implausible = input.rlg_implausible || input.vf_implausible;
        if implausible && !modelled {
            return self.output_skipped();
        }
        if modelled && (implausible || span > 1) && span <= MAX_SPLIT_PERIODS {
            return self.update_split(input);
        }
        self.update_one(In {
            seq: input.seq,
            span,
            missing: input.missing,
            synthetic: false,
            hold_case: None,
            rlg: input.rlg as f64,
            vf: input.vf as f64,
        })
    }

    /// The output for a sample that was not processed (an implausible one
    /// before the first window: nothing to predict it from): no increment,
    /// not valid, state and parameters as they are. The next sample's `seq`
    /// shows its periods as missing.
    fn output_skipped(&mut self) -> AxisOutput {
        let s = &self.cfg.settings;
        AxisOutput {
            dtheta_rad: 0.0,
            dtheta_counts: 0.0,
            valid: false,
            restarted: std::mem::take(&mut self.restarted),
            state: self.state,
            reason: self.reason,
            k_gain: self.k_gain,
            bias_counts: self.bias_now,
            freq_hz: self.osc.omega() * s.rate_hz / std::f64::consts::TAU,
            phase_rad: self.phase(),
            residual_counts: 0.0,
            amp_vf_counts: self.amp.0,
            amp_rlg_counts: self.amp.1,
        }
    }

    /// The fitted model's increments `x1 cos p + x2 sin p + x3` (V/F, RLG)
    /// of the period whose phasor `osc` holds (the bias held at the newest
    /// fitted value: the ramp is too noisy to extrapolate).
    #[inline]
    fn model_increments(f: &Fitted, osc: &Osc) -> [f64; 2] {
        std::array::from_fn(|c| {
            let x = f.x[c];
            x[0] * osc.re + x[1] * osc.im + x[2]
        })
    }

    /// The model's dither angle (V/F counts) at the period whose phasor
    /// `osc` holds: `M_k = Re(c' e^{j p_k})`, `c' = c / (1 - e^{-j Omega})`
    /// with `c = x1 - j x2` the increments' phasor, so that `M_k - M_{k-1}
    /// = x1 cos p_k + x2 sin p_k` (a sinusoid centred on zero).
    #[inline]
    fn model_angle(f: &Fitted, osc: &Osc) -> f64 {
        let (cw, sw) = osc.cs();
        let (dr, di) = (1.0 - cw, sw);
        let iden = 1.0 / (dr * dr + di * di);
        let (cr, ci) = f.phasor(VF);
        // c / d = c conj(d) / |d|^2
        let (qr, qi) = ((cr * dr + ci * di) * iden, (ci * dr - cr * di) * iden);
        qr * osc.re - qi * osc.im
    }

    /// One step of the zero-lag smoother of the per-period bias (see
    /// `bsm`): returns the smoothed bias.
    #[inline]
    fn smooth_bias(&mut self, x3: f64) -> f64 {
        if !self.bsm_init {
            self.bsm = (x3, x3);
            self.bsm_init = true;
        }
        let a = self.bsm_alpha;
        self.bsm.0 += a * (x3 - self.bsm.0);
        self.bsm.1 += a * (self.bsm.0 - self.bsm.1);
        let b = 2.0 * self.bsm.0 - self.bsm.1;
        self.bias_now = b;
        b
    }

    /// Appends to the warm-up buffer; a full buffer (a warm-up longer
    /// than it holds) first freezes its oldest half: their increments
    /// `vf - b` (with the biases they were stripped with live) leave the
    /// replay and are kept as `theta_frozen`, the taps' start constant and
    /// the last two frozen increments are kept for the replay's start.
    /// `theta` is the live sum over all of them and is not touched: each
    /// pulse counts once.
    fn push_entry(&mut self, e: Entry) {
        // the capacity given at construction (a clone's Vec may have less)
        if self.wbuf.len() >= self.wcap {
            self.freeze_oldest(self.wbuf.len() / 2);
        }
        self.wbuf.push(e);
    }

    /// Freezes the warm-up buffer's oldest `count` entries (see
    /// [`Self::push_entry`]); the replay then starts after them.
    fn freeze_oldest(&mut self, count: usize) {
        let count = count.min(self.wbuf.len());
        if count == 0 {
            return;
        }
        let (cw, _) = self.osc.cs();
        if self.frozen_tail.is_none() {
            self.start_corr = self.warmup_start_corr(cw);
        }
        let (mut d_prev, mut d_last) = self.frozen_tail.unwrap_or((0.0, 0.0));
        let mut frozen = 0.0;
        for x in self.wbuf.drain(..count) {
            let d = x.vf - x.bias;
            frozen += d;
            (d_prev, d_last) = advance_increments(d_prev, d_last, d, x.span, cw);
            self.wbuf_start += x.missing as u64 + x.span as u64;
        }
        self.theta_frozen += frozen;
        self.frozen_tail = Some((d_prev, d_last));
        self.wfit_idx.clear();
    }

    /// The taps' constant for the virtual increments before the warm-up's
    /// first real entry, `-(u delta_{-1} + v delta_{-2})`, continued
    /// backwards by the sinusoid recursion from its first two increments.
    fn warmup_start_corr(&self, cw: f64) -> f64 {
        let mut real = self.wbuf.iter();
        let (Some(e0), Some(e1)) = (real.next(), real.next()) else {
            return 0.0;
        };
        if e0.span != 1 || e1.span != 1 || e1.missing != 0 {
            return 0.0;
        }
        let (d0, d1) = (e0.vf - e0.bias, e1.vf - e1.bias);
        let dm1 = 2.0 * cw * d0 - d1;
        let dm2 = 2.0 * cw * dm1 - d0;
        -(self.tap_u * dm1 + self.tap_v * dm2)
    }

    /// A sample covering `m >= 1` periods, processed as `m` one-period
    /// samples whose increments are the fitted model's prediction
    /// ([`Self::model_increments`]), plus, if the sample's totals are data
    /// (`implausible` not set: latched counters after lost frames), the
    /// remainder `total - sum prediction`, so that their sums equal the
    /// observed totals exactly; no pulse is lost because the outputs are
    /// summed: `sum dtheta = rlg_total - (R_end - R_start)`. An implausible
    /// counter's total is not data: its periods are the prediction alone
    /// (the pulses of a corrupted CSV value are lost; a latched source has
    /// already latched a corrupted frame onto the next one, see
    /// `rlg_source::AssemblerConfig::flag_implausible`).
    ///
    /// The fit keeps its time-invariant window (a hole or a merged row
    /// would make the bias filter time-varying for a window, and its
    /// leakage would no longer telescope in the integrated angle). What the
    /// split cannot know is how the dither moved inside the span (its
    /// amplitude modulation). With the bias filter `b_k = sum_i h_i z_{k-i}`
    /// (`sum h_i = 1`) and `c_j` the running sum of (synthetic - real)
    /// increments (`c = 0` at both ends of the span), the integrated error
    /// moves by `~ K sum_j h_{k-j} c_j` while the span is in the window,
    /// and returns as it leaves. With the remainder in the last period, `c_j`
    /// is minus the dither's deviation from the model's sinusoid, which
    /// averages out over its cycles; spread evenly, `c_j` would carry a ramp
    /// to the deviation at the span's end, whose mean (half of it) does not
    /// (measured: 3-4 pulses of transient for 50 periods, `tests/longspan.rs`).
    fn update_split(&mut self, input: AxisInput) -> AxisOutput {
        let m = input.span.max(1) as usize;
        // a short span (lost frames) is predicted from the current cycle
        // and shaped as a dither's deviation; a long one (a driver
        // restart: the window's worth and more) from the model alone,
        // with the remainder spread evenly, K and the frequency loop
        // running on: measured, this heals a long span's transient
        // (`tests/longspan.rs`), the other shortens a short one's
        let short = input.span <= SPAN_VALID_MAX;
        let mut pred0 = Predictor::new(self);
        if !short {
            pred0.dev0 = 0.0;
        }
        pred0.osc.skip(input.missing as u64);
        // pass 1: the prediction's sums, the remainder and the span's last
        // phasor; pass 2 recomputes them one by one (no buffer: any span up
        // to MAX_SPLIT_PERIODS)
        // an implausible counter's total is not data: its periods are the
        // prediction alone
        let (rem, end_ph) = {
            let mut p = pred0;
            let mut sums = [0.0f64; 2];
            for _ in 0..m {
                let x = p.next();
                sums[0] += x[0];
                sums[1] += x[1];
            }
            let rem = |bad: bool, total: i32, sum: f64| if bad { 0.0 } else { total as f64 - sum };
            (
                [
                    rem(input.vf_implausible, input.vf, sums[0]),
                    rem(input.rlg_implausible, input.rlg, sums[1]),
                ],
                (p.osc.re, p.osc.im),
            )
        };
        // the RLG's remainder is its dither's (K times the V/F's) and the
        // case motion's deviation from the window's mean rate: the former
        // shaped as the V/F's, the latter spread evenly (it is smooth)
        let k = self.k_gain;
        let rlg_case = (rem[1] - k * rem[0]) / m as f64;
        // one V/F count lost, its RLG count sound: the V/F increment that
        // makes the RLG's dither, `K delta_k + u (delta_k - delta_{k-1}) +
        // v (delta_{k-1} - delta_{k-2}) = rlg_k - case`, with the case
        // increment of the sample before (it changes little in a period):
        // far closer than the model's, whose error is the dither's amplitude
        // modulation
        let vf_from_rlg = (m == 1 && input.vf_implausible && !input.rlg_implausible)
            .then(|| {
                let (u, v) = (self.tap_u, self.tap_v);
                // the case increment extrapolated along its slope (vibration)
                let case = 2.0 * self.case_rate - self.case_prev;
                let dr = input.rlg as f64 - case;
                let d = (dr + u * self.d_last - v * (self.d_last - self.d_prev)) / (k + u);
                d + self.bias_now
            })
            .filter(|x| x.is_finite());
        let hold_case = input.rlg_implausible.then_some(self.case_rate);
        let base = input.seq.saturating_sub(m as u64);
        let mut p = pred0;
        let (mut g_prev, mut total) = (0.0, 0.0);
        let mut out = None::<AxisOutput>;
        let mut restarted = false;
        for j in 1..=m {
            let mut x = p.next();
            // the remainder as the expected deviation of a dither whose
            // phasor wandered from the model's over the span, given its
            // value at the end: `g_j = (j/m) cos(p_j - p_m)`, `g_m = 1`
            if short {
                let g = j as f64 / m as f64 * (p.osc.re * end_ph.0 + p.osc.im * end_ph.1);
                x[VF] += rem[0] * (g - g_prev);
                x[RLG] += k * rem[0] * (g - g_prev) + rlg_case;
                g_prev = g;
            } else {
                x[VF] += rem[0] / m as f64;
                x[RLG] += rem[1] / m as f64;
            }
            if let Some(vf) = vf_from_rlg {
                x[VF] = vf;
            }
            let o = self.update_one(In {
                seq: base.saturating_add(j as u64),
                span: 1,
                missing: if j == 1 { input.missing } else { 0 },
                synthetic: short,
                hold_case,
                rlg: x[1],
                vf: x[0],
            });
            total += o.dtheta_counts;
            restarted |= o.restarted;
            out = Some(o);
        }
        let Some(mut o) = out else {
            return self.output_skipped();
        };
        o.dtheta_counts = total;
        o.dtheta_rad = total * self.cfg.rlg_pulse_rad;
        o.restarted = restarted;
        if input.span > SPAN_VALID_MAX {
            self.gap_hold = self.gap_hold.max(2 * self.cfg.n_window);
            o.valid = false;
            if o.state == State::Converged {
                o.reason = Reason::Gap;
            }
        }
        o
    }

    fn update_one(&mut self, input: In) -> AxisOutput {
        let n = self.cfg.n_window;
        let span = input.span.max(1);
        if !self.started {
            self.started = true;
            self.period = input.seq.saturating_sub(span as u64 + input.missing as u64);
            self.start_period = self.period;
            self.wbuf_start = self.period;
            self.fit.reset(self.period);
        }
        // periods since the last sample whose pulses are not in the data
        let mut missing = input.missing as u64;
        let expect = self.period + missing + span as u64;
        if input.seq > expect {
            missing += input.seq - expect;
        }
        let mut entry = Entry {
            vf: input.vf,
            rlg: input.rlg,
            span,
            missing: missing.min(u32::MAX as u64) as u32,
            bias: 0.0,
        };
        let end = self.period + missing + span as u64;
        self.period = end;
        let row = Self::build_row(&mut self.osc, n, end, &entry, input.rlg);
        let m = row.h[2];
        let in_fit = (span as usize) <= (n / 4).max(1);
        // a row in the fit sums the ramp back from its own end (the solution
        // below includes it); a row left out holds the bias: extrapolating
        // the ramp over a long span multiplies its noise by the span
        let tau_rel = if in_fit { row.h[3] } else { 0.0 };
        if in_fit {
            self.fit.push(row);
        }
        let sol = if self.fit.len() > 4 {
            self.fit.solve().ok()
        } else {
            None
        };
        let full = self.fit.is_full();
        // The bias that enters Theta always comes from a rectangular window:
        // with exponential forgetting the live fit (gain, phase, frequency)
        // is exponential, and the rectangular replay window keeps sliding
        // beside it for the bias (see `WindowKind::Exponential`).
        let bias_sol = if self.cfg.settings.window == WindowKind::Exponential
            && self.state != State::Warming
        {
            if in_fit {
                self.replay_fit.push(row);
            }
            if self.replay_fit.is_full() {
                self.replay_fit.solve().ok()
            } else {
                None
            }
        } else {
            sol
        };
        if let (Some(f), true) = (sol, full) {
            self.last = f;
            self.bias_now = f.x[VF][2];
        }
        if let (Some(f), true) = (bias_sol, full) {
            self.bias_now = f.x[VF][2];
        }

        // --- bias-corrected V/F and the segment logic (CSV gaps) ---
        let b_sum = match (bias_sol, full) {
            (Some(f), true) if self.state != State::Warming => {
                // zero-lag smoothing of the per-period bias (see `bsm`)
                let b = self.smooth_bias(f.x[VF][2]);
                if self.bias_hold > 0 || missing > 0 {
                    self.b_long.hold(missing + span as u64) * m
                } else {
                    self.b_long.push(b);
                    b * m + tau_rel * f.x[VF][3]
                }
            }
            (Some(f), true) => f.bias_sum(VF, m, tau_rel),
            // before a cold start's first fit nothing is known of the bias
            // or the dither: the increments count as bias (the replay
            // recomputes them); a warm start has its bias
            _ if self.last.rows == 0 && self.warm.is_none() => entry.vf,
            _ => self.bias_now * m,
        };
        let delta = entry.vf - b_sum;
        let post = self.state != State::Warming;
        let (cw, _) = self.osc.cs();
        if post {
            if let Some((p1, p2)) = self.refine.take() {
                if span == 1 && missing == 0 {
                    // backward recursion from delta_a (the gap sample) and
                    // delta_{a+1} (this one) replaces the forward prediction
                    let da = self.d_last;
                    let dm1 = 2.0 * cw * da - delta;
                    let dm2 = 2.0 * cw * dm1 - da;
                    self.corr_off += self.tap_u * (p1 - dm1) + self.tap_v * (p2 - dm2);
                }
            }
            if missing > 0 {
                // the window has a hole for the next n samples: strip them
                // with the bias held (`bias_hold`); a hole longer than the
                // fit takes rows (n/4) also leaves the axis not valid
                self.bias_hold = n + (3.0 / self.bsm_alpha) as usize;
                if missing as usize > (n / 4).max(1) {
                    self.gap_hold = n;
                }
                // close the segment, open a new one with predicted increments
                self.corr_off += self.tap_u * self.d_last + self.tap_v * self.d_prev;
                let (p1, p2) = if missing as usize <= n {
                    predict(self.d_prev, self.d_last, missing, cw)
                } else {
                    (0.0, 0.0)
                };
                self.corr_off -= self.tap_u * p1 + self.tap_v * p2;
                self.d_last = p1;
                self.d_prev = p2;
                self.refine = Some((p1, p2));
            }
        }
        self.theta += delta;
        (self.d_prev, self.d_last) = advance_increments(self.d_prev, self.d_last, delta, span, cw);
        if self.state != State::Warming
            && self.last.rows > 0
            && self.period.is_multiple_of(u64::from(GAIN_EVERY))
        {
            // centre of the V/F angle's oscillation around the model (see
            // `Predictor`): a half-window average of `Theta - M`, every
            // GAIN_EVERY periods (it changes over windows)
            let a = (2 * GAIN_EVERY) as f64 / n as f64;
            let dm = self.theta - Self::model_angle(&self.last, &self.osc);
            self.theta_c += a * (dm - self.theta_c);
        }
        if self.state == State::Warming {
            entry.bias = b_sum;
            self.push_entry(entry);
        }

        // --- gain, phase, frequency ---
        let periods = (missing + span as u64) as f64;
        if let (Some(f), true) = (sol, full) {
            let cv = f.phasor(VF);
            let cr = f.phasor(RLG);
            self.amp = (
                (cv.0 * cv.0 + cv.1 * cv.1).sqrt(),
                (cr.0 * cr.0 + cr.1 * cr.1).sqrt(),
            );
            let vf_sound = !input.synthetic && self.gain_gate(cv, cr);
            // no dither (yet): nothing to learn K, the phase or the
            // frequency from (a loop running on noise winds up at its limit
            // and takes seconds to come back once the dither is there), and
            // a warm-up starts only once it is there
            let dither = self.amp.1 >= self.rlg_floor;
            if !dither && self.state == State::Warming {
                self.start_period = self.period;
                (self.p_re, self.p_im, self.q, self.g2) = (0.0, 0.0, 0.0, (0.0, 0.0));
                self.ef_smooth = f64::INFINITY;
            }
            let vf_sound = vf_sound && dither;
            if !self.frozen() && vf_sound {
                let lam = if periods == 1.0 {
                    self.lam_k
                } else {
                    self.lam_k.powf(periods)
                };
                let x = cmul_conj(cr, cv);
                if self.q == 0.0 {
                    if let Some(w) = self.warm {
                        // warm start: prior worth one gain time constant
                        let q0 = (cv.0 * cv.0 + cv.1 * cv.1)
                            * self.cfg.settings.gain_tau_s
                            * self.cfg.settings.rate_hz;
                        self.q = q0;
                        self.p_re = w.k_gain * w.phase_rad.cos() * q0;
                        self.p_im = w.k_gain * w.phase_rad.sin() * q0;
                    }
                }
                self.p_re = lam * self.p_re + x.0;
                self.p_im = lam * self.p_im + x.1;
                self.q = lam * self.q + cv.0 * cv.0 + cv.1 * cv.1;
                if self.cfg.settings.track_frequency {
                    if let Some(pc) = self.prev_c {
                        let r = cmul_conj(cv, pc);
                        // rotation per sample is tiny once acquired: atan(y/x) ~ y/x
                        let e = if r.0 > 0.0 && r.1.abs() < 0.05 * r.0 {
                            r.1 / r.0
                        } else {
                            r.1.atan2(r.0)
                        } / periods;
                        // type-2 loop (PI on the frequency error): a drift of
                        // the dither frequency is followed without lag;
                        // 2 zeta w_n = 1/freq_tau_s, zeta = 0.7
                        // anti-windup: at a limit the integrator only moves
                        // back inwards
                        let w0 = self.osc.omega();
                        let rho = self.rho_f + self.nu_f * e * periods;
                        let w_free = w0 + self.mu_f * e + rho * periods;
                        let w = w_free.clamp(self.omega_lo, self.omega_hi);
                        if w == w_free || (w_free > w) != (rho > self.rho_f) {
                            self.rho_f = rho;
                        }
                        self.osc.set_omega(w);
                        let a = 1.0 / (0.05 * self.cfg.settings.rate_hz);
                        if !self.ef_smooth.is_finite() {
                            self.ef_smooth = e;
                        }
                        self.ef_smooth += a * (e - self.ef_smooth);
                    }
                    self.prev_c = Some(cv);
                }
                self.g_every = self.g_every.wrapping_add(1);
                // K and the taps change over seconds: refreshing them every
                // GAIN_EVERY samples keeps three divisions and a square root
                // off most samples (R stays exact: it uses whatever K is current)
                if self.q > 0.0
                    && (self.g_every.is_multiple_of(GAIN_EVERY) || self.g2 == (0.0, 0.0))
                {
                    // G1 = P/Q (|c_vf|^2-weighted EMA of the complex gain);
                    // G = 2 G1 - EMA(G1): zero lag for a gain that drifts
                    // linearly (temperature), same noise horizon
                    let iq = 1.0 / self.q;
                    let g1 = (self.p_re * iq, self.p_im * iq);
                    let a = 1.0 - lam.powi(GAIN_EVERY as i32);
                    if self.g2.0 == 0.0 && self.g2.1 == 0.0 {
                        self.g2 = g1;
                    }
                    self.g2.0 += a * (g1.0 - self.g2.0);
                    self.g2.1 += a * (g1.1 - self.g2.1);
                    let g = (2.0 * g1.0 - self.g2.0, 2.0 * g1.1 - self.g2.1);
                    self.g = g;
                    self.set_gain(g);
                }
            } else {
                // the frequency discriminator compares consecutive windows:
                // after a hold the next phasor starts it anew (the rotation
                // over the hold is not one sample's)
                self.prev_c = None;
            }
        }

        self.step_state(sol.is_some(), full);

        // --- reconstruction and output ---
        let r = if self.state == State::Warming {
            self.k_gain * self.theta
        } else {
            self.k_gain * (self.theta + self.a0) - self.k0a0
                + self.tap_u * self.d_last
                + self.tap_v * self.d_prev
                + self.corr_off
        };
        let dcounts = match input.hold_case {
            Some(c) => c,
            None => input.rlg - (r - self.r_prev),
        };
        self.case_prev = self.case_rate;
        self.case_rate = dcounts / span as f64;
        self.r_prev = r;
        let restarted = std::mem::take(&mut self.restarted);
        self.bias_hold = self.bias_hold.saturating_sub(1);
        let gap = self.gap_hold > 0;
        self.gap_hold = self.gap_hold.saturating_sub(1);
        let settle = self.settle_hold > 0;
        self.settle_hold = self.settle_hold.saturating_sub(1);
        let s = &self.cfg.settings;
        let rows = self.last.rows.max(1) as f64;
        AxisOutput {
            dtheta_rad: dcounts * self.cfg.rlg_pulse_rad,
            dtheta_counts: dcounts,
            valid: self.state == State::Converged && !gap && !settle,
            restarted,
            state: self.state,
            reason: match self.state {
                State::Converged if settle => Reason::Settling,
                State::Converged if gap => Reason::Gap,
                _ => self.reason,
            },
            k_gain: self.k_gain,
            bias_counts: self.bias_now,
            freq_hz: self.osc.omega() * s.rate_hz / std::f64::consts::TAU,
            phase_rad: self.phase(),
            residual_counts: (self.last.rss[VF] / (rows - 4.0).max(1.0)).sqrt(),
            amp_vf_counts: self.amp.0,
            amp_rlg_counts: self.amp.1,
        }
    }

    fn phase(&self) -> f64 {
        if self.q > 0.0 {
            let (x, y) = self.g;
            // the lag is a few degrees: atan(t) = t - t^3/3 + t^5/5 - t^7/7
            // (error < t^9/9 ~ 1e-10 rad for |t| < 0.1), libm only beyond
            let t = if x > 0.0 { y / x } else { f64::INFINITY };
            if t.abs() < 0.1 {
                let t2 = t * t;
                t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 / 7.0)))
            } else {
                y.atan2(x)
            }
        } else {
            self.warm.map(|w| w.phase_rad).unwrap_or(0.0)
        }
    }

    /// Sets `K = |G|` and the two taps `u + v e^{-j Omega} = (G - K)/(1 - e^{-j Omega})`.
    fn set_gain(&mut self, g: (f64, f64)) {
        let k = (g.0 * g.0 + g.1 * g.1).sqrt();
        if !(k.is_finite() && k > 0.0) {
            return;
        }
        self.k_gain = k;
        if !self.cfg.settings.phase_compensation {
            self.tap_u = 0.0;
            self.tap_v = 0.0;
            return;
        }
        (self.tap_u, self.tap_v) = phase_taps(g, k, self.osc.cs());
    }

    /// Gain, phase and frequency are frozen while the data cannot be trusted
    /// (dither or V/F lost, window singular); other degradations keep
    /// estimating so that they can recover.
    fn frozen(&self) -> bool {
        self.state == State::Degraded
            && matches!(
                self.reason,
                Reason::DitherLost | Reason::VfLost | Reason::IllConditioned
            )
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
    /// ([`Self::reseed_gain`]) and the gate opens.
    fn gain_gate(&mut self, cv: (f64, f64), cr: (f64, f64)) -> bool {
        let (av, ar) = self.amp;
        if self.frozen() {
            self.gated = 0;
            return false;
        }
        if self.state == State::Warming || av <= 0.0 {
            self.gated = 0;
            return true;
        }
        let ratio = ar / (av * self.k_gain);
        if ratio <= 1.0 / GAIN_GATE {
            self.gated = 0;
            return true;
        }
        let n = self.cfg.n_window;
        self.gated += 1;
        if self.gated == n {
            self.gate_ratio = ratio;
        } else if self.gated >= 2 * n {
            if (ratio / self.gate_ratio - 1.0).abs() < 0.02 && ar >= GAIN_GATE * self.rlg_ref {
                self.reseed_gain(cv, cr);
                self.gated = 0;
                return true;
            }
            // not steady yet: judge the next window
            self.gated = n;
            self.gate_ratio = ratio;
        }
        false
    }

    /// Restarts the gain/phase average `G = P / Q` from one window
    /// (`P = n c_rlg c_vf*`, `Q = n |c_vf|^2`) and its zero-lag second
    /// stage from `G`: after a step of the V/F's gain, `K` is the new ratio
    /// at once instead of after the average's settling (seconds).
    fn reseed_gain(&mut self, cv: (f64, f64), cr: (f64, f64)) {
        let w = self.cfg.n_window as f64;
        let x = cmul_conj(cr, cv);
        self.p_re = w * x.0;
        self.p_im = w * x.1;
        self.q = w * (cv.0 * cv.0 + cv.1 * cv.1);
        let g1 = (self.p_re / self.q, self.p_im / self.q);
        self.g2 = g1;
        self.g = g1;
        self.set_gain(g1);
    }

    /// The axis' health (for a converged or degraded axis), in order:
    /// the window not solvable; the RLG dither amplitude below
    /// `min_dither_fraction` of its healthy level ([`Self::rlg_ref`]) or
    /// below the absolute floor from the configured peak rate (dither
    /// lost: lock-in ahead, whatever the V/F says); the V/F carrying less
    /// than `min_dither_fraction` of the dither the RLG shows (`K |c_vf| <
    /// f |c_rlg|`: V/F lost); `K` out of range; the frequency at its limit;
    /// `K` not describing the window (`| |c_rlg| / (K |c_vf|) - 1 | >
    /// GAIN_AGREEMENT`: the gain average still settling after a change).
    fn health(&self, solved: bool) -> Reason {
        let s = &self.cfg.settings;
        if !solved {
            return Reason::IllConditioned;
        }
        let (av, ar) = self.amp;
        // hysteresis: a lost dither or V/F is back at RECOVER times the
        // threshold, not at the threshold it hovers around while dying
        let lost = |r: Reason| self.state == State::Degraded && self.reason == r;
        let f = s.min_dither_fraction;
        let fd = if lost(Reason::DitherLost) {
            RECOVER * f
        } else {
            f
        };
        let floor = self.rlg_floor * fd / f.max(f64::MIN_POSITIVE);
        if ar < fd * self.rlg_ref || ar < floor {
            return Reason::DitherLost;
        }
        let fv = if lost(Reason::VfLost) { RECOVER * f } else { f };
        if av * self.k_gain < fv * ar {
            return Reason::VfLost;
        }
        let kn = self.cfg.k_nominal;
        if !((1.0 - s.max_gain_error) * kn..=(1.0 + s.max_gain_error) * kn).contains(&self.k_gain) {
            return Reason::GainOutOfRange;
        }
        let w = self.osc.omega();
        if s.track_frequency && (w <= self.omega_lo || w >= self.omega_hi) {
            return Reason::FrequencyAtLimit;
        }
        // |ar / (av K) - 1| > GAIN_AGREEMENT, without a division
        if (ar - av * self.k_gain).abs() > GAIN_AGREEMENT * av * self.k_gain {
            return Reason::Settling;
        }
        Reason::Ok
    }

    fn step_state(&mut self, solved: bool, full: bool) {
        let s = &self.cfg.settings;
        let n = self.cfg.n_window;
        match self.state {
            State::Warming => {
                if !full {
                    self.reason = Reason::WindowFilling;
                    return;
                }
                let elapsed = (self.period - self.start_period) as f64 / s.rate_hz;
                let ef_hz = self.ef_smooth.abs() * s.rate_hz / std::f64::consts::TAU;
                // no convergence on a dither that is not there (yet): the
                // RLG's amplitude above the floor from the configured peak
                let dither = self.amp.1 >= self.rlg_floor;
                let ready = if self.warm.is_some() {
                    solved && dither
                } else {
                    solved
                        && self.wbuf.len() >= 2 * n
                        && elapsed >= s.converge_s
                        && dither
                        && (!s.track_frequency || ef_hz < 0.01)
                };
                if !ready {
                    self.reason = Reason::Settling;
                    return;
                }
                self.converge();
            }
            State::Converged => {
                // the healthy level: 1 s averages, seeded at the first
                // converged sample; the RLG's highest average is the
                // reference (never lowered while the axis lives)
                let a = 1.0 / s.rate_hz;
                if self.amp_avg.1 == 0.0 {
                    self.amp_avg = self.amp;
                } else {
                    self.amp_avg.0 += a * (self.amp.0 - self.amp_avg.0);
                    self.amp_avg.1 += a * (self.amp.1 - self.amp_avg.1);
                }
                self.rlg_ref = self.rlg_ref.max(self.amp_avg.1);
                let h = self.health(solved);
                if h != Reason::Ok {
                    self.state = State::Degraded;
                    self.reason = h;
                    self.healthy_run = 0;
                }
            }
            State::Degraded => {
                let h = self.health(solved);
                if h == Reason::Ok {
                    self.healthy_run += 1;
                    if self.healthy_run >= n {
                        self.state = State::Converged;
                        self.reason = Reason::Ok;
                        self.prev_c = None;
                    }
                } else {
                    self.healthy_run = 0;
                    self.reason = h;
                }
            }
        }
    }

    /// Declares convergence: recomputes `Theta` over the warm-up (cold
    /// start), anchors the segment start and fixes the start constants.
    ///
    /// With `a_k` the absolute V/F dither angle (zero mean, V/F counts),
    /// `Theta_k = a_k - a_0` and the RLG dither angle since the start is
    /// `K_k a_k - K_0 a_0`, so `R_k = K_k (Theta_k + a_0) - K_0 a_0`: a gain that
    /// drifts after the start does not scale the start offset. `a_0 = -mean
    /// Theta` over the warm-up (the dither angle averages to zero over cycles).
    fn converge(&mut self) {
        let n = self.cfg.n_window;
        let (cw, _) = self.osc.cs();
        if self.warm.is_none() {
            // replay at the acquired frequency: left-edge bias for
            // the first window's rows, causal bias for the rest
            let omega = self.osc.omega();
            let mut osc = Osc::new(omega);
            let (start, a) = (self.wbuf_start, self.bsm_alpha);
            let wbuf = &mut self.wbuf;
            replay(
                &mut self.replay_fit,
                &mut osc,
                wbuf,
                &mut self.wfit_idx,
                start,
                n,
                |e| [e.vf, e.rlg],
                |e, f, m, tau, _| {
                    e.bias = f.bias_sum(VF, m, tau);
                },
            );
            // continue live from the replayed window (same bias estimator on
            // both sides of the junction, no rows from before the frequency
            // was acquired), in the replay's phase reference
            if self.replay_fit.is_full() {
                self.fit
                    .copy_from(&self.replay_fit, self.cfg.settings.window);
                self.osc = osc;
                self.prev_c = None;
            }
            // the same zero-lag smoothing as live, in sample order; the live
            // smoother continues from this state
            if let Some(st) = dema_in_order(
                self.wbuf
                    .iter_mut()
                    .map(|e| (e.span.max(1) as f64, &mut e.bias)),
                a,
            ) {
                self.bsm = st;
                self.bsm_init = true;
            }
            // the bias hold after each gap, as live (see `bias_hold`); the
            // long average leaves out the first window's (left-edge)
            // estimates and is a plain mean until it spans a second
            let mut hold = 0usize;
            self.b_long.reset();
            for (i, e) in self.wbuf.iter_mut().enumerate() {
                let m = e.span.max(1) as f64;
                if e.missing > 0 && self.b_long.seeded() {
                    hold = n + (3.0 / self.bsm_alpha) as usize;
                }
                if hold > 0 {
                    e.bias = self.b_long.hold(e.missing as u64 + e.span as u64) * m;
                    hold -= 1;
                } else if i >= n {
                    self.b_long.push(e.bias / m);
                }
            }
            self.bias_hold = hold;
        }
        // Theta in order, its mean, the segment constants: the virtual
        // increments before the start and around every gap of the warm-up
        // (backward recursion from the two increments after it), with the
        // taps of now
        let (u, v) = (self.tap_u, self.tap_v);
        let len = self.wbuf.len();
        // a drained buffer continues the frozen part's increments and keeps
        // the start constant taken before the first drain
        let drained = self.frozen_tail.is_some();
        let mut theta = self.theta_frozen;
        let (mut sum_theta, mut count) = (0.0, 0usize);
        let (mut d_prev, mut d_last) = self.frozen_tail.unwrap_or((0.0, 0.0));
        let mut corr = if drained { self.start_corr } else { 0.0 };
        let mut first = !drained;
        for i in 0..len {
            let e = self.wbuf[i];
            let d = e.vf - e.bias;
            if first || e.missing > 0 {
                if !first {
                    corr += u * d_last + v * d_prev;
                }
                let next = self
                    .wbuf
                    .get(i + 1)
                    .filter(|x| x.missing == 0 && x.span == 1);
                let (v1, v2) = match next {
                    Some(x) if e.span == 1 => {
                        let d1 = x.vf - x.bias;
                        let dm1 = 2.0 * cw * d - d1;
                        (dm1, 2.0 * cw * dm1 - d)
                    }
                    _ if !first && e.missing as usize <= n => {
                        predict(d_prev, d_last, e.missing as u64, cw)
                    }
                    _ => (0.0, 0.0),
                };
                corr -= u * v1 + v * v2;
                d_last = v1;
                d_prev = v2;
                first = false;
            }
            theta += d;
            sum_theta += theta;
            count += 1;
            (d_prev, d_last) = advance_increments(d_prev, d_last, d, e.span, cw);
        }
        if self.warm.is_none() {
            self.theta = theta;
            self.d_last = d_last;
            self.d_prev = d_prev;
        }
        self.a0 = if count > 0 {
            -sum_theta / count as f64
        } else {
            0.0
        };
        self.k0a0 = self.k_gain * self.a0;
        self.corr_off = corr;
        self.theta_frozen = 0.0;
        self.frozen_tail = None;
        self.start_corr = 0.0;
        self.refine = None;
        self.wbuf.clear();
        self.wfit_idx.clear();
        // the model the next span or gap is predicted from: the live fit
        // now holds the replayed window in the replay's phase reference
        if let Ok(f) = self.fit.solve() {
            self.last = f;
        }
        self.state = State::Converged;
        self.reason = Reason::Ok;
        // this sample carries the warm-up's correction of the angle (the
        // replayed Theta): it is not valid, the next one is
        self.settle_hold = 1;
    }
}

/// A zero-lag average of the per-period bias over a second, `b = 2 e1 -
/// e2` with `e1 = EMA(b)`, `e2 = EMA(e1)` (a plain mean while fewer samples
/// than the horizon were seen), and its slope `(e1 - e2) / tau`: the value
/// the bias is held at, extrapolated along the slope, while a CSV gap's
/// hole is in the window. Holding a long average instead of the window's
/// estimates keeps the dither out of the bias there: the window's own
/// estimate would leak the missing rows' unknown dither (up to its
/// amplitude modulation, ~20 counts per gap) into the angle for good; the
/// hold costs `n` times the average's error (measured: ~0.1 pulse a gap,
/// `examples/gaps_trace.rs`).
#[derive(Debug, Clone, Copy)]
struct LongBias {
    e1: f64,
    e2: f64,
    seen: f64,
    tau: f64,
    inv_tau: f64,
    /// Periods held since the last `push`.
    held: u64,
}

impl LongBias {
    fn new(rate_hz: f64) -> Self {
        Self {
            e1: 0.0,
            e2: 0.0,
            seen: 0.0,
            tau: rate_hz.max(1.0),
            inv_tau: 1.0 / rate_hz.max(1.0),
            held: 0,
        }
    }

    fn reset(&mut self) {
        *self = Self::new(self.tau);
    }

    fn seeded(&self) -> bool {
        self.seen > 0.0
    }

    #[inline]
    fn push(&mut self, b: f64) {
        let a = if self.seen < self.tau {
            self.seen += 1.0;
            1.0 / self.seen
        } else {
            self.inv_tau
        };
        self.e1 += a * (b - self.e1);
        self.e2 += a * (self.e1 - self.e2);
        self.held = 0;
    }

    /// The held bias `periods` further on.
    #[inline]
    fn hold(&mut self, periods: u64) -> f64 {
        self.held += periods;
        let slope = if self.seen >= self.tau {
            (self.e1 - self.e2) / self.tau
        } else {
            0.0
        };
        2.0 * self.e1 - self.e2 + slope * self.held as f64
    }
}

/// The model's prediction of the periods after the last sample (a split
/// span, a CSV gap's model rows, an implausible sample): the fitted
/// model's increments `x1 cos p + x2 sin p + x3`
/// ([`AxisEstimator::model_increments`]) from the model's sinusoid, centred
/// on zero, plus, on the V/F channel, the real angle's deviation from it at
/// the start, faded out over a quarter dither cycle.
///
/// Why: the synthetic periods' V/F increments feed the bias filter, and the
/// integrated angle's transient is the filter applied to the running
/// (synthetic - real) angle difference `c_j`. The model alone starts off the
/// real angle by the current cycle's deviation (its amplitude against the
/// window's mean: up to 20 % of ~100 counts), which stays in `c` as a mean
/// for the whole span; continuing the local oscillation instead carries the
/// current cycle's amplitude into later cycles, which the drive draws anew.
/// Starting on the real angle and joining the model's centred sinusoid
/// within the cycle leaves `c` the later cycles' deviations, which average
/// out (measured on the static preset, a 50-period span: 1.8 / 0.7 / 0.9
/// pulses against the same run without it, from 3.8 / 2.4 / 2.8 with an
/// even share of the remainder on the model alone).
#[derive(Debug, Clone, Copy)]
struct Predictor {
    f: Fitted,
    osc: Osc,
    /// `(Theta - M) - centre` at the start, V/F counts.
    dev0: f64,
    /// `K`: the RLG's dither deviates as the V/F's, times `K`.
    k: f64,
    /// Periods over which `dev0` fades to zero.
    fade: f64,
    /// Periods predicted so far.
    j: f64,
}

impl Predictor {
    fn new(e: &AxisEstimator) -> Self {
        let f = e.last;
        let dev0 = if e.state == State::Warming {
            0.0
        } else {
            (e.theta - AxisEstimator::model_angle(&f, &e.osc)) - e.theta_c
        };
        let omega = e.osc.omega().max(1e-9);
        Self {
            f,
            osc: e.osc,
            dev0,
            k: e.k_gain,
            fade: (0.25 * std::f64::consts::TAU / omega).ceil().max(1.0),
            j: 0.0,
        }
    }

    /// The next period's increments `[vf, rlg]`.
    #[inline]
    fn next(&mut self) -> [f64; 2] {
        self.osc.step();
        let mut x = AxisEstimator::model_increments(&self.f, &self.osc);
        let fade = |j: f64| (1.0 - j / self.fade).max(0.0);
        let d = self.dev0 * (fade(self.j + 1.0) - fade(self.j));
        x[VF] += d;
        x[RLG] += self.k * d;
        self.j += 1.0;
        x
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

/// Replays the warm-up buffer through `rf` (emptied first) at the oscillator
/// `osc`, observations `z(entry)` on the two channels. `put(entry, fit, m,
/// tau_sum, causal)` receives, once per entry, the solved window that
/// estimates it: the window where it is the oldest row for the first window's
/// rows (left edge), the window it ends otherwise (causal).
#[allow(clippy::too_many_arguments)]
fn replay(
    rf: &mut Fit,
    osc: &mut Osc,
    wbuf: &mut [Entry],
    idx: &mut Vec<u32>,
    start: u64,
    n: usize,
    z: impl Fn(&Entry) -> [f64; 2],
    mut put: impl FnMut(&mut Entry, &Fitted, f64, f64, bool),
) {
    rf.reset(start);
    idx.clear();
    let mut period = start;
    let mut assigned = 0usize;
    let mut last: Option<Fitted> = None;
    for i in 0..wbuf.len() {
        let e = wbuf[i];
        period += e.missing as u64 + e.span as u64;
        let zz = z(&e);
        let mut row = AxisEstimator::build_row(osc, n, period, &e, zz[1]);
        row.z = zz;
        let in_fit = (e.span as usize) <= (n / 4).max(1);
        if in_fit {
            rf.push(row);
            idx.push(i as u32);
        }
        let sol = if rf.is_full() { rf.solve().ok() } else { None };
        if let Some(f) = sol {
            last = Some(f);
            if idx.len() >= n || !in_fit {
                put(&mut wbuf[i], &f, row.h[2], row.h[3], true);
            }
            if assigned + 1 < n && idx.len() >= n {
                let j = idx[idx.len() - n] as usize;
                if let Some((tau, m)) = rf.oldest_tau_m() {
                    put(&mut wbuf[j], &f, m, tau, false);
                }
                assigned += 1;
            }
        } else if let (false, Some(f)) = (in_fit, last) {
            put(&mut wbuf[i], &f, e.span as f64, 0.0, true);
        }
    }
}

/// Zero-lag double exponential smoothing (`2 e1 - e2`) of per-period values
/// `(m, &mut sum over m periods)` in order, in place; returns the final state.
fn dema_in_order<'a>(
    items: impl Iterator<Item = (f64, &'a mut f64)>,
    a: f64,
) -> Option<(f64, f64)> {
    let mut st: Option<(f64, f64)> = None;
    for (m, v) in items {
        let b = *v / m;
        let (e1, e2) = st.unwrap_or((b, b));
        let e1 = e1 + a * (b - e1);
        let e2 = e2 + a * (e1 - e2);
        st = Some((e1, e2));
        *v = (2.0 * e1 - e2) * m;
    }
    st
}

#[cfg(test)]
mod tests {
    use super::Reason;

    #[test]
    fn reason_codes_round_trip() {
        for (k, r) in Reason::ALL.iter().enumerate() {
            assert_eq!(usize::from(r.code()), k);
            assert_eq!(Reason::from_code(r.code()), Some(*r));
        }
        assert_eq!(Reason::from_code(9), None);
    }
}
