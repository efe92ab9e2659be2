//! The report's measurements as pure, allocation-light accumulators: error
//! statistics with drift and lag fits, the residual-dither tone, the
//! spectrum around a dither frequency, min/max decimation of long series for
//! plotting, and the capture of the window around a peak.
//!
//! Conventions: errors in RLG pulses, times in s, rates in pulses/s,
//! frequencies in rad/sample where named `w`.

use std::collections::VecDeque;

/// Least-squares line `y = a + b x` by running co-moments (Welford), stable
/// over millions of points.
///
/// Math note: `b = C_xy / C_xx` with `C_xy = sum (x - mean x)(y - mean y)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct LineFit {
    n: f64,
    mean_x: f64,
    mean_y: f64,
    c_xx: f64,
    c_xy: f64,
}

impl LineFit {
    /// Adds the point `(x, y)`.
    pub fn push(&mut self, x: f64, y: f64) {
        self.n += 1.0;
        let dx = x - self.mean_x;
        self.mean_x += dx / self.n;
        self.mean_y += (y - self.mean_y) / self.n;
        self.c_xx += dx * (x - self.mean_x);
        self.c_xy += dx * (y - self.mean_y);
    }

    /// Slope `b`; `None` with fewer than two distinct `x`.
    pub fn slope(&self) -> Option<f64> {
        (self.n >= 2.0 && self.c_xx > 0.0).then(|| self.c_xy / self.c_xx)
    }

    /// Points added.
    pub fn len(&self) -> u64 {
        self.n as u64
    }

    /// No point added.
    pub fn is_empty(&self) -> bool {
        self.n == 0.0
    }
}

/// Least-squares fit `y = a + b t + c r` by running co-moments: the lag fit
/// of an error `y` on the reference rate `r`, with a drift `b t` beside it
/// so that a slow drift correlated with the motion does not pass for lag.
///
/// Math note: with centred co-moments `C`, `[C_tt C_tr; C_tr C_rr] [b; c] =
/// [C_ty; C_ry]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct RateFit {
    n: f64,
    m: [f64; 3],
    c_tt: f64,
    c_tr: f64,
    c_rr: f64,
    c_ty: f64,
    c_ry: f64,
}

impl RateFit {
    /// Adds the point `(t, r, y)`.
    pub fn push(&mut self, t: f64, r: f64, y: f64) {
        self.n += 1.0;
        let d = [t - self.m[0], r - self.m[1], y - self.m[2]];
        for (m, d) in self.m.iter_mut().zip(d) {
            *m += d / self.n;
        }
        let e = [t - self.m[0], r - self.m[1], y - self.m[2]];
        self.c_tt += d[0] * e[0];
        self.c_tr += d[0] * e[1];
        self.c_rr += d[1] * e[1];
        self.c_ty += d[0] * e[2];
        self.c_ry += d[1] * e[2];
    }

    /// Standard deviation of `r` (population).
    pub fn std_r(&self) -> f64 {
        if self.n > 0.0 {
            (self.c_rr / self.n).sqrt()
        } else {
            0.0
        }
    }

    /// The rate coefficient `c`; `None` if `t` and `r` do not separate.
    pub fn rate_coefficient(&self) -> Option<f64> {
        let det = self.c_tt * self.c_rr - self.c_tr * self.c_tr;
        (self.n >= 3.0 && det > 1e-12 * self.c_tt * self.c_rr)
            .then(|| (self.c_tt * self.c_ry - self.c_tr * self.c_ty) / det)
    }
}

/// Statistics of an integrated-angle error series `e_k` (pulses) at times
/// `t_k` (s), with the reference rate `r_k` (pulses/s) when known.
///
/// * max `= max_k |e_k|`, RMS `= sqrt(sum e_k^2 / n)`;
/// * drift `= d e / d t` by least squares over all points (pulses/s; times
///   the RLG pulse weight in arcsec it is deg/h, since 1 arcsec/s = 1 deg/h);
/// * lag `tau`: the least-squares fit `e_k = c + d t_k - tau r_k` ([`RateFit`];
///   an output delayed by `tau` lags the reference by `tau r` to first
///   order).
#[derive(Debug, Clone, Copy, Default)]
pub struct ErrorStats {
    max_abs: f64,
    sum_sq: f64,
    n: u64,
    drift: LineFit,
    lag: RateFit,
}

impl ErrorStats {
    /// Adds `e` (pulses) at `t` (s), with the reference rate `r` (pulses/s).
    pub fn push(&mut self, t: f64, e: f64, r: Option<f64>) {
        self.max_abs = self.max_abs.max(e.abs());
        self.sum_sq += e * e;
        self.n += 1;
        self.drift.push(t, e);
        if let Some(r) = r {
            self.lag.push(t, r, e);
        }
    }

    /// Points added.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// No point added.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `max |e|`, pulses.
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }

    /// `sqrt(mean e^2)`, pulses.
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.n.max(1) as f64).sqrt()
    }

    /// Least-squares slope of `e` over `t`, pulses/s.
    pub fn drift_pulses_per_s(&self) -> Option<f64> {
        self.drift.slope()
    }

    /// Lag `tau` (s) of the fit `e = c + d t - tau r`, if the reference
    /// rate's standard deviation reaches `min_rate_std` (pulses/s): without
    /// motion a lag has nothing to show in.
    pub fn lag_s(&self, min_rate_std: f64) -> Option<f64> {
        if self.lag.std_r() < min_rate_std {
            return None;
        }
        self.lag.rate_coefficient().map(|c| -c)
    }
}

/// A constant to remove from an error series, estimated as the mean error
/// over a settling interval `[start, until)`, with the statistics of the
/// corrected series (points before the constant is known are held back and
/// replayed).
///
/// Used where the reference carries an unknown constant: trapping's sum of
/// RLG counts since the start includes `-theta_d(0)`, the dither angle at
/// the first sample, which no method can know.
#[derive(Debug, Clone, Default)]
pub struct OffsetErrors {
    until: f64,
    sum: f64,
    count: u64,
    offset: Option<f64>,
    pending: Vec<(f64, f64, Option<f64>)>,
    stats: ErrorStats,
}

impl OffsetErrors {
    /// The constant is the mean of the errors at `t < until`.
    pub fn new(until: f64) -> Self {
        Self {
            until,
            ..Self::default()
        }
    }

    /// Adds the raw error `e` at `t` (see [`ErrorStats::push`]).
    pub fn push(&mut self, t: f64, e: f64, r: Option<f64>) {
        if self.offset.is_none() && t < self.until {
            self.sum += e;
            self.count += 1;
            self.pending.push((t, e, r));
            return;
        }
        let c = self.settle();
        self.stats.push(t, e - c, r);
    }

    /// Fixes the constant (mean so far, 0 without points) and replays the
    /// held-back points; returns it.
    pub fn settle(&mut self) -> f64 {
        let c = if self.count > 0 {
            self.sum / self.count as f64
        } else {
            0.0
        };
        self.settle_with(c)
    }

    /// Fixes the constant to `c` (unless already fixed) and replays the
    /// held-back points; returns the constant in force.
    pub fn settle_with(&mut self, c: f64) -> f64 {
        if let Some(c) = self.offset {
            return c;
        }
        self.offset = Some(c);
        for (t, e, r) in std::mem::take(&mut self.pending) {
            self.stats.push(t, e - c, r);
        }
        c
    }

    /// The constant, once settled.
    pub fn offset(&self) -> Option<f64> {
        self.offset
    }

    /// Statistics of `e - c` (call [`OffsetErrors::settle`] first).
    pub fn stats(&self) -> &ErrorStats {
        &self.stats
    }
}

/// `cos(w k)`, `sin(w k)` for `k = 0..n`: the kernel of [`tone_amplitude`],
/// shared by every method's block at one axis.
#[derive(Debug, Clone, Default)]
pub struct ToneKernel {
    cos: Vec<f64>,
    sin: Vec<f64>,
}

impl ToneKernel {
    /// Fills the kernel for `n` samples at `w` rad/sample.
    pub fn fill(&mut self, w: f64, n: usize) {
        self.cos.clear();
        self.sin.clear();
        for k in 0..n {
            let p = w * k as f64;
            self.cos.push(p.cos());
            self.sin.push(p.sin());
        }
    }

    /// `|2/n sum x_k e^{-j w k}|` (see [`tone_amplitude`]).
    pub fn amplitude(&self, x: &[f64]) -> f64 {
        let (mut re, mut im) = (0.0, 0.0);
        for ((v, c), s) in x.iter().zip(&self.cos).zip(&self.sin) {
            re += v * c;
            im -= v * s;
        }
        2.0 * (re * re + im * im).sqrt() / x.len().max(1) as f64
    }
}

/// Amplitude of the tone at `w` rad/sample in `x` (a rectangular-window
/// DFT at one frequency, as the estimator tests measure residual dither):
/// `A = |2/n sum_k x_k e^{-j w k}|`. A sinusoid of amplitude `A` at `w`
/// reads `A` when the block holds whole cycles.
pub fn tone_amplitude(x: &[f64], w: f64) -> f64 {
    let mut k = ToneKernel::default();
    k.fill(w, x.len());
    k.amplitude(x)
}

/// Offsets of the spectrum grid from the dither frequency, Hz.
pub fn spectrum_offsets_hz(half_width_hz: f64, step_hz: f64) -> Vec<f64> {
    let n = (half_width_hz / step_hz).round() as i64;
    (-n..=n).map(|i| i as f64 * step_hz).collect()
}

/// Hann-windowed amplitude spectrum of `x` at `w0 + 2 pi df / rate` for
/// each offset `df` of `offsets_hz`, added into `acc`:
/// `A(f) = |2 / sum h_k * sum_k h_k x_k e^{-j w k}|`, `h_k` the Hann window
/// (a sinusoid of amplitude `A` at `f` reads `A`). Goertzel recursion per
/// frequency: `s_k = h_k x_k + 2 cos w s_{k-1} - s_{k-2}`.
pub fn add_hann_spectrum(x: &[f64], w0: f64, rate_hz: f64, offsets_hz: &[f64], acc: &mut [f64]) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let h: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / (n - 1) as f64).cos())
        .collect();
    let norm = 2.0 / h.iter().sum::<f64>();
    for (df, a) in offsets_hz.iter().zip(acc.iter_mut()) {
        let w = w0 + std::f64::consts::TAU * df / rate_hz;
        let c = 2.0 * w.cos();
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for (v, hk) in x.iter().zip(&h) {
            let s0 = hk * v + c * s1 - s2;
            s2 = s1;
            s1 = s0;
        }
        // |X(w)|^2 = s1^2 + s2^2 - 2 cos w s1 s2
        let p = s1 * s1 + s2 * s2 - c * s1 * s2;
        *a += norm * p.max(0.0).sqrt();
    }
}

/// One bucket of a decimated series: first and last time, min, max and
/// mean value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bucket {
    /// Time of the first point, s.
    pub t0: f64,
    /// Time of the last point, s.
    pub t1: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Sum of the values.
    pub sum: f64,
    /// Points.
    pub n: u64,
}

impl Bucket {
    fn merge(self, o: Bucket) -> Bucket {
        Bucket {
            t0: self.t0,
            t1: o.t1,
            min: self.min.min(o.min),
            max: self.max.max(o.max),
            sum: self.sum + o.sum,
            n: self.n + o.n,
        }
    }

    /// Mean of the values.
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }

    /// The bucket with every value moved by `d`.
    pub fn shifted(self, d: f64) -> Bucket {
        Bucket {
            min: self.min + d,
            max: self.max + d,
            sum: self.sum + d * self.n as f64,
            ..self
        }
    }
}

/// Min/max decimation of a series of unknown length into between `target`
/// and `2 target` buckets of equal point count (buckets pair up and the
/// count per bucket doubles whenever `2 target` are full), so that a plot
/// `target` pixels wide shows every extreme of millions of points.
#[derive(Debug, Clone)]
pub struct Decimator {
    target: usize,
    per_bucket: u64,
    in_current: u64,
    current: Option<Bucket>,
    done: Vec<Bucket>,
}

impl Decimator {
    /// For a plot about `target` pixels wide (at least 1).
    pub fn new(target: usize) -> Self {
        Self {
            target: target.max(1),
            per_bucket: 1,
            in_current: 0,
            current: None,
            done: Vec::with_capacity(2 * target.max(1) + 1),
        }
    }

    /// Adds the value `v` at `t` (non-finite values are skipped).
    pub fn push(&mut self, t: f64, v: f64) {
        if !v.is_finite() {
            return;
        }
        let b = Bucket {
            t0: t,
            t1: t,
            min: v,
            max: v,
            sum: v,
            n: 1,
        };
        self.current = Some(match self.current {
            Some(c) => c.merge(b),
            None => b,
        });
        self.in_current += 1;
        if self.in_current == self.per_bucket {
            if let Some(c) = self.current.take() {
                self.done.push(c);
            }
            self.in_current = 0;
            if self.done.len() >= 2 * self.target {
                self.done = self
                    .done
                    .chunks(2)
                    .map(|p| p[1..].iter().fold(p[0], |a, &b| a.merge(b)))
                    .collect();
                self.per_bucket *= 2;
            }
        }
    }

    /// The buckets so far (the partial last one included).
    pub fn buckets(&self) -> Vec<Bucket> {
        let mut v = self.done.clone();
        v.extend(self.current);
        v
    }

    /// No point added.
    pub fn is_empty(&self) -> bool {
        self.done.is_empty() && self.current.is_none()
    }
}

/// Keeps the `2 half + 1` items around the largest score seen (among the
/// items pushed as eligible), in one pass with `O(half)` memory.
#[derive(Debug, Clone)]
pub struct PeakCapture<T: Clone> {
    half: usize,
    ring: VecDeque<T>,
    best: f64,
    since_best: Option<usize>,
    window: Vec<T>,
    best_index: usize,
}

impl<T: Clone> PeakCapture<T> {
    /// Windows of `half` items either side of the peak.
    pub fn new(half: usize) -> Self {
        Self {
            half,
            ring: VecDeque::with_capacity(2 * half + 2),
            best: f64::NEG_INFINITY,
            since_best: None,
            window: Vec::new(),
            best_index: 0,
        }
    }

    /// Adds `item` with its `score` (ignored unless `eligible` and finite).
    pub fn push(&mut self, item: T, score: f64, eligible: bool) {
        self.ring.push_back(item);
        if self.ring.len() > 2 * self.half + 1 {
            self.ring.pop_front();
        }
        if eligible && score.is_finite() && score > self.best {
            self.best = score;
            self.since_best = Some(0);
        } else if let Some(p) = self.since_best {
            self.since_best = Some(p + 1);
        }
        if self.since_best == Some(self.half) {
            self.snapshot();
        }
    }

    fn snapshot(&mut self) {
        if let Some(p) = self.since_best.take() {
            let skip = self.ring.len().saturating_sub(p + 1 + self.half);
            self.window = self.ring.iter().skip(skip).cloned().collect();
            self.best_index = self.window.len().saturating_sub(p + 1);
        }
    }

    /// Ends the stream: a peak closer to the end than `half` keeps the
    /// items up to the end.
    pub fn finish(&mut self) {
        self.snapshot();
    }

    /// The window around the peak (empty if nothing was eligible) and the
    /// peak's index in it.
    pub fn window(&self) -> (&[T], usize) {
        (&self.window, self.best_index)
    }

    /// The peak score (`-inf` if nothing was eligible).
    pub fn best(&self) -> f64 {
        self.best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_fit_recovers_slope_of_a_noisy_line() {
        let mut sut = LineFit::default();
        for k in 0..10_000 {
            let x = k as f64 * 0.5 + 1000.0;
            let noise = if k % 2 == 0 { 0.3 } else { -0.3 };
            sut.push(x, 2.0 - 0.25 * x + noise);
        }
        let b = sut.slope().expect("slope");
        assert!((b + 0.25).abs() < 1e-6, "{b}");
    }

    #[test]
    fn error_stats_give_max_rms_drift_and_lag() {
        let mut sut = ErrorStats::default();
        // an output delayed by 2 ms on a reference moving at +-500 pulses/s
        for k in 0..4000 {
            let t = k as f64 * 0.001;
            let r = 500.0 * (std::f64::consts::TAU * t).sin();
            sut.push(t, 1.0 + 0.5 * t - 0.002 * r, Some(r));
        }
        let lag = sut.lag_s(1.0).expect("lag");
        assert!((lag - 0.002).abs() < 1e-4, "{lag}");
        assert!(sut.max_abs() > 2.9 && sut.max_abs() < 4.1);
        assert!(sut.lag_s(1e6).is_none(), "no lag without motion");
        assert!(sut.drift_pulses_per_s().is_some());
    }

    #[test]
    fn offset_errors_remove_the_settling_mean_from_every_point() {
        let mut sut = OffsetErrors::new(1.0);
        for k in 0..200 {
            let t = k as f64 * 0.01;
            sut.push(t, 7.0 + if k % 2 == 0 { 0.5 } else { -0.5 }, None);
        }
        sut.settle();
        assert_eq!(sut.offset(), Some(7.0));
        assert_eq!(sut.stats().len(), 200);
        assert!((sut.stats().max_abs() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn tone_amplitude_reads_a_sinusoids_amplitude() {
        let w = std::f64::consts::TAU * 412.0 / 2000.0;
        let x: Vec<f64> = (0..2000)
            .map(|k| 0.7 * (w * k as f64 + 0.3).cos() + 5.0)
            .collect();
        assert!((tone_amplitude(&x, w) - 0.7).abs() < 1e-3);
    }

    #[test]
    fn hann_spectrum_peaks_at_the_tone_with_its_amplitude() {
        let rate = 2000.0;
        let w0 = std::f64::consts::TAU * 412.3 / rate;
        let x: Vec<f64> = (0..2000)
            .map(|k| 0.5 * (w0 * k as f64 + 1.0).sin() + 100.0)
            .collect();
        let off = spectrum_offsets_hz(10.0, 0.5);
        let mut acc = vec![0.0; off.len()];
        add_hann_spectrum(&x, w0, rate, &off, &mut acc);
        let mid = off.len() / 2;
        assert!((acc[mid] - 0.5).abs() < 0.01, "{}", acc[mid]);
        assert!(acc[0] < 0.01 && acc[off.len() - 1] < 0.01);
    }

    #[test]
    fn decimator_keeps_every_extreme_within_twice_the_target() {
        let mut sut = Decimator::new(100);
        for k in 0..1_000_003u64 {
            let v = if k == 777_777 { 1e6 } else { (k % 10) as f64 };
            sut.push(k as f64, v);
        }
        let b = sut.buckets();
        assert!(b.len() >= 100 && b.len() <= 201, "{}", b.len());
        assert_eq!(b.iter().map(|x| x.max).fold(0.0, f64::max), 1e6);
        assert_eq!(b[0].t0, 0.0);
        assert_eq!(b[b.len() - 1].t1, 1_000_002.0);
    }

    #[test]
    fn peak_capture_centres_the_largest_score() {
        let mut sut = PeakCapture::new(5);
        for k in 0..100usize {
            let score = if k == 40 {
                10.0
            } else if k == 95 {
                3.0
            } else {
                1.0
            };
            sut.push(k, score, true);
        }
        sut.finish();
        let (w, i) = sut.window();
        assert_eq!(w, &(35..=45).collect::<Vec<_>>()[..]);
        assert_eq!(w[i], 40);
        // a peak at the very end keeps what there is
        let mut sut = PeakCapture::new(5);
        for k in 0..10usize {
            sut.push(k, k as f64, true);
        }
        sut.finish();
        let (w, i) = sut.window();
        assert_eq!(w[i], 9);
        assert_eq!(w.len(), 6);
    }
}
