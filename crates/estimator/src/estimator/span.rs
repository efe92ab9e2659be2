//! The span splitter: a sample covering several periods (latched counters
//! after lost frames) or an implausible one, processed one period at a time
//! from the fitted model's prediction.

use super::gain::GAIN_EVERY;
use super::{AxisEstimator, AxisInput, AxisOutput, In, Reason, State, SPAN_VALID_MAX};
use crate::fit::Fitted;
use crate::lse::{RLG, VF};
use crate::osc::Osc;

/// What the splitter keeps between samples.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SpanState {
    /// Centre of `Theta - M` (the V/F angle less the model's sinusoid),
    /// a one-window average, counts.
    pub centre: f64,
    /// The last output's case increment per period, RLG counts: what an
    /// implausible RLG count's periods are stripped to.
    pub case_rate: f64,
    /// The one before `case_rate`.
    pub case_prev: f64,
}

impl SpanState {
    /// The centre of the V/F angle's oscillation around the model (see
    /// [`Predictor`]), `c <- c + a ((Theta - M) - c)`, `a = 2 GAIN_EVERY /
    /// n`: a half-window average, updated every GAIN_EVERY periods (it
    /// changes over windows).
    #[inline]
    pub fn track_centre(&mut self, theta: f64, f: &Fitted, osc: &Osc, n: usize) {
        let a = (2 * GAIN_EVERY) as f64 / crate::lse::count_f64(n);
        let dm = theta - model_angle(f, osc);
        self.centre += a * (dm - self.centre);
    }

    /// Records an output's increment `dcounts` over `span` periods.
    #[inline]
    pub fn record(&mut self, dcounts: f64, span: u32) {
        self.case_prev = self.case_rate;
        self.case_rate = dcounts / span as f64;
    }
}

/// The fitted model's increments `x1 cos p + x2 sin p + x3` (V/F, RLG)
/// of the period whose phasor `osc` holds (the bias held at the newest
/// fitted value: the ramp is too noisy to extrapolate).
#[inline]
pub(crate) fn model_increments(f: &Fitted, osc: &Osc) -> [f64; 2] {
    std::array::from_fn(|c| {
        let x = f.x[c];
        x[0] * osc.re + x[1] * osc.im + x[2]
    })
}

/// The model's dither angle (V/F counts) at the period whose phasor
/// `osc` holds: `M_k = Re(c' e^{j p_k})`, `c' = c / (1 - e^{-j Omega})`
/// with `c = x1 - j x2` the increments' phasor, so that `M_k - M_{k-1}
/// = x1 cos p_k + x2 sin p_k` (a sinusoid centred on zero). (The division
/// is written out as `c conj(d) / |d|^2` with one reciprocal: a
/// `Complex64` division would round differently.)
#[inline]
pub(crate) fn model_angle(f: &Fitted, osc: &Osc) -> f64 {
    let (cw, sw) = osc.cs();
    let (dr, di) = (1.0 - cw, sw);
    let iden = 1.0 / (dr * dr + di * di);
    let (cr, ci) = f.phasor(VF);
    // c / d = c conj(d) / |d|^2
    let (qr, qi) = ((cr * dr + ci * di) * iden, (ci * dr - cr * di) * iden);
    qr * osc.re - qi * osc.im
}

/// The model's prediction of the periods after the last sample (a split
/// span, a CSV gap's model rows, an implausible sample): the fitted
/// model's increments `x1 cos p + x2 sin p + x3`
/// ([`model_increments`]) from the model's sinusoid, centred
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
/// out (measured on the static preset, a 50-period span, against the same
/// run without it: 1.8 / 0.7 / 0.9 pulses with the window bias of the time,
/// 3.8 / 2.4 / 2.8 with an even share of the remainder on the model alone;
/// with the level filter at most 0.42, `tests/integration/longspan.rs`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Predictor {
    f: Fitted,
    pub osc: Osc,
    /// `(Theta - M) - centre` at the start, V/F counts.
    pub dev0: f64,
    /// `K`: the RLG's dither deviates as the V/F's, times `K`.
    k: f64,
    /// Periods over which `dev0` fades to zero.
    fade: f64,
    /// Periods predicted so far.
    j: f64,
}

impl Predictor {
    pub fn new(e: &AxisEstimator) -> Self {
        let f = e.last;
        let dev0 = if e.health.state == State::Warming {
            0.0
        } else {
            (e.recon.theta - model_angle(&f, &e.osc)) - e.split.centre
        };
        let omega = e.osc.omega().max(1e-9);
        Self {
            f,
            osc: e.osc,
            dev0,
            k: e.recon.k,
            fade: (0.25 * std::f64::consts::TAU / omega).ceil().max(1.0),
            j: 0.0,
        }
    }

    /// The next period's increments `[vf, rlg]`.
    #[inline]
    pub fn next(&mut self) -> [f64; 2] {
        self.osc.step();
        let mut x = model_increments(&self.f, &self.osc);
        let fade = |j: f64| (1.0 - j / self.fade).max(0.0);
        let d = self.dev0 * (fade(self.j + 1.0) - fade(self.j));
        x[VF] += d;
        x[RLG] += self.k * d;
        self.j += 1.0;
        x
    }
}

impl AxisEstimator {
    /// A sample covering `m >= 1` periods, processed as `m` one-period
    /// samples whose increments are the fitted model's prediction
    /// ([`model_increments`]), plus, if the sample's totals are data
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
    /// (measured: 3-4 pulses of transient for 50 periods, `tests/integration/longspan.rs`).
    #[cold]
    #[inline(never)]
    pub(super) fn update_split(&mut self, input: AxisInput) -> AxisOutput {
        let m = input.span.max(1) as usize;
        // a short span (lost frames) is predicted from the current cycle
        // and shaped as a dither's deviation; a long one (a driver
        // restart: the window's worth and more) from the model alone,
        // with the remainder spread evenly, K and the frequency loop
        // running on: measured, this heals a long span's transient
        // (`tests/integration/longspan.rs`), the other shortens a short one's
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
        let k = self.recon.k;
        let rlg_case = (rem[1] - k * rem[0]) / m as f64;
        // one V/F count lost, its RLG count sound: the V/F increment that
        // makes the RLG's dither, `K delta_k + u (delta_k - delta_{k-1}) +
        // v (delta_{k-1} - delta_{k-2}) = rlg_k - case`, with the case
        // increment of the sample before (it changes little in a period):
        // far closer than the model's, whose error is the dither's amplitude
        // modulation
        let vf_from_rlg = (m == 1 && input.vf_implausible && !input.rlg_implausible)
            .then(|| {
                let r = &self.recon;
                let (u, v) = (r.u, r.v);
                // the case increment extrapolated along its slope (vibration)
                let case = 2.0 * self.split.case_rate - self.split.case_prev;
                let dr = input.rlg as f64 - case;
                let d = (dr + u * r.d_last - v * (r.d_last - r.d_prev)) / (k + u);
                d + self.bias.now
            })
            .filter(|x| x.is_finite());
        let hold_case = input.rlg_implausible.then_some(self.split.case_rate);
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
            self.health.gap_hold = self.health.gap_hold.max(self.cfg.span_heal_periods());
            o.valid = false;
            if o.state == State::Converged {
                o.reason = Reason::Gap;
            }
        }
        o
    }
}
