//! `AxisEstimator::update` performs no heap allocation after construction.
//!
//! A counting global allocator (`rlg_alloc_count`, wrapping `System`) counts
//! every `alloc`, `alloc_zeroed`, `realloc` and `dealloc` made by the test
//! thread while it is armed. All inputs are generated (simulator, merging, gaps) and every
//! estimator is constructed before arming; the armed region covers warm-up,
//! convergence (the warm-up replay), CSV gaps (short and longer than a
//! window), multi-period samples (`span` 2..=4, while warming and while
//! converged), a cold `restart(None)` mid-run with a second convergence, and
//! a warm restart.
//!
//! Only the arming thread is counted (thread-local flag), so allocations of
//! the test harness or of tests running in parallel cannot leak into the
//! count.

use gyro_sim::{Scenario, Simulator, StreamFaults};
use rlg_estimator::{
    AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings, State, WarmStart, WindowKind,
};

#[global_allocator]
static GLOBAL: rlg_alloc_count::Counting = rlg_alloc_count::Counting;

/// Counts the allocations (and frees) of the current thread during `f`.
fn count<R>(f: impl FnOnce() -> R) -> (u64, u64, R) {
    let (r, n) = rlg_alloc_count::count(f);
    (n.allocs, n.frees, r)
}

const RATE_HZ: f64 = 2000.0;
/// A gap longer than a window (0.25 s = 500 rows), at this time, s.
const LONG_GAP_AT_S: f64 = 5.0;
const LONG_GAP_ROWS: u64 = 1200;
/// Cold restart at this time, s.
const COLD_RESTART_AT_S: f64 = 7.0;
/// Warm restart at this time, s.
const WARM_RESTART_AT_S: f64 = 12.0;
const DURATION_S: f64 = 14.0;

#[derive(Debug, Clone, Copy)]
enum Step {
    Sample(AxisInput),
    ColdRestart,
    WarmRestart,
}

/// The input stream of one axis: the paper gyro with dropped rows (CSV gaps
/// of 1..=3 rows), one gap longer than a window, and samples merged into
/// `span` 2, 3, 4 (latched counters) every 97 samples, plus the restarts.
fn steps(axis: usize) -> Vec<Step> {
    let mut cfg = Scenario::Paper.config(11 + axis as u64);
    cfg.duration_s = DURATION_S;
    cfg.faults = StreamFaults {
        drop_fraction: 0.002,
        drop_burst_max: 3,
    };
    let raw: Vec<AxisInput> = Simulator::new(&cfg)
        .expect("valid simulator config")
        .map(|(s, _)| AxisInput::from_sample(&s, rlg_types::Axis::ALL[axis]))
        .collect();
    let at = |t: f64| (t * RATE_HZ) as u64;
    let mut out = Vec::with_capacity(raw.len() + 2);
    let mut i = 0;
    let mut merges = 0usize;
    let (mut cold, mut warm) = (false, false);
    let mut carry = 0u32;
    while i < raw.len() {
        let mut s = raw[i];
        i += 1;
        if s.seq >= at(LONG_GAP_AT_S) && s.seq < at(LONG_GAP_AT_S) + LONG_GAP_ROWS {
            // dropped: its pulses are lost, the next kept row reports them
            carry += 1 + s.missing;
            continue;
        }
        s.missing += std::mem::take(&mut carry);
        if !cold && s.seq >= at(COLD_RESTART_AT_S) {
            out.push(Step::ColdRestart);
            cold = true;
        }
        if !warm && s.seq >= at(WARM_RESTART_AT_S) {
            out.push(Step::WarmRestart);
            warm = true;
        }
        if s.seq.is_multiple_of(97) {
            let span = 2 + (merges % 3) as u32;
            let mut m = 1;
            while m < span && i < raw.len() && raw[i].missing == 0 {
                s.seq = raw[i].seq;
                s.rlg += raw[i].rlg;
                s.vf += raw[i].vf;
                i += 1;
                m += 1;
            }
            s.span = m;
            merges += 1;
        }
        out.push(Step::Sample(s));
    }
    out
}

/// What the armed run saw (plain counters: no allocation).
#[derive(Debug, Default)]
struct Seen {
    samples: u64,
    convergences: u32,
    converged_before_cold_restart: bool,
    converged_after_cold_restart: bool,
    converged_after_warm_restart: bool,
    gaps_warming: u64,
    gaps_converged: u64,
    long_gaps: u64,
    spans_warming: [u64; 5],
    spans_converged: [u64; 5],
    restarted_flags: u32,
}

fn run(est: &mut AxisEstimator, steps: &[Step]) -> Seen {
    let mut seen = Seen::default();
    let mut prev = State::Warming;
    let mut phase = 0; // 0: before cold restart, 1: after it, 2: after warm restart
    let mut last_out = None;
    let mut sum = 0.0;
    for st in steps {
        match *st {
            Step::Sample(i) => {
                let state_before = est.state();
                let o = est.update(i);
                sum += o.dtheta_counts;
                seen.samples += 1;
                if o.restarted {
                    seen.restarted_flags += 1;
                }
                let warming = state_before == State::Warming;
                if i.missing > 0 {
                    if warming {
                        seen.gaps_warming += 1;
                    } else {
                        seen.gaps_converged += 1;
                    }
                    if u64::from(i.missing) > est.config().n_window as u64 {
                        seen.long_gaps += 1;
                    }
                }
                let span = i.span.min(4) as usize;
                if warming {
                    seen.spans_warming[span] += 1;
                } else {
                    seen.spans_converged[span] += 1;
                }
                if prev == State::Warming && o.state == State::Converged {
                    seen.convergences += 1;
                }
                if o.state == State::Converged {
                    match phase {
                        0 => seen.converged_before_cold_restart = true,
                        1 => seen.converged_after_cold_restart = true,
                        _ => seen.converged_after_warm_restart = true,
                    }
                }
                prev = o.state;
                last_out = Some(o);
            }
            Step::ColdRestart => {
                est.restart(None);
                prev = State::Warming;
                phase = 1;
            }
            Step::WarmRestart => {
                let o = last_out.expect("samples before the warm restart");
                est.restart(Some(WarmStart {
                    k_gain: o.k_gain,
                    bias_counts: o.bias_counts,
                    freq_hz: o.freq_hz,
                    phase_rad: o.phase_rad,
                }));
                prev = State::Warming;
                phase = 2;
            }
        }
    }
    std::hint::black_box(sum);
    seen
}

fn settings(axis: usize, window: WindowKind, ramp: bool) -> EstimatorConfig {
    let a = &Scenario::paper_axes()[axis];
    let mut s = EstimatorSettings::with_defaults(
        RATE_HZ,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    );
    s.window = window;
    s.ramp = ramp;
    EstimatorConfig::new(s).expect("valid settings")
}

#[test]
fn update_never_allocates() {
    // positive control: the armed counter sees an allocation (cloning an
    // estimator copies its buffers)
    let probe = AxisEstimator::new(settings(0, WindowKind::Rectangular, true));
    let (allocs, frees, copy) = count(|| probe.clone());
    assert!(allocs >= 1, "counting allocator not counting");
    let (_, frees_drop, ()) = count(|| drop(copy));
    assert!(
        frees + frees_drop >= 1,
        "counting allocator not counting frees"
    );
    let variants = [
        (WindowKind::Rectangular, true),
        (WindowKind::Exponential, true),
        (WindowKind::Rectangular, false),
    ];
    for axis in 0..3 {
        let steps = steps(axis);
        for &(window, ramp) in &variants {
            let mut est = AxisEstimator::new(settings(axis, window, ramp));
            let (allocs, frees, seen) = count(|| run(&mut est, &steps));
            let what = format!("axis {axis}, {window:?}, ramp {ramp}");
            eprintln!("{what}: {allocs} allocations, {frees} frees; {seen:?}");
            // the run covers what it claims to
            assert!(seen.converged_before_cold_restart, "{what}: {seen:?}");
            assert!(seen.converged_after_cold_restart, "{what}: {seen:?}");
            assert!(seen.converged_after_warm_restart, "{what}: {seen:?}");
            assert!(seen.convergences >= 3, "{what}: {seen:?}");
            assert_eq!(seen.restarted_flags, 3, "{what}: {seen:?}");
            assert!(seen.gaps_warming > 0, "{what}: {seen:?}");
            assert!(seen.gaps_converged > 0, "{what}: {seen:?}");
            assert!(seen.long_gaps > 0, "{what}: {seen:?}");
            for span in 2..=4 {
                assert!(seen.spans_warming[span] > 0, "{what}: {seen:?}");
                assert!(seen.spans_converged[span] > 0, "{what}: {seen:?}");
            }
            assert_eq!(allocs, 0, "{what}: update allocated");
            assert_eq!(frees, 0, "{what}: update freed memory");
        }
    }
}
