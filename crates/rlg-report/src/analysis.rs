//! One pass over a run: every method on the same samples, the errors
//! against the reference, and the data of every figure. Pure: samples in,
//! [`RunResult`] out, no I/O.
//!
//! Methods (lanes): rlgd's estimator, the paper's fixed-frequency batch
//! LSE, STD ratio, differentiation (through [`Strippers`], exactly as
//! `rlgd strip` runs them), trapping, and with truth the oracle (the
//! estimator's reconstruction fed with the true K, bias, phase and
//! frequency).
//!
//! Reference: with truth, the case angle at every sample; without, the
//! trapped angle at each dither cycle end (RLG summed over whole cycles),
//! against which the other methods are interpolated to the crossing
//! instant. Trapping's sum of RLG counts since the start carries the
//! dither angle at the first sample, `-theta_d(0)`, a constant no method
//! can know; it is estimated over the second after the warm-up and
//! removed (see [`OffsetErrors`]).

use std::collections::VecDeque;

use rlg_estimator::baselines::{AxisStripper, OracleStrip, Trapping, TrueParams};
use rlg_estimator::AxisInput;
use rlg_types::{Axis, RawSample};

use super::metrics::{
    add_hann_spectrum, spectrum_offsets_hz, Bucket, Decimator, OffsetErrors, PeakCapture,
    ToneKernel,
};
use crate::strippers::{Method, Strippers};
use rlg_config::Config;
use rlg_types::TruthRow;

/// A row of the comparison table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MethodId {
    /// rlgd's estimator.
    Estimator,
    /// The estimator's reconstruction with the true parameters (truth only).
    Oracle,
    /// The paper as published: fixed-frequency batch LSE, per-sample K.
    Paper,
    /// Eq. (1): STD-ratio gain, no bias compensation.
    StdRatio,
    /// Reference \[8\]: differenced V/F.
    Differentiation,
    /// Trapping as the INS sees it: the last trapped value held at INS rate.
    Trapping,
    /// Trapping at its own output instants (cycle ends; truth only).
    TrappingCycles,
}

impl MethodId {
    /// Every row, in table order.
    pub const ALL: [MethodId; 7] = [
        MethodId::Estimator,
        MethodId::Oracle,
        MethodId::Paper,
        MethodId::StdRatio,
        MethodId::Differentiation,
        MethodId::Trapping,
        MethodId::TrappingCycles,
    ];

    /// Table label.
    pub fn label(&self) -> &'static str {
        match self {
            MethodId::Estimator => "rlgd estimator",
            MethodId::Oracle => "oracle (true K, bias, phase)",
            MethodId::Paper => "paper's batch LSE (fixed f)",
            MethodId::StdRatio => "STD ratio (eq. 1)",
            MethodId::Differentiation => "differentiation [8]",
            MethodId::Trapping => "trapping, held at INS rate",
            MethodId::TrappingCycles => "trapping, at cycle ends",
        }
    }

    /// Machine-readable name (`metrics.csv`; `rlgd strip --method` where one exists).
    pub fn key(&self) -> &'static str {
        match self {
            MethodId::Estimator => "estimator",
            MethodId::Oracle => "oracle",
            MethodId::Paper => "paper",
            MethodId::StdRatio => "std-ratio",
            MethodId::Differentiation => "differentiation",
            MethodId::Trapping => "trapping",
            MethodId::TrappingCycles => "trapping-cycles",
        }
    }

    fn index(&self) -> usize {
        *self as usize
    }
}

/// Lanes: methods that produce increments (the oracle and trapping
/// included). Indices into per-lane arrays.
const EST: usize = 0;
const ORACLE: usize = 1;
const PAPER: usize = 2;
const STD: usize = 3;
const DIFF: usize = 4;
const TRAP: usize = 5;
const LANES: usize = 6;
/// Lane `l` is the row `MethodId::ALL[l]`.
const LANE_ROWS: &[MethodId] = MethodId::ALL.split_at(LANES).0;
/// The strippers other than the estimator, as `rlgd strip --method` runs them.
const BASELINES: [(usize, Method); 3] = [
    (PAPER, Method::Paper),
    (STD, Method::StdRatio),
    (DIFF, Method::Differentiation),
];
/// Lanes drawn in the spectrum.
const SPECTRUM_LANES: [usize; 5] = [EST, ORACLE, PAPER, STD, DIFF];

/// Settling interval after the warm-up for trapping's start constant, s.
pub const SETTLE_S: f64 = 1.0;
/// Length of the start and end zoom windows, s.
pub const ZOOM_S: f64 = 0.25;
/// Half length of the rapid-attitude-change window, s.
pub const RAPID_HALF_S: f64 = 0.025;
/// Span of the rate that picks the rapid window: from truth, s.
pub const RATE_SPAN_TRUTH_S: f64 = 0.01;
/// Span of the rate that picks the rapid window: from the trapped angle
/// (several dither cycles), s.
pub const RATE_SPAN_TRAPPED_S: f64 = 0.02;
/// Spectrum: half width around the dither frequency and grid step, Hz.
pub const SPECTRUM_HALF_HZ: f64 = 25.0;
/// Spectrum grid step, Hz.
pub const SPECTRUM_STEP_HZ: f64 = 0.25;
/// Spectrum: blocks kept (between this and twice this, evenly spread).
pub const SPECTRUM_BLOCKS: usize = 32;
/// Below this standard deviation of the reference rate (deg/s) no lag is fitted.
pub const LAG_MIN_RATE_DPS: f64 = 1.0;
/// Buckets of the decimated series (about a plot's width in pixels).
pub const PLOT_BUCKETS: usize = 1000;

/// Integrated angles of one sample (rad; NaN where absent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Time since the start of the run, s.
    pub t: f64,
    /// Reference (truth) angle.
    pub truth: [f64; 3],
    /// rlgd's stripped angle.
    pub stripped: [f64; 3],
    /// Trapped angle held at INS rate (start constant removed).
    pub trapped: [f64; 3],
    /// Time of the dither cycle end that this sample emitted (NaN if none), s.
    pub cycle_t: [f64; 3],
    /// The reference at that cycle end, interpolated in the sample: the
    /// truth, or without truth rlgd's stripped angle (NaN if none).
    pub cycle_ref: [f64; 3],
}

/// Error figures of one row and axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSummary {
    /// Points compared.
    pub n: u64,
    /// `max |e|`, RLG pulses.
    pub max_pulses: f64,
    /// RMS of `e`, RLG pulses.
    pub rms_pulses: f64,
    /// `max |e|`, arcsec.
    pub max_arcsec: f64,
    /// RMS of `e`, arcsec.
    pub rms_arcsec: f64,
    /// Least-squares slope of `e`, deg/h.
    pub drift_deg_h: Option<f64>,
    /// Constant removed before the statistics (trapping's start dither
    /// angle; without truth every method's offset from trapping), pulses.
    pub offset_pulses: f64,
}

/// One row of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodRow {
    /// The method.
    pub method: MethodId,
    /// The axis.
    pub axis: Axis,
    /// Errors against the reference (`None`: the row is the reference).
    pub errors: Option<ErrorSummary>,
    /// Mean Goertzel amplitude at the dither frequency over 1 s blocks, RLG counts.
    pub residual_counts: Option<f64>,
    /// Outputs carrying new information per second, Hz.
    pub output_rate_hz: f64,
    /// Group delay by construction, ms.
    pub lag_design_ms: f64,
    /// Lag fitted against the truth rate, ms (truth and motion only).
    pub lag_fit_ms: Option<f64>,
    /// Samples after the warm-up that the method flagged invalid.
    pub invalid: u64,
}

/// The rapid-attitude-change window of one axis.
#[derive(Debug, Clone, Default)]
pub struct RapidWindow {
    /// The frames around the peak.
    pub frames: Vec<Frame>,
    /// Index of the peak in `frames`.
    pub peak: usize,
    /// The peak |rate| that chose it, deg/s.
    pub rate_dps: f64,
}

/// The spectrum around each axis' dither frequency.
#[derive(Debug, Clone, Default)]
pub struct Spectrum {
    /// Grid offsets from the dither frequency, Hz.
    pub offsets_hz: Vec<f64>,
    /// Per method drawn, per axis: mean amplitude, RLG counts.
    pub lanes: Vec<(MethodId, [Vec<f64>; 3])>,
    /// 1 s blocks averaged.
    pub blocks: usize,
    /// Mean dither frequency of those blocks per axis, Hz.
    pub center_hz: [f64; 3],
}

/// Everything the figures draw.
#[derive(Debug, Clone, Default)]
pub struct FigureData {
    /// Whole run, angle in deg: `[stripped, trapped, truth][axis]`.
    pub angle_deg: [[Vec<Bucket>; 3]; 3],
    /// Whole run, error in pulses: with truth `[stripped, oracle, trapped
    /// at cycle ends][axis]`; without, `[stripped - trapped, -, -]`.
    pub error_pulses: [[Vec<Bucket>; 3]; 3],
    /// Estimates after warm-up: `[k, k true, bias, bias true, freq - nominal,
    /// freq true - nominal, phase, phase true][axis]`; bias in deg/s, freq in
    /// Hz, phase in deg.
    pub estimates: [[Vec<Bucket>; 3]; 8],
    /// The first [`ZOOM_S`] after the warm-up.
    pub start: Vec<Frame>,
    /// The last [`ZOOM_S`].
    pub end: Vec<Frame>,
    /// The rapid-attitude-change window per axis.
    pub rapid: [RapidWindow; 3],
    /// Spectrum of the stripped increments around the dither frequency.
    pub spectrum: Spectrum,
}

/// The result of one run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Truth was given: errors against it.
    pub has_truth: bool,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Samples.
    pub samples: u64,
    /// Time span of the run, s.
    pub duration_s: f64,
    /// Warm-up excluded from the errors, s.
    pub warmup_s: f64,
    /// Nominal dither frequency per axis, Hz.
    pub nominal_hz: [f64; 3],
    /// RLG pulse weight per axis, arcsec.
    pub rlg_pulse_arcsec: [f64; 3],
    /// The table.
    pub rows: Vec<MethodRow>,
    /// The figures' data.
    pub figures: FigureData,
}

impl RunResult {
    /// The row of `method` at `axis`.
    pub fn row(&self, method: MethodId, axis: Axis) -> Option<&MethodRow> {
        self.rows
            .iter()
            .find(|r| r.method == method && r.axis == axis)
    }
}

/// Per-sample state of one run.
pub struct Analyzer {
    has_truth: bool,
    warmup_s: f64,
    rate_hz: f64,
    w_rad: [f64; 3],
    arcsec: [f64; 3],
    vf_arcsec: [f64; 3],
    nominal_hz: [f64; 3],
    est: Strippers,
    baselines: Vec<(usize, Strippers)>,
    trap: [Trapping; 3],
    oracle: [OracleStrip; 3],
    seq_first: Option<u64>,
    samples: u64,
    t_last: f64,
    /// Samples after the warm-up, and the first one's time.
    after: u64,
    t_after: Option<f64>,
    sum: [[f64; 3]; LANES],
    d: [[f64; 3]; LANES],
    truth: [f64; 3],
    crossings: [u64; 3],
    crossings_after: [u64; 3],
    invalid: [[u64; 3]; LANES],
    errors: [[OffsetErrors; 3]; 7],
    // residual dither and spectrum
    block: usize,
    buf: [[Vec<f64>; 3]; LANES],
    wsum: [f64; 3],
    kernel: ToneKernel,
    residual_sum: [[f64; 3]; LANES],
    blocks: u64,
    spec_offsets: Vec<f64>,
    spec_stride: u64,
    spec_kept: Vec<(u64, Vec<f64>, [f64; 3])>,
    // figures
    angle: [[Decimator; 3]; 3],
    error: [[Decimator; 3]; 3],
    estimates: [[Decimator; 3]; 8],
    start: Vec<Frame>,
    end: VecDeque<Frame>,
    end_len: usize,
    hist: VecDeque<[f64; 3]>,
    hist_len: usize,
    peaks: [PeakCapture<Frame>; 3],
}

const NAN3: [f64; 3] = [f64::NAN; 3];

impl Analyzer {
    /// A run of `cfg`'s gyro; `has_truth`: every [`Analyzer::push`] brings
    /// the truth of its sample; errors count from `warmup_s`.
    pub fn new(cfg: &Config, has_truth: bool, warmup_s: f64) -> Self {
        let rate_hz = cfg.rate_hz;
        let e = &cfg.estimators;
        let until = if has_truth {
            // strippers against truth: no constant
            f64::NEG_INFINITY
        } else {
            warmup_s + SETTLE_S
        };
        let errors = std::array::from_fn(|row| {
            let u = if row >= MethodId::Trapping.index() {
                warmup_s + SETTLE_S
            } else {
                until
            };
            std::array::from_fn(|_| OffsetErrors::new(u))
        });
        let span = if has_truth {
            RATE_SPAN_TRUTH_S
        } else {
            RATE_SPAN_TRAPPED_S
        };
        let hist_len = ((span * rate_hz).round() as usize).max(1) + 1;
        let half = ((RAPID_HALF_S * rate_hz).round() as usize).max(1);
        Self {
            has_truth,
            warmup_s,
            rate_hz,
            w_rad: std::array::from_fn(|a| e[a].rlg_pulse_rad),
            arcsec: std::array::from_fn(|a| cfg.axes[a].rlg_pulse_arcsec),
            vf_arcsec: std::array::from_fn(|a| cfg.axes[a].vf_pulse_arcsec),
            nominal_hz: std::array::from_fn(|a| cfg.axes[a].dither_hz),
            est: Strippers::new(cfg, Method::Estimator),
            baselines: BASELINES
                .iter()
                .map(|&(lane, m)| (lane, Strippers::new(cfg, m)))
                .collect(),
            trap: e.clone().map(|c| Trapping::new(&c)),
            oracle: e.clone().map(|c| OracleStrip::new(&c)),
            seq_first: None,
            samples: 0,
            t_last: 0.0,
            after: 0,
            t_after: None,
            sum: [[0.0; 3]; LANES],
            d: [[0.0; 3]; LANES],
            truth: [0.0; 3],
            crossings: [0; 3],
            crossings_after: [0; 3],
            invalid: [[0; 3]; LANES],
            errors,
            block: (rate_hz as usize).max(1),
            buf: Default::default(),
            wsum: [0.0; 3],
            kernel: ToneKernel::default(),
            residual_sum: [[0.0; 3]; LANES],
            blocks: 0,
            spec_offsets: spectrum_offsets_hz(SPECTRUM_HALF_HZ, SPECTRUM_STEP_HZ),
            spec_stride: 1,
            spec_kept: Vec::new(),
            angle: std::array::from_fn(|_| std::array::from_fn(|_| Decimator::new(PLOT_BUCKETS))),
            error: std::array::from_fn(|_| std::array::from_fn(|_| Decimator::new(PLOT_BUCKETS))),
            estimates: std::array::from_fn(|_| {
                std::array::from_fn(|_| Decimator::new(PLOT_BUCKETS))
            }),
            start: Vec::new(),
            end: VecDeque::new(),
            end_len: ((ZOOM_S * rate_hz).round() as usize).max(1),
            hist: VecDeque::with_capacity(hist_len + 1),
            hist_len,
            peaks: std::array::from_fn(|_| PeakCapture::new(half)),
        }
    }

    /// Samples pushed.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Runs every method on one sample. `truth` (with truth only) is the
    /// sample's truth with the case angle counted from the start of the
    /// first sample's interval.
    pub fn push(&mut self, s: &RawSample, truth: Option<&TruthRow>) {
        let seq0 = *self.seq_first.get_or_insert(s.seq);
        let t = (s.seq.saturating_sub(seq0) + 1) as f64 / self.rate_hz;
        self.samples += 1;
        self.t_last = t;
        let after = t >= self.warmup_s;
        let truth = truth.filter(|_| self.has_truth);

        // every method on the sample
        let (row, outs) = self.est.step(s, &self.w_rad);
        self.d[EST] = row.dtheta_rad;
        let mut valid = [[true; 3]; LANES];
        for a in 0..3 {
            valid[EST][a] = row.valid >> a & 1 == 1;
        }
        for (lane, st) in &mut self.baselines {
            let (row, _) = st.step(s, &self.w_rad);
            self.d[*lane] = row.dtheta_rad;
            for a in 0..3 {
                valid[*lane][a] = row.valid >> a & 1 == 1;
            }
        }
        let mut crossing = [None; 3];
        for a in 0..3 {
            let o = self.trap[a].strip(AxisInput::from_sample(s, rlg_types::Axis::ALL[a]));
            self.d[TRAP][a] = o.dtheta_counts * self.w_rad[a];
            valid[TRAP][a] = o.valid;
            let c = self.trap[a].crossings();
            if c > self.crossings[a] {
                crossing[a] = Some(self.trap[a].crossing_fraction());
                self.crossings[a] = c;
            }
            if let Some(tr) = truth {
                let p = TrueParams {
                    k_gain: tr.k[a],
                    bias_counts: tr.bias_counts[a],
                    phase_rad: tr.lag_rad[a],
                    freq_hz: tr.dither_hz[a],
                };
                self.d[ORACLE][a] = self.oracle[a]
                    .strip_with(AxisInput::from_sample(s, rlg_types::Axis::ALL[a]), p)
                    .dtheta_counts
                    * self.w_rad[a];
            }
        }
        for l in 0..LANES {
            for a in 0..3 {
                self.sum[l][a] += self.d[l][a];
            }
        }
        let truth_prev = self.truth;
        if let Some(tr) = truth {
            self.truth = tr.theta_rad;
        }

        if after {
            if self.t_after.is_none() {
                self.t_after = Some(t);
            }
            self.after += 1;
            for a in 0..3 {
                self.crossings_after[a] += u64::from(crossing[a].is_some());
                for l in 0..LANES {
                    self.invalid[l][a] += u64::from(!valid[l][a]);
                }
            }
            self.errors_at(t, truth.is_some(), &truth_prev, &crossing);
            self.residual_push(truth, outs.as_ref());
        }
        self.record(t, after, truth, outs.as_ref(), (&crossing, &truth_prev));
    }

    /// The error of every row at this sample (after the warm-up).
    fn errors_at(
        &mut self,
        t: f64,
        truth: bool,
        truth_prev: &[f64; 3],
        crossing: &[Option<f64>; 3],
    ) {
        let trap = MethodId::Trapping.index();
        let cyc = MethodId::TrappingCycles.index();
        for a in 0..3 {
            let w = self.w_rad[a];
            if truth {
                // the reference rate, pulses/s, for the lag fit
                let r = Some((self.truth[a] - truth_prev[a]) / w * self.rate_hz);
                for l in [EST, ORACLE, PAPER, STD, DIFF] {
                    let e = (self.sum[l][a] - self.truth[a]) / w;
                    self.errors[LANE_ROWS[l].index()][a].push(t, e, r);
                }
                self.error[0][a].push(t, (self.sum[EST][a] - self.truth[a]) / w);
                self.error[1][a].push(t, (self.sum[ORACLE][a] - self.truth[a]) / w);
                if let Some(f) = crossing[a] {
                    // truth at the crossing instant, interpolated in the sample
                    let tc = t - (1.0 - f) / self.rate_hz;
                    let rc = truth_prev[a] + f * (self.truth[a] - truth_prev[a]);
                    let e = (self.sum[TRAP][a] - rc) / w;
                    self.errors[cyc][a].push(tc, e, r);
                    self.error[2][a].push(tc, e);
                }
                if t >= self.warmup_s + SETTLE_S {
                    let c = self.errors[cyc][a].settle();
                    self.errors[trap][a].settle_with(c);
                }
                let e = (self.sum[TRAP][a] - self.truth[a]) / w;
                self.errors[trap][a].push(t, e, r);
            } else if let Some(f) = crossing[a] {
                // each stripper interpolated to the crossing, against the trapped angle
                let tc = t - (1.0 - f) / self.rate_hz;
                for l in [EST, PAPER, STD, DIFF] {
                    let at = self.sum[l][a] - (1.0 - f) * self.d[l][a];
                    let e = (at - self.sum[TRAP][a]) / w;
                    self.errors[LANE_ROWS[l].index()][a].push(tc, e, None);
                    if l == EST {
                        self.error[0][a].push(tc, e);
                    }
                }
            }
        }
    }

    /// Residual dither: 1 s blocks of increments (RLG counts) after the
    /// warm-up, at the block's mean true (or tracked) dither frequency.
    fn residual_push(
        &mut self,
        truth: Option<&TruthRow>,
        outs: Option<&[rlg_estimator::AxisOutput; 3]>,
    ) {
        for a in 0..3 {
            let f = match (truth, outs) {
                (Some(tr), _) => tr.dither_hz[a],
                (None, Some(o)) => o[a].freq_hz,
                (None, None) => self.nominal_hz[a],
            };
            self.wsum[a] += std::f64::consts::TAU * f / self.rate_hz;
            for l in 0..LANES {
                self.buf[l][a].push(self.d[l][a] / self.w_rad[a]);
            }
        }
        if self.buf[EST][0].len() < self.block {
            return;
        }
        let spectrum = self.blocks.is_multiple_of(self.spec_stride);
        let n_off = self.spec_offsets.len();
        let mut spec = if spectrum {
            vec![0.0; SPECTRUM_LANES.len() * 3 * n_off]
        } else {
            Vec::new()
        };
        let mut centre = [0.0; 3];
        for a in 0..3 {
            let w = self.wsum[a] / self.block as f64;
            centre[a] = w * self.rate_hz / std::f64::consts::TAU;
            self.kernel.fill(w, self.block);
            for l in 0..LANES {
                self.residual_sum[l][a] += self.kernel.amplitude(&self.buf[l][a]);
            }
            if spectrum {
                for (i, &l) in SPECTRUM_LANES.iter().enumerate() {
                    let at = (i * 3 + a) * n_off;
                    add_hann_spectrum(
                        &self.buf[l][a],
                        w,
                        self.rate_hz,
                        &self.spec_offsets,
                        &mut spec[at..at + n_off],
                    );
                }
            }
            self.wsum[a] = 0.0;
            for l in 0..LANES {
                self.buf[l][a].clear();
            }
        }
        if spectrum {
            self.spec_kept.push((self.blocks, spec, centre));
            if self.spec_kept.len() >= 2 * SPECTRUM_BLOCKS {
                self.spec_stride *= 2;
                let stride = self.spec_stride;
                self.spec_kept.retain(|(b, _, _)| b.is_multiple_of(stride));
            }
        }
        self.blocks += 1;
    }

    /// The figures' series.
    fn record(
        &mut self,
        t: f64,
        after: bool,
        truth: Option<&TruthRow>,
        outs: Option<&[rlg_estimator::AxisOutput; 3]>,
        (crossing, truth_prev): (&[Option<f64>; 3], &[f64; 3]),
    ) {
        let deg = 180.0 / std::f64::consts::PI;
        let mut frame = Frame {
            t,
            truth: if truth.is_some() { self.truth } else { NAN3 },
            stripped: self.sum[EST],
            trapped: self.sum[TRAP],
            cycle_t: NAN3,
            cycle_ref: NAN3,
        };
        for a in 0..3 {
            if let Some(f) = crossing[a] {
                frame.cycle_t[a] = t - (1.0 - f) / self.rate_hz;
                frame.cycle_ref[a] = if truth.is_some() {
                    truth_prev[a] + f * (self.truth[a] - truth_prev[a])
                } else {
                    self.sum[EST][a] - (1.0 - f) * self.d[EST][a]
                };
            }
        }
        for a in 0..3 {
            self.angle[0][a].push(t, self.sum[EST][a] * deg);
            self.angle[1][a].push(t, self.sum[TRAP][a] * deg);
            if truth.is_some() {
                self.angle[2][a].push(t, self.truth[a] * deg);
            }
        }
        if !after {
            return;
        }
        if let Some(o) = outs {
            for a in 0..3 {
                // bias: V/F counts per sample -> deg/s of V/F-equivalent rate
                let bias_dps = self.vf_arcsec[a] * self.rate_hz / 3600.0;
                let e = &mut self.estimates;
                e[0][a].push(t, o[a].k_gain);
                e[2][a].push(t, o[a].bias_counts * bias_dps);
                e[4][a].push(t, o[a].freq_hz - self.nominal_hz[a]);
                e[6][a].push(t, o[a].phase_rad * deg);
                if let Some(tr) = truth {
                    e[1][a].push(t, tr.k[a]);
                    e[3][a].push(t, tr.bias_counts[a] * bias_dps);
                    e[5][a].push(t, tr.dither_hz[a] - self.nominal_hz[a]);
                    e[7][a].push(t, tr.lag_rad[a] * deg);
                }
            }
        }
        if t < self.warmup_s + ZOOM_S {
            self.start.push(frame);
        }
        self.end.push_back(frame);
        if self.end.len() > self.end_len {
            self.end.pop_front();
        }
        // the rapid window: largest |rate| over a short span of the reference
        let reference = if truth.is_some() {
            self.truth
        } else {
            self.sum[TRAP]
        };
        self.hist.push_back(reference);
        if self.hist.len() > self.hist_len {
            self.hist.pop_front();
        }
        let full = self.hist.len() == self.hist_len;
        let span_s = (self.hist_len - 1) as f64 / self.rate_hz;
        for a in 0..3 {
            let rate = match self.hist.front() {
                Some(old) if full => (reference[a] - old[a]).abs() / span_s,
                _ => 0.0,
            };
            self.peaks[a].push(frame, rate, full);
        }
    }

    /// Ends the run: the table and the figures' data.
    pub fn finish(mut self) -> RunResult {
        let deg = 180.0 / std::f64::consts::PI;
        let dur_after = self.after as f64 / self.rate_hz;
        let trap_row = MethodId::Trapping.index();
        let cyc_row = MethodId::TrappingCycles.index();
        // settle every constant (runs shorter than warm-up + settling)
        for a in 0..3 {
            if self.has_truth {
                let c = self.errors[cyc_row][a].settle();
                self.errors[trap_row][a].settle_with(c);
            }
            for row in &mut self.errors {
                row[a].settle();
            }
        }
        let mut rows = Vec::new();
        for m in MethodId::ALL {
            let present = match m {
                MethodId::Oracle | MethodId::TrappingCycles => self.has_truth,
                _ => true,
            };
            if !present {
                continue;
            }
            for a in 0..3 {
                let er = &self.errors[m.index()][a];
                let st = er.stats();
                let reference = !self.has_truth && m == MethodId::Trapping;
                let errors = (!reference && !st.is_empty()).then(|| ErrorSummary {
                    n: st.len(),
                    max_pulses: st.max_abs(),
                    rms_pulses: st.rms(),
                    max_arcsec: st.max_abs() * self.arcsec[a],
                    rms_arcsec: st.rms() * self.arcsec[a],
                    drift_deg_h: st.drift_pulses_per_s().map(|b| b * self.arcsec[a]),
                    offset_pulses: er.offset().unwrap_or(0.0),
                });
                let lane = LANE_ROWS.iter().position(|l| *l == m);
                let trapping = matches!(m, MethodId::Trapping | MethodId::TrappingCycles);
                let output_rate_hz = if trapping {
                    self.crossings_after[a] as f64 / dur_after.max(f64::MIN_POSITIVE)
                } else {
                    self.rate_hz
                };
                let lag_design_ms = if trapping && output_rate_hz > 0.0 {
                    // the held value is on average half a cycle old (the
                    // crossing lies within its emitting sample, and the value
                    // is then held for the samples of one cycle)
                    1e3 * 0.5 / output_rate_hz
                } else {
                    0.0
                };
                let min_std = LAG_MIN_RATE_DPS * 3600.0 / self.arcsec[a];
                rows.push(MethodRow {
                    method: m,
                    axis: Axis::ALL[a],
                    errors,
                    residual_counts: lane
                        .filter(|_| self.blocks > 0)
                        .map(|l| self.residual_sum[l][a] / self.blocks as f64),
                    output_rate_hz,
                    lag_design_ms,
                    lag_fit_ms: if self.has_truth {
                        st.lag_s(min_std).map(|s| 1e3 * s)
                    } else {
                        None
                    },
                    invalid: lane.map_or(0, |l| self.invalid[l][a]),
                });
            }
        }
        // trapped series shifted by its start constant (with truth), or onto
        // the stripped angle (without)
        let shift_rad: [f64; 3] = std::array::from_fn(|a| {
            let c = if self.has_truth {
                -self.errors[trap_row][a].offset().unwrap_or(0.0)
            } else {
                self.errors[MethodId::Estimator.index()][a]
                    .offset()
                    .unwrap_or(0.0)
            };
            c * self.w_rad[a]
        });
        let shift_frames = |v: &mut [Frame]| {
            for f in v {
                for a in 0..3 {
                    f.trapped[a] += shift_rad[a];
                }
            }
        };
        let buckets = |d: &Decimator, shift: f64| -> Vec<Bucket> {
            d.buckets().into_iter().map(|b| b.shifted(shift)).collect()
        };
        let mut fig = FigureData::default();
        for a in 0..3 {
            fig.angle_deg[0][a] = buckets(&self.angle[0][a], 0.0);
            fig.angle_deg[1][a] = buckets(&self.angle[1][a], shift_rad[a] * deg);
            fig.angle_deg[2][a] = buckets(&self.angle[2][a], 0.0);
            for (i, d) in self.estimates.iter().enumerate() {
                fig.estimates[i][a] = buckets(&d[a], 0.0);
            }
            // the raw errors less the constants of their rows
            let (c0, c2) = if self.has_truth {
                (0.0, self.errors[cyc_row][a].offset().unwrap_or(0.0))
            } else {
                (
                    self.errors[MethodId::Estimator.index()][a]
                        .offset()
                        .unwrap_or(0.0),
                    0.0,
                )
            };
            fig.error_pulses[0][a] = buckets(&self.error[0][a], -c0);
            fig.error_pulses[1][a] = buckets(&self.error[1][a], 0.0);
            fig.error_pulses[2][a] = buckets(&self.error[2][a], -c2);
        }
        fig.start = std::mem::take(&mut self.start);
        shift_frames(&mut fig.start);
        fig.end = self.end.drain(..).collect();
        shift_frames(&mut fig.end);
        for a in 0..3 {
            self.peaks[a].finish();
            let (w, i) = self.peaks[a].window();
            let mut frames = w.to_vec();
            shift_frames(&mut frames);
            fig.rapid[a] = RapidWindow {
                frames,
                peak: i,
                rate_dps: self.peaks[a].best().max(0.0) * deg,
            };
        }
        fig.spectrum = self.spectrum();
        RunResult {
            has_truth: self.has_truth,
            rate_hz: self.rate_hz,
            samples: self.samples,
            duration_s: self.t_last,
            warmup_s: self.warmup_s,
            nominal_hz: self.nominal_hz,
            rlg_pulse_arcsec: self.arcsec,
            rows,
            figures: fig,
        }
    }

    fn spectrum(&self) -> Spectrum {
        let n_off = self.spec_offsets.len();
        let kept = self.spec_kept.len();
        let mut lanes = Vec::new();
        for (i, &l) in SPECTRUM_LANES.iter().enumerate() {
            if l == ORACLE && !self.has_truth {
                continue;
            }
            let amp: [Vec<f64>; 3] = std::array::from_fn(|a| {
                let at = (i * 3 + a) * n_off;
                (0..n_off)
                    .map(|j| {
                        self.spec_kept
                            .iter()
                            .map(|(_, s, _)| s[at + j])
                            .sum::<f64>()
                            / kept.max(1) as f64
                    })
                    .collect()
            });
            lanes.push((LANE_ROWS[l], amp));
        }
        let center_hz = std::array::from_fn(|a| {
            self.spec_kept.iter().map(|(_, _, c)| c[a]).sum::<f64>() / kept.max(1) as f64
        });
        Spectrum {
            offsets_hz: self.spec_offsets.clone(),
            lanes,
            blocks: kept,
            center_hz,
        }
    }
}
