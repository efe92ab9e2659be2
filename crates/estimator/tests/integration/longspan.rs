//! One long latched span, as a restarted driver or a long bus dropout
//! delivers it (ICD §3: `span` periods in one sample): no pulse may be lost,
//! and the error must return to that of the same run without the span.
//!
//! Why there is a transient at all (derived in `AxisEstimator::update_split`):
//! the span's totals are exact, but how the dither moved inside it is not
//! observable; the estimator's bias filter sees model rows there, and the
//! integrated error moves by about the filter's mean of the running
//! real-minus-model difference over the span's last window. The reconstruction
//! depends on the last window of rows and the level filter settling on
//! them, so after two windows of real rows and 0.4 s
//! (`EstimatorConfig::span_heal_periods`) the error is the fault-free run's
//! again, for any span length.
use crate::common;

use common::est_config;
use gyro_sim::{Scenario, Simulator};

/// Errors of one run, pulses, per axis.
#[derive(Debug, Clone, Copy, Default)]
struct SpanRun {
    /// Max |error| after the warm-up, whole run.
    max: [f64; 3],
    /// Max |error| from the span's end to the end of its hold
    /// ([`rlg_estimator::EstimatorConfig::span_heal_periods`]).
    transient: [f64; 3],
    /// Max |error| later than that.
    healed: [f64; 3],
    /// Error at the end of the run.
    last: [f64; 3],
    /// Outputs flagged valid from the span to the end of its hold.
    valid_in_transient: u64,
    /// Outputs not flagged valid later than that (after the warm-up).
    invalid_after: u64,
}

const WARMUP_S: f64 = 5.0;

/// The daemon's simulated gyro (`Scenario::Demo`) at 2 kHz for `duration_s`;
/// the periods `k0+1 ..= k0+m` arrive as one latched sample (`m = 0`: none).
/// Returns the errors and the span's hold, periods.
fn run(seed: u64, duration_s: f64, k0: u64, m: u64) -> (SpanRun, u64) {
    let mut cfg = Scenario::Demo.config(seed);
    cfg.rate_hz = 2000.0;
    cfg.duration_s = duration_s;
    let c: [_; 3] = std::array::from_fn(|a| est_config(&cfg, a));
    let n = c[0].span_heal_periods() as u64;
    let mut est = c.map(rlg_estimator::AxisEstimator::new);
    let w: [f64; 3] =
        std::array::from_fn(|a| cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0);
    let mut pending: Option<rlg_types::RawSample> = None;
    let mut sum = [0.0f64; 3];
    let mut r = SpanRun::default();
    for (s, t) in Simulator::new(&cfg).expect("sim config") {
        let s = if m > 0 && s.seq > k0 && s.seq <= k0 + m {
            match pending.as_mut() {
                Some(p) => p.latch(&s),
                None => pending = Some(s),
            }
            if s.seq < k0 + m {
                continue;
            }
            pending.take().expect("span in progress")
        } else {
            s
        };
        for a in 0..3 {
            let o = est[a].update(common::input(&s, a));
            sum[a] += o.dtheta_counts;
            let e = sum[a] - t.case_angle_rad[a] / w[a];
            if t.t_s < WARMUP_S {
                continue;
            }
            r.max[a] = r.max[a].max(e.abs());
            if s.seq >= k0 + m && s.seq <= k0 + m + n {
                r.transient[a] = r.transient[a].max(e.abs());
                r.valid_in_transient += u64::from(o.valid);
            } else if s.seq > k0 + m + n {
                r.healed[a] = r.healed[a].max(e.abs());
                r.invalid_after += u64::from(!o.valid);
            }
            r.last[a] = e;
        }
    }
    (r, n)
}

#[test]
fn a_long_latched_span_loses_no_pulse_and_heals_within_its_hold() {
    let k0 = 16_000; // 8 s: converged
                     // 25 ms, 0.2 s (a restarted driver: 0.08-0.2 s), 1 s, 6 s (beyond
                     // the supervisor's longest restart backoff, 5 s)
    let spans = [8u64, 50, 400, 2000, 12_000];
    let mut worst_transient = 0.0f64;
    let mut worst_short = 0.0f64;
    for seed in [1u64, 2, 3] {
        let duration = 22.0;
        let (clean, n) = run(seed, duration, k0, 0);
        for &m in &spans {
            let (r, _) = run(seed, duration, k0, m);
            eprintln!(
                "seed {seed} span {m:6} ({:5.3} s): transient {:6.2} {:6.2} {:6.2}  healed {:.2} {:.2} {:.2} (clean max {:.2} {:.2} {:.2})  last {:+.3} {:+.3} {:+.3} (clean {:+.3} {:+.3} {:+.3}) pulses",
                m as f64 / 2000.0,
                r.transient[0], r.transient[1], r.transient[2],
                r.healed[0], r.healed[1], r.healed[2],
                clean.max[0], clean.max[1], clean.max[2],
                r.last[0], r.last[1], r.last[2],
                clean.last[0], clean.last[1], clean.last[2],
            );
            // flagged: a span longer than SPAN_VALID_MAX leaves the axes not
            // valid (reason gap) for exactly its hold, then valid again
            assert_eq!(
                r.invalid_after, 0,
                "seed {seed} span {m}: not valid after its hold"
            );
            if m > u64::from(rlg_estimator::SPAN_VALID_MAX) {
                assert_eq!(
                    r.valid_in_transient, 0,
                    "seed {seed} span {m}: valid within its hold"
                );
            }
            for a in 0..3 {
                // no pulse lost: the run ends where the run without the span ends
                assert!(
                    (r.last[a] - clean.last[a]).abs() < 0.05,
                    "seed {seed} span {m} axis {a}: ends at {:+.3}, without the span {:+.3} pulses",
                    r.last[a],
                    clean.last[a]
                );
                // healed: after the hold (`span_heal_periods`), the fault-free bound again
                assert!(
                    r.healed[a] <= clean.max[a] + 0.1,
                    "seed {seed} span {m} axis {a}: {:.2} pulses later than {} periods after the span, fault-free max {:.2}",
                    r.healed[a],
                    n,
                    clean.max[a]
                );
                worst_transient = worst_transient.max(r.transient[a]);
                if m <= 2000 {
                    worst_short = worst_short.max(r.transient[a]);
                }
            }
        }
    }
    // the transient is the unobservable dither motion inside the span (the
    // simulator's non-sinusoidal dither wanders ~30 V/F counts over 0.2 s,
    // and the frequency drifts away from the model's over seconds); spans
    // of a restarted driver (<= 1 s) stay within 15 pulses, 6 s within 40
    eprintln!("worst transient {worst_transient:.2} pulses (spans <= 1 s: {worst_short:.2})");
    assert!(
        worst_short < 15.0,
        "transient {worst_short:.2} pulses after a span <= 1 s"
    );
    assert!(
        worst_transient < 40.0,
        "transient {worst_transient:.2} pulses"
    );
}

#[test]
fn a_span_of_up_to_fifty_periods_keeps_the_axes_valid_and_costs_at_most_a_pulse() {
    // issue 12 point 2: lost CAN frames (a run of up to 50 samples latched
    // into the one that ends it) against the same run without the loss, at
    // six positions, on the paper gyro and the realistic one (pulsed drive)
    for scen in [Scenario::Static, Scenario::Realistic] {
        let mut cfg = scen.config(7);
        cfg.duration_s = 20.0;
        let c: [_; 3] = std::array::from_fn(|a| est_config(&cfg, a));
        let samples: Vec<_> = Simulator::new(&cfg)
            .expect("sim config")
            .map(|(s, _)| s)
            .collect();
        let from = 10_000; // 5 s: converged
        let (base, base_invalid) = common::latched_run(&c, &samples, from, 0, 0);
        assert_eq!(base_invalid, 0, "{scen}: the run without loss is valid");
        for m in [10u64, 30, 50] {
            let mut worst = [0.0f64; 3];
            for k0 in [12_000u64, 14_321, 16_777, 18_003, 21_111, 25_432] {
                let (r, invalid) = common::latched_run(&c, &samples, from, k0, m);
                assert_eq!(invalid, 0, "{scen} span {m} at {k0}: not valid");
                common::widen_worst(&mut worst, &r, &base);
            }
            eprintln!(
                "{scen} span {m:2}: worst |difference| {:.2} {:.2} {:.2} pulses",
                worst[0], worst[1], worst[2]
            );
            for (a, w) in worst.iter().enumerate() {
                assert!(*w <= 1.0, "{scen} span {m} axis {a}: {w:.2} pulses");
            }
        }
    }
}
