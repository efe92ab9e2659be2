//! The per-axis estimator: recursive windowed LSE on both channels, gain and
//! phase on a long horizon, frequency-locked loop, causal stripping.
//!
//! [`AxisEstimator`] orchestrates named parts, each in its own module with
//! the equation it implements and the invariant it keeps:
//!
//! * `io`: the public inputs and outputs ([`AxisInput`], [`AxisOutput`],
//!   [`State`], [`Reason`], [`WarmStart`]);
//! * the sliding fits ([`crate::fit`], [`crate::lse`]) and the model
//!   oscillator ([`crate::osc`]);
//! * `recon`: the reconstruction `R_k` of the dither angle in RLG counts and
//!   the stripped output `dtheta_k = rlg_k - (R_k - R_{k-1})` (shared with
//!   [`crate::FrozenStrip`]);
//! * `bias`: the V/F bias that enters `Theta` (a Kalman filter of the
//!   dither-free V/F angle, measured at the dither's zero crossings);
//!   `smooth`: the one zero-lag smoother;
//! * `gain`: the complex gain `G` (`K = |G|`, the phase lag), its gate and
//!   reseed;
//! * `freq`: the frequency-locked loop;
//! * `warmup`: the warm-up buffer and its replay at convergence;
//! * `span`: the span splitter and the model's prediction;
//! * `health`: the dither floor and reference, the state machine and its
//!   reasons.
//!
//! # Bias without lag or jitter build-up
//!
//! `b_k` is the fitted V/F bias at the newest period (ramp column: no causal
//! lag of a drifting bias), re-estimated every sample so that its jitter
//! telescopes in `Theta`. During warm-up, samples are buffered; at
//! convergence `Theta` is recomputed by replaying the buffer through a
//! rectangular fit at the acquired frequency (first window: left-edge
//! estimates, then causal ones), so warm-up errors do not stay in the angle.

mod bias;
mod freq;
mod gain;
mod health;
mod io;
pub(crate) mod recon;
mod smooth;
mod span;
mod warmup;

use num_complex::Complex64;

use crate::config::{EstimatorConfig, WindowKind};
use crate::fit::{Fit, Fitted, Row4};
use crate::lse::{count_f64, RLG, VF};
use crate::osc::Osc;
use bias::Bias;
pub(crate) use bias::SETTLE_S;
use freq::FreqLoop;
use gain::{GainTracker, Gate, GateView, GAIN_EVERY};
use health::{Health, Seen};
pub use io::{AxisInput, AxisOutput, Reason, State, WarmStart};
pub use recon::phase_taps;
pub(crate) use recon::predict;
use recon::Recon;
use span::SpanState;
use warmup::{Entry, Warmup};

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

/// The per-axis estimator. Allocates only in [`AxisEstimator::new`]; `update`
/// never fails and never allocates.
#[derive(Debug, Clone)]
pub struct AxisEstimator {
    cfg: EstimatorConfig,
    /// The live fit (gain, phase, frequency; and the bias, rectangular).
    fit: Fit,
    /// The rectangular fit of the warm-up's replay, and of the bias beside
    /// an exponential live fit.
    replay_fit: Fit,
    /// The model oscillator, `e^{j p_k}`.
    osc: Osc,
    /// The complex gain `G`, `K` and the phase.
    gain: GainTracker,
    /// The frequency-locked loop.
    freq: FreqLoop,
    /// The reconstruction `R_k`: `K`, taps, `Theta`, segment constants.
    recon: Recon,
    /// The bias that enters `Theta`.
    bias: Bias,
    /// The warm-up buffer.
    warmup: Warmup,
    /// The span splitter's state.
    split: SpanState,
    /// State, reason, dither references, output holds.
    health: Health,
    started: bool,
    period: u64,
    start_period: u64,
    restarted: bool,
    warm: Option<WarmStart>,
    /// The last solved full window (the model).
    last: Fitted,
    /// The window's amplitudes `(|c_vf|, |c_rlg|)`, counts.
    amp: (f64, f64),
    /// The V/F dither angle's unit phasor from the last window (see
    /// `bias::angle_phasor`).
    dhat: Option<Complex64>,
    /// Periods since the live fit was last solved (and the gain, the
    /// frequency and the health learned from it), see [`SOLVE_EVERY`].
    since: u64,
    /// The output's `(freq_hz, residual_counts)`, from the oscillator's
    /// frequency and the last solution: both change only where the fit is
    /// solved (and at a restart), so they are computed there
    /// ([`Self::refresh_report`]), not per output.
    report: (f64, f64),
}

/// After the warm-up, the live fit is solved, and the gain, phase,
/// frequency and health learn from the solution, once this many periods
/// have passed since the last solve (every sample while warming). Every
/// other part runs every sample: the fit's sums, the level filter, `Theta`
/// and the output, so no pulse is treated differently.
///
/// The parameters move over seconds (gain and frequency time constants
/// 2 s and 0.5 s at the defaults; consecutive windows of 500 rows share
/// all but the newest), so every 8th solution carries what every one
/// does: each learning step stands for the `m` periods since the last
/// (the gain average's decay `lam^m`, the frequency loop's drift over
/// `m`; as evidence, up to `SOLVE_EVERY` of them, [`evidence`]: the gain
/// average's weight, the loop's proportional step, the gate's and the
/// health's counts and averages), and the health check sees a change 4 ms
/// later at 2 kHz. Measured on the random
/// gyros (seeds 1-20, the worst excess over the oracle's max; bound 0.5
/// pulse): every period 0.45, every 4th 0.45, every 8th 0.45, every 16th
/// 0.58 (seed 14 z: 3.40 pulses against the oracle's 2.82). Between
/// solves the fit's sums wait for the next one (`push_row`,
/// [`crate::lse::SlidingFit::push_deferred`]); the instructions this saves
/// are in `benches/README.md`.
pub(crate) const SOLVE_EVERY: u64 = 8;

/// The periods a learning step over `periods` counts as evidence for: as
/// many, up to [`SOLVE_EVERY`]. A window after missing periods is one
/// window, not the periods it missed: without the cap the first window
/// after 500 missing rows would pass the gate's and the health's "a
/// window of" counts by itself, and after 1000 the loop's proportional
/// step would take the whole measured error at once (`mu m = 1`).
#[inline]
fn evidence(periods: f64) -> f64 {
    periods.min(SOLVE_EVERY as f64)
}

/// A sample covering up to this many periods (latched counters after lost
/// frames or a driver restart) is split into one-period samples (see
/// `update_split`: about 0.1 us a period, so 2^21 periods, 17 min at 2 kHz,
/// cost 0.2 s once); a longer one is stripped whole with the bias held,
/// left out of the fit.
pub const MAX_SPLIT_PERIODS: u32 = 1 << 21;

/// A latched sample covering more periods than this leaves the axis not
/// valid (reason [`Reason::Gap`]) for
/// [`EstimatorConfig::span_heal_periods`] (two windows and 0.4 s, 0.9 s at
/// the defaults): the transient after a
/// span grows with its length (the dither's motion inside it is not
/// observable; measured on the static preset against the same run without
/// the span, worst axis: 0.34 pulse at 10 periods, 0.47 at 30, 0.42 at 50;
/// on the realistic gyro 0.36, 0.34, 0.29; `examples/span_cost.rs`,
/// `tests/integration/longspan.rs`, which asserts <= 1 pulse). Up to this
/// many (a run of up to 50 lost samples and the one that ends it), lost CAN
/// frames keep the axis valid.
pub const SPAN_VALID_MAX: u32 = 51;

/// The window of one sample: the live fit's solution.
#[derive(Debug, Clone, Copy)]
struct Window {
    /// The live fit's solution (more than four rows).
    sol: Option<Fitted>,
    /// The live fit holds a full window.
    full: bool,
    /// The row's periods.
    m: f64,
    /// The row's ramp sum (zero for a row left out of the fit).
    tau_rel: f64,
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
        h: [hc, hs, m, -(m * (m - 1.0) / 2.0) / count_f64(n)],
        end,
        z: [s.vf, rlg],
    }
}

/// A window's phasor `c = x1 - j x2` of channel `c`.
#[inline]
fn phasor(f: &Fitted, c: usize) -> Complex64 {
    let (re, im) = f.phasor(c);
    Complex64::new(re, im)
}

/// The gain at the start of a cold start's warm-up, `K_0` of `R_k = K_k
/// (Theta_k + a_0) - K_0 a_0`: the `|c_vf|^2`-weighted mean ratio of the
/// replayed windows,
///
/// ```text
/// K_0 = |sum c_rlg c_vf*| / sum |c_vf|^2
/// ```
///
/// over the warm-up buffer at the acquired frequency. The error of `K_0`
/// stays in the angle as `dK_0 a_0` (`a_0` anywhere in the dither's
/// `+-A`, ~100 pulses). The live average at convergence is the gain at
/// the buffer's end, and with its 2 s memory it still holds a fifth of
/// the windows fitted before the frequency was acquired (`e^{-1.5}` at
/// 3 s): measured on the random gyros, seeds 1-20 (`random_gyros_...`),
/// the worst axis went from 0.91 to 0.64 pulse over the oracle's maximum.
/// The buffer's mean is the gain at its middle, not at its start: a
/// drift of 2 % over a 100 s time constant (the random gyros' worst)
/// leaves ~0.03 pulse.
#[derive(Debug, Clone, Copy, Default)]
struct StartGain {
    /// `sum c_rlg c_vf*`.
    p: Complex64,
    /// `sum |c_vf|^2`.
    q: f64,
}

impl StartGain {
    fn push(&mut self, cv: Complex64, cr: Complex64) {
        self.p += cr * cv.conj();
        self.q += cv.norm_sqr();
    }

    /// `K_0`, if any window had a dither.
    fn k(&self) -> Option<f64> {
        let k = self.p.norm() / self.q;
        (k.is_finite() && k > 0.0).then_some(k)
    }
}

impl AxisEstimator {
    /// A cold-started estimator.
    pub fn new(cfg: EstimatorConfig) -> Self {
        let s = &cfg.settings;
        let n = cfg.n_window;
        // the warm-up buffer holds ~13 s at the defaults: a dither building
        // up over seconds and a frequency loop acquiring from its limit
        let wcap =
            ((2.0 * s.converge_s + 4.0 * s.window_s + 6.0) * s.rate_hz).ceil() as usize + 2 * n;
        let mut me = Self {
            fit: Fit::new(s.window, n, s.ramp),
            replay_fit: Fit::new(WindowKind::Rectangular, n, s.ramp),
            osc: Osc::new(cfg.omega0),
            gain: GainTracker::new(cfg.dt_s, s.gain_tau_s),
            freq: FreqLoop::new(&cfg),
            recon: Recon::new(cfg.k_nominal),
            bias: Bias::new(s.rate_hz),
            warmup: Warmup::new(wcap),
            split: SpanState::default(),
            health: Health::new(&cfg),
            started: false,
            period: 0,
            start_period: 0,
            restarted: true,
            warm: None,
            last: Fitted::default(),
            amp: (0.0, 0.0),
            dhat: None,
            since: 0,
            report: (0.0, 0.0),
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
        self.osc = Osc::new(omega.clamp(self.freq.lo, self.freq.hi));
        self.fit.reset(self.period);
        self.replay_fit.reset(self.period);
        self.warmup.reset();
        self.gain.reset();
        self.freq.reset();
        self.recon = Recon::new(match warm {
            Some(w) if w.k_gain.is_finite() && w.k_gain > 0.0 => w.k_gain,
            _ => self.cfg.k_nominal,
        });
        let warm_bias = warm.map(|w| w.bias_counts).filter(|b| b.is_finite());
        self.bias.reset(warm_bias.unwrap_or(0.0));
        if let Some(b) = warm_bias {
            self.bias.seed(b);
        }
        self.health.reset();
        self.started = false;
        self.restarted = true;
        self.dhat = None;
        self.since = 0;
        self.refresh_report();
    }

    /// `report = (Omega rate / 2 pi, sqrt(rss_vf / (rows - 4)))`: the
    /// output's frequency (Hz) and V/F residual (counts).
    fn refresh_report(&mut self) {
        let rows = count_f64(self.last.rows.max(1));
        self.report = (
            self.osc.omega() * self.cfg.settings.rate_hz / std::f64::consts::TAU,
            (self.last.rss[VF] / (rows - 4.0).max(1.0)).sqrt(),
        );
    }

    /// The reconstructed dither angle `R_k`, RLG counts: `sum dtheta_counts =
    /// sum rlg - R_k` since the last (re)start.
    pub fn reconstruction_counts(&self) -> f64 {
        self.recon.r_prev
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.health.state
    }

    /// Updates with one sample and returns the stripped increment.
    ///
    /// Never fails and never panics; an input with `span == 0` is treated
    /// as `span == 1`. Once the window holds a solved fit (the model):
    ///
    /// * an implausible sample ([`AxisInput::rlg_implausible`],
    ///   [`AxisInput::vf_implausible`]) is replaced by
    ///   the model's prediction of its periods (fit, `Theta` and output
    ///   alike): its counts are not data;
    /// * after missing periods (a CSV gap: their pulses are gone), the
    ///   dither angle is stripped with the bias held for a window (see
    ///   `bias::Bias::hold`);
    /// * a latched sample covering `span > 1` periods is split into
    ///   one-period samples (`update_split`).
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
    #[cold]
    #[inline(never)]
    fn output_skipped(&mut self) -> AxisOutput {
        AxisOutput {
            dtheta_rad: 0.0,
            dtheta_counts: 0.0,
            valid: false,
            restarted: std::mem::take(&mut self.restarted),
            state: self.health.state,
            reason: self.health.reason,
            k_gain: self.recon.k,
            bias_counts: self.bias.now,
            freq_hz: self.report.0,
            phase_rad: self.gain.phase(self.warm.as_ref()),
            residual_counts: 0.0,
            amp_vf_counts: self.amp.0,
            amp_rlg_counts: self.amp.1,
        }
    }

    /// One sample of one or more periods: fit, bias, `Theta`, gain and
    /// frequency, state, output.
    fn update_one(&mut self, input: In) -> AxisOutput {
        let span = input.span.max(1);
        let missing = self.advance_period(&input, span);
        self.since += missing + span as u64;
        let due = self.health.state == State::Warming || self.since >= SOLVE_EVERY;
        let mut entry = Entry {
            vf: input.vf,
            rlg: input.rlg,
            span,
            missing: missing.min(u32::MAX as u64) as u32,
            ..Entry::default()
        };
        let w = self.push_row(&entry, span, due);
        if input.synthetic {
            entry.ph = (f64::NAN, f64::NAN);
        } else {
            entry.ph = (self.osc.re, self.osc.im);
            if self.health.state != State::Warming {
                // the window's dither phasor moves slowly: refreshed at
                // each solve
                if due || self.dhat.is_none() {
                    self.dhat = bias::angle_phasor(&self.last, self.osc.cs());
                }
                entry.dither = bias::phasor_with(self.dhat, entry.ph);
            }
        }
        let b_sum = self.bias_sum(&w, &entry, missing);
        let delta = entry.vf - b_sum;
        self.push_increment(delta, span, missing);
        if self.health.state == State::Warming {
            entry.bias = b_sum;
            self.warmup.push(entry, self.osc.cs().0);
        }
        if due {
            if let (Some(f), true) = (w.sol, w.full) {
                self.learn(&f, &input, self.since as f64);
            }
            self.step_state(w.sol.is_some(), w.full);
            self.since = 0;
            self.refresh_report();
        }
        self.output(&input, span)
    }

    /// Advances the period count to the sample's end; returns the periods
    /// since the last sample whose pulses are not in the data.
    #[inline]
    fn advance_period(&mut self, input: &In, span: u32) -> u64 {
        if !self.started {
            self.started = true;
            self.period = input.seq.saturating_sub(span as u64 + input.missing as u64);
            self.start_period = self.period;
            self.warmup.start = self.period;
            self.fit.reset(self.period);
        }
        let mut missing = input.missing as u64;
        let expect = self.period + missing + span as u64;
        if input.seq > expect {
            missing += input.seq - expect;
        }
        self.period += missing + span as u64;
        missing
    }

    /// The sample's row into the fit, and its solution if `due` (see
    /// [`SOLVE_EVERY`]). A row covering more than a quarter window is left
    /// out (it holds the bias: extrapolating the ramp over a long span
    /// multiplies its noise by the span).
    #[inline]
    fn push_row(&mut self, entry: &Entry, span: u32, due: bool) -> Window {
        let n = self.cfg.n_window;
        let row = build_row(&mut self.osc, n, self.period, entry, entry.rlg);
        let m = row.h[2];
        let in_fit = (span as usize) <= (n / 4).max(1);
        // a row in the fit sums the ramp back from its own end (the solution
        // below includes it); a row left out holds the bias: extrapolating
        // the ramp over a long span multiplies its noise by the span
        let tau_rel = if in_fit { row.h[3] } else { 0.0 };
        if in_fit {
            // after the warm-up the sums are read only where the window
            // is solved: its solve brings the rows since in, in one batch
            if self.health.state == State::Warming {
                self.fit.push(row);
            } else {
                self.fit.push_deferred(row);
            }
        }
        let sol = if due && self.fit.len() > 4 {
            self.fit.solve().ok()
        } else {
            None
        };
        let full = self.fit.is_full();
        if let (Some(f), true) = (sol, full) {
            self.last = f;
            // the bias reported while warming (the level filter's after)
            if self.health.state == State::Warming {
                self.bias.now = f.x[VF][2];
            }
        }
        Window {
            sol,
            full,
            m,
            tau_rel,
        }
    }

    /// The bias summed over the sample's periods, `b_i` of `delta = vf -
    /// b_i`: the level filter's after the warm-up, the window's own while
    /// warming; before a cold start's first fit nothing
    /// is known of the bias or the dither: the increments count as bias
    /// (the replay recomputes them); a warm start has its bias.
    #[inline]
    fn bias_sum(&mut self, w: &Window, entry: &Entry, missing: u64) -> f64 {
        if self.health.state != State::Warming {
            return self.bias.live_sum(entry.vf, w.m, entry.dither, missing > 0);
        }
        match (w.sol, w.full) {
            (Some(f), true) => f.bias_sum(VF, w.m, w.tau_rel),
            _ if self.last.rows == 0 && self.warm.is_none() => entry.vf,
            _ => self.bias.now * w.m,
        }
    }

    /// Adds the bias-corrected increment `delta` to the reconstruction:
    /// after the warm-up, a gap's prediction is refined by this sample, and
    /// missing periods close the segment and open a new one with predicted
    /// increments (the window has a hole for the next n samples: they are
    /// stripped with the bias held; a hole longer than the fit takes rows
    /// (n/4) also leaves the axis not valid). Then the centre of `Theta -
    /// M` every GAIN_EVERY periods.
    #[inline]
    fn push_increment(&mut self, delta: f64, span: u32, missing: u64) {
        let n = self.cfg.n_window;
        let (cw, _) = self.osc.cs();
        if self.health.state != State::Warming {
            self.recon.refine(delta, cw, span == 1 && missing == 0);
            if missing > 0 {
                if missing as usize > (n / 4).max(1) {
                    self.health.gap_hold = n;
                }
                self.recon.refine = Some(self.recon.open_segment(missing, n as u64, cw, true));
            }
        }
        self.recon.push(delta, span, cw);
        if self.health.state != State::Warming
            && self.last.rows > 0
            && self.period.is_multiple_of(u64::from(GAIN_EVERY))
        {
            self.split
                .track_centre(self.recon.theta, &self.last, &self.osc, n);
        }
    }

    /// Gain, phase and frequency from a full solved window over `periods`
    /// (since the last learning step): learned only from a measured (not
    /// synthetic) window with the gate open and the dither there, and not
    /// while frozen; the frequency discriminator compares consecutive
    /// windows, so after a hold the next phasor starts it anew (the
    /// rotation over the hold is not one sample's). What decays or drifts
    /// goes by `periods`; what counts as evidence (the gain average's
    /// weight, the loop's proportional step, the gate's and the health's
    /// counts) by [`evidence`]`(periods)`.
    #[inline]
    fn learn(&mut self, f: &Fitted, input: &In, periods: f64) {
        let cv = phasor(f, VF);
        let cr = phasor(f, RLG);
        self.amp = (cv.norm_sqr().sqrt(), cr.norm_sqr().sqrt());
        let weight = evidence(periods);
        let vf_sound = !input.synthetic && self.gain_gate(cv, cr, weight as usize);
        // no dither (yet): nothing to learn K, the phase or the
        // frequency from (a loop running on noise winds up at its limit
        // and takes seconds to come back once the dither is there), and
        // a warm-up starts only once it is there
        let dither = self.health.dither(self.amp.1);
        if !dither && self.health.state == State::Warming {
            self.start_period = self.period;
            self.gain.forget();
            self.freq.forget_error();
        }
        let vf_sound = vf_sound && dither;
        if !self.health.frozen() && vf_sound {
            // a window over a hole (a CSV gap or a long latched span, the
            // gap hold): the dither's phase after it is off the model's by
            // the frequency error times the hole, so the window's phasor
            // turns as it slides across, which the loop would read as a
            // frequency error (10 s of missing rows: 0.83 Hz off, valid).
            // Gain and frequency hold for the window; the frequency coasts
            // on its learned drift
            if self.health.gap_hold > 0 {
                self.freq.coast(&mut self.osc, periods);
                return;
            }
            let s = &self.cfg.settings;
            let lam = self.gain.accumulate(
                cv,
                cr,
                (periods, weight),
                self.warm.as_ref(),
                (s.gain_tau_s, s.rate_hz),
            );
            self.freq.step(&mut self.osc, cv, (periods, weight));
            if let Some(g) = self.gain.refresh(lam, periods) {
                self.set_gain(g);
            }
        } else {
            self.freq.hold();
        }
    }

    /// The gain gate ([`GainTracker::gate`]); a reseed sets its gain.
    fn gain_gate(&mut self, cv: Complex64, cr: Complex64, periods: usize) -> bool {
        let view = GateView {
            frozen: self.health.frozen(),
            warming: self.health.state == State::Warming,
            amp: self.amp,
            k: self.recon.k,
            rlg_ref: self.health.rlg_ref,
            n: self.cfg.n_window,
        };
        match self.gain.gate(view, cv, cr, periods) {
            Gate::Open => true,
            Gate::Closed => false,
            Gate::Reseeded(g) => {
                self.set_gain(g);
                true
            }
        }
    }

    /// Sets `K = |G|` and the two taps `u + v e^{-j Omega} = (G - K)/(1 - e^{-j Omega})`.
    fn set_gain(&mut self, g: Complex64) {
        let k = g.norm_sqr().sqrt();
        if !(k.is_finite() && k > 0.0) {
            return;
        }
        self.recon.k = k;
        let cs = self.cfg.settings.phase_compensation.then(|| self.osc.cs());
        self.recon.set_taps((g.re, g.im), k, cs);
        self.recon.refresh_start();
    }

    /// The output of a processed sample: `R_k`, the stripped increment (or
    /// the held case increment of an implausible RLG count), the holds
    /// counted down.
    #[inline]
    fn output(&mut self, input: &In, span: u32) -> AxisOutput {
        let r = if self.health.state == State::Warming {
            self.recon.angle_warming()
        } else {
            self.recon.angle_anchored()
        };
        let stripped = self.recon.strip(input.rlg, r);
        let dcounts = input.hold_case.unwrap_or(stripped);
        self.split.record(dcounts, span);
        let restarted = std::mem::take(&mut self.restarted);
        let (valid, reason) = self.health.output();
        AxisOutput {
            dtheta_rad: dcounts * self.cfg.rlg_pulse_rad,
            dtheta_counts: dcounts,
            valid,
            restarted,
            state: self.health.state,
            reason,
            k_gain: self.recon.k,
            bias_counts: self.bias.now,
            freq_hz: self.report.0,
            phase_rad: self.gain.phase(self.warm.as_ref()),
            residual_counts: self.report.1,
            amp_vf_counts: self.amp.0,
            amp_rlg_counts: self.amp.1,
        }
    }

    /// The state machine: warming until the window is full, solved, the
    /// dither there and (cold) the frequency settled, then
    /// [`Self::converge`]; converged and degraded judged by
    /// [`Health::step`].
    fn step_state(&mut self, solved: bool, full: bool) {
        let s = &self.cfg.settings;
        let n = self.cfg.n_window;
        if self.health.state != State::Warming {
            let seen = Seen {
                solved,
                amp: self.amp,
                k: self.recon.k,
                freq: (&self.freq, self.osc.omega()),
            };
            if self
                .health
                .step(seen, &self.cfg, evidence(self.since as f64) as u64)
            {
                self.freq.hold();
            }
            return;
        }
        if !full {
            self.health.reason = Reason::WindowFilling;
            return;
        }
        let elapsed = (self.period - self.start_period) as f64 / s.rate_hz;
        let ef_hz = self.freq.error() * s.rate_hz / std::f64::consts::TAU;
        // no convergence on a dither that is not there (yet): the
        // RLG's amplitude above the floor from the configured peak
        let dither = self.health.dither(self.amp.1);
        let ready = if self.warm.is_some() {
            solved && dither
        } else {
            solved
                && self.warmup.buf.len() >= 2 * n
                && elapsed >= s.converge_s
                && dither
                && (!s.track_frequency || ef_hz < 0.01)
        };
        if !ready {
            self.health.reason = Reason::Settling;
            return;
        }
        self.converge();
    }

    /// Declares convergence: recomputes `Theta` over the warm-up (cold
    /// start), anchors the segment start and fixes the start constants.
    ///
    /// With `a_k` the absolute V/F dither angle (zero mean, V/F counts),
    /// `Theta_k = a_k - a_0` and the RLG dither angle since the start is
    /// `K_k a_k - K_0 a_0`, so `R_k = K_k (Theta_k + a_0) - K_0 a_0`: a gain that
    /// drifts after the start does not scale the start offset. `Theta_k +
    /// a_0` is the level filter's dither angle now, which gives `a_0`; a
    /// cold start's `K_0` is the replayed windows' mean gain
    /// ([`StartGain`]), a warm start's the gain now.
    fn converge(&mut self) {
        let n = self.cfg.n_window;
        let (cw, _) = self.osc.cs();
        // K_0: the gain now (a warm start's buffer is one window)
        let mut k0 = self.recon.k;
        if self.warm.is_none() {
            // replay at the acquired frequency: left-edge bias for
            // the first window's rows, causal bias for the rest; the gain
            // average and K_0 from the replayed windows
            let s = &self.cfg.settings;
            let mut gain = GainTracker::new(self.cfg.dt_s, s.gain_tau_s);
            let tau = (s.gain_tau_s, s.rate_hz);
            let (mut g, mut start) = (None, StartGain::default());
            let osc = self
                .warmup
                .replay(&mut self.replay_fit, self.osc.omega(), n, |f, m| {
                    let (cv, cr) = (phasor(f, VF), phasor(f, RLG));
                    start.push(cv, cr);
                    let lam = gain.accumulate(cv, cr, (m, evidence(m)), None, tau);
                    g = gain.refresh(lam, m).or(g);
                });
            if let Some(g) = g {
                self.gain = gain;
                self.set_gain(g);
            }
            k0 = start.k().unwrap_or(self.recon.k);
            // continue live from the replayed window (same bias estimator on
            // both sides of the junction, no rows from before the frequency
            // was acquired), in the replay's phase reference
            if self.replay_fit.is_full() {
                self.fit
                    .copy_from(&self.replay_fit, self.cfg.settings.window);
                self.osc = osc;
                self.freq.hold();
            }
        }
        // the biases from the level tracker's passes over the buffer; live
        // continues from its state
        if self.warm.is_some() {
            // the buffer is the window: its model phasors and the live fit
            let cs = self.osc.cs();
            for e in self.warmup.buf.iter_mut() {
                e.dither = bias::phasor_at(&self.last, cs, e.ph);
            }
        }
        let r0 = self.bias.now;
        self.bias.replay(&mut self.warmup.buf, r0);
        // Theta in order, the segment constants, with the taps of now
        let rb = self.warmup.rebuild((self.recon.u, self.recon.v), cw, n);
        self.recon.theta = rb.theta;
        self.recon.d_last = rb.d_last;
        self.recon.d_prev = rb.d_prev;
        // Theta + a_0 is the tracker's dither angle (see `Bias`)
        self.recon.a0 = self.bias.angle() - rb.theta;
        self.recon.k0a0 = k0 * self.recon.a0;
        self.recon.k0 = k0;
        self.recon.start = rb.start;
        self.recon.refresh_start();
        self.recon.corr = rb.corr;
        self.recon.refine = None;
        self.warmup.reset();
        // the model the next span or gap is predicted from: the live fit
        // now holds the replayed window in the replay's phase reference
        if let Ok(f) = self.fit.solve() {
            self.last = f;
        }
        // this sample carries the warm-up's correction of the angle (the
        // replayed Theta): it is not valid, the next one is
        self.health.converged();
    }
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
