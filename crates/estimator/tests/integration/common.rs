//! Scenario harness: runs a simulator preset through a stripping method and
//! measures the integrated-angle error against the simulator's truth.
#![allow(dead_code)]

use gyro_sim::{SimConfig, Simulator, Truth};
use rlg_estimator::baselines::{AxisStripper, OracleStrip, TrueParams};
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings};

/// Error figures of one axis, in RLG pulses.
#[derive(Debug, Clone, Copy, Default)]
pub struct AxisErr {
    /// Max |integrated error| after warm-up.
    pub max: f64,
    /// RMS integrated error after warm-up.
    pub rms: f64,
    /// Integrated error at the end.
    pub last: f64,
    /// Samples after warm-up not flagged valid.
    pub invalid: u64,
    /// Residual dither amplitude: the error increments (stripped minus the
    /// true case increment, so that case motion at the dither frequency, a
    /// maneuver's vibration, is not counted) at the true dither frequency
    /// (Goertzel over 1 s blocks, mean), counts.
    pub residual_dither: f64,
}

/// The estimator configuration a user of this simulated gyro would write.
pub fn settings(cfg: &SimConfig, axis: usize) -> EstimatorSettings {
    let a = &cfg.axes[axis];
    EstimatorSettings::with_defaults(
        cfg.rate_hz,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    )
}

pub fn est_config(cfg: &SimConfig, axis: usize) -> EstimatorConfig {
    EstimatorConfig::new(settings(cfg, axis)).expect("valid settings")
}

pub fn input(s: &rlg_types::RawSample, axis: usize) -> AxisInput {
    AxisInput::from_sample(s, rlg_types::Axis::ALL[axis])
}

/// A method under test: strips one axis' sample (truth for oracles only).
pub type Method<'a> = Box<dyn FnMut(usize, AxisInput, &Truth) -> (f64, bool) + 'a>;

pub fn estimator(cfgs: [EstimatorConfig; 3]) -> Method<'static> {
    let mut e = cfgs.map(AxisEstimator::new);
    Box::new(move |a, i, _| {
        let o = e[a].update(i);
        (o.dtheta_counts, o.valid)
    })
}

pub fn boxed<S: AxisStripper + 'static>(mut s: [S; 3]) -> Method<'static> {
    Box::new(move |a, i, _| {
        let o = s[a].strip(i);
        (o.dtheta_counts, o.valid)
    })
}

pub fn oracle(cfgs: [EstimatorConfig; 3]) -> Method<'static> {
    let mut s = cfgs.map(|c| OracleStrip::new(&c));
    Box::new(move |a, i, t| {
        let o = s[a].strip_with(
            i,
            TrueParams {
                k_gain: t.k[a],
                bias_counts: t.vf_bias_counts[a],
                phase_rad: t.phase_lag_rad[a],
                freq_hz: t.dither_hz[a],
            },
        );
        (o.dtheta_counts, o.valid)
    })
}

/// Goertzel amplitude of `x` at `w` rad/sample: `|2/n sum x_k e^{-j w k}|`.
pub fn tone_amplitude(x: &[f64], w: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let p = w * k as f64;
        re += v * p.cos();
        im -= v * p.sin();
    }
    2.0 * (re * re + im * im).sqrt() / x.len() as f64
}

/// Runs `cfg` through `m`; errors after `warmup_s`. `every` is called with
/// (axis, t_s, error in pulses) for every sample after warm-up.
pub fn run(cfg: &SimConfig, m: Method<'_>, warmup_s: f64) -> [AxisErr; 3] {
    run_merged(cfg, m, warmup_s, 0.0, 0)
}

/// Like [`run`], but with probability `merge_p` a sample is merged with the
/// next one (latched counters after a lost CAN frame: one sample covering
/// `span = 2` periods with all their pulses).
pub fn run_merged(
    cfg: &SimConfig,
    m: Method<'_>,
    warmup_s: f64,
    merge_p: f64,
    seed: u64,
) -> [AxisErr; 3] {
    run_many(cfg, vec![m], warmup_s, merge_p, seed)[0]
}

/// Every method of `ms` on one simulation of `cfg` (as [`run_merged`]
/// each): the errors of each, in the order of `ms`.
pub fn run_many(
    cfg: &SimConfig,
    mut ms: Vec<Method<'_>>,
    warmup_s: f64,
    merge_p: f64,
    seed: u64,
) -> Vec<[AxisErr; 3]> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut pending: Option<rlg_types::RawSample> = None;
    let sim = Simulator::new(cfg)
        .expect("valid sim config")
        .filter_map(move |(s, t)| {
            let s = match pending.take() {
                Some(mut p) if s.missing == 0 => {
                    p.latch(&s);
                    p
                }
                _ => s,
            };
            if merge_p > 0.0 && s.seq > 20_000 && rng.random_bool(merge_p) {
                pending = Some(s);
                None
            } else {
                Some((s, t))
            }
        });
    let w_rlg: [f64; 3] =
        std::array::from_fn(|a| cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0);
    /// One method's running figures.
    #[derive(Default)]
    struct Tally {
        sum: [f64; 3],
        out: [AxisErr; 3],
        sq: [f64; 3],
        buf: [Vec<f64>; 3],
        amp_sum: [f64; 3],
    }
    let mut tallies: Vec<Tally> = ms.iter().map(|_| Tally::default()).collect();
    let mut n = 0u64;
    let block = cfg.rate_hz as usize;
    let mut wsum = [0.0f64; 3];
    let mut filled = 0usize;
    let mut blocks = 0usize;
    let mut case_prev = [0.0f64; 3];
    for (s, t) in sim {
        let after = t.t_s >= warmup_s;
        for a in 0..3 {
            let case = t.case_angle_rad[a] / w_rlg[a];
            let d_case = case - case_prev[a];
            case_prev[a] = case;
            let i = input(&s, a);
            for (m, y) in ms.iter_mut().zip(tallies.iter_mut()) {
                let (d, valid) = m(a, i, &t);
                y.sum[a] += d;
                let err = y.sum[a] - case;
                if after {
                    let o = &mut y.out[a];
                    o.max = o.max.max(err.abs());
                    y.sq[a] += err * err;
                    o.last = err;
                    if !valid {
                        o.invalid += 1;
                    }
                    y.buf[a].push(d - d_case);
                }
            }
            if after {
                wsum[a] += std::f64::consts::TAU * t.dither_hz[a] / cfg.rate_hz;
            }
        }
        if after {
            n += 1;
            filled += 1;
        }
        if filled == block {
            blocks += 1;
            for a in 0..3 {
                let w = wsum[a] / block as f64;
                for y in tallies.iter_mut() {
                    y.amp_sum[a] += tone_amplitude(&y.buf[a], w);
                    y.buf[a].clear();
                }
                wsum[a] = 0.0;
            }
            filled = 0;
        }
    }
    tallies
        .into_iter()
        .map(|mut y| {
            for a in 0..3 {
                y.out[a].rms = (y.sq[a] / n.max(1) as f64).sqrt();
                y.out[a].residual_dither = y.amp_sum[a] / blocks.max(1) as f64;
            }
            y.out
        })
        .collect()
}

/// Like [`run`] on a stream with CSV gaps (`cfg.faults.drop_fraction`):
/// the pulses of the missing rows are not in the recording (ICD §3), so the
/// reference is the true case angle less its change over the missing
/// periods (taken from the same run without the drops: the simulator's
/// other processes do not depend on them). Returns the errors and the
/// number of samples with at least one missing period before them.
pub fn run_gaps(cfg: &SimConfig, mut m: Method<'_>, warmup_s: f64) -> ([AxisErr; 3], u64) {
    let mut clean_cfg = cfg.clone();
    clean_cfg.faults.drop_fraction = 0.0;
    let clean: Vec<[f64; 3]> = Simulator::new(&clean_cfg)
        .expect("valid sim config")
        .map(|(_, t)| t.case_angle_rad)
        .collect();
    let w_rlg: [f64; 3] =
        std::array::from_fn(|a| cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0);
    let mut sum = [0.0f64; 3];
    let mut lost = [0.0f64; 3];
    let mut out = [AxisErr::default(); 3];
    let mut sq = [0.0f64; 3];
    let (mut n, mut gaps) = (0u64, 0u64);
    let mut prev_seq: Option<u64> = None;
    for (s, t) in Simulator::new(cfg).expect("valid sim config") {
        if s.missing > 0 {
            gaps += 1;
            if let Some(p) = prev_seq {
                // case rotation over the missing periods p+1 ..= seq-1
                for a in 0..3 {
                    lost[a] += clean[(s.seq - 1) as usize][a] - clean[p as usize][a];
                }
            }
        }
        prev_seq = Some(s.seq);
        let after = t.t_s >= warmup_s;
        for a in 0..3 {
            let (d, valid) = m(a, input(&s, a), &t);
            sum[a] += d;
            let err = sum[a] - (t.case_angle_rad[a] - lost[a]) / w_rlg[a];
            if after {
                out[a].max = out[a].max.max(err.abs());
                sq[a] += err * err;
                out[a].last = err;
                out[a].invalid += u64::from(!valid);
            }
        }
        n += u64::from(after);
    }
    for a in 0..3 {
        out[a].rms = (sq[a] / n.max(1) as f64).sqrt();
    }
    (out, gaps)
}

pub fn report(name: &str, e: &[AxisErr; 3]) {
    for (a, x) in e.iter().enumerate() {
        eprintln!(
            "{name:>16} axis {a}: max {:8.3} rms {:8.3} last {:8.3} pulses, invalid {}, residual dither {:.4} counts",
            x.max, x.rms, x.last, x.invalid, x.residual_dither
        );
    }
}

/// The integrated angle (RLG counts) per axis at every `seq >= from` (NaN
/// inside the span: periods `k0+1 ..= k0+m` latched into one sample), and
/// the outputs from `from` on not flagged valid.
pub fn latched_run(
    c: &[rlg_estimator::EstimatorConfig; 3],
    samples: &[rlg_types::RawSample],
    from: u64,
    k0: u64,
    m: u64,
) -> ([Vec<f64>; 3], u64) {
    let mut est = c.clone().map(rlg_estimator::AxisEstimator::new);
    let mut sum = [0.0f64; 3];
    let mut out: [Vec<f64>; 3] = Default::default();
    let mut invalid = 0;
    let mut pending: Option<rlg_types::RawSample> = None;
    let mut held = 0;
    for s in samples {
        let s = if m > 0 && s.seq > k0 && s.seq <= k0 + m {
            match pending.as_mut() {
                Some(p) => p.latch(s),
                None => pending = Some(*s),
            }
            if s.seq < k0 + m {
                held += 1;
                continue;
            }
            pending.take().unwrap_or(*s)
        } else {
            *s
        };
        for a in 0..3 {
            let o = est[a].update(input(&s, a));
            sum[a] += o.dtheta_counts;
            if s.seq >= from {
                out[a].extend(std::iter::repeat_n(f64::NAN, held));
                out[a].push(sum[a]);
                invalid += u64::from(!o.valid);
            }
        }
        held = 0;
    }
    (out, invalid)
}

/// Raises `worst[a]` to the largest `|run - base|` of axis `a` over the
/// samples both have (NaN inside a span: left out), RLG counts.
pub fn widen_worst(worst: &mut [f64; 3], run: &[Vec<f64>; 3], base: &[Vec<f64>; 3]) {
    for a in 0..3 {
        for (x, y) in run[a].iter().zip(&base[a]) {
            if !x.is_nan() {
                worst[a] = worst[a].max((x - y).abs());
            }
        }
    }
}
