//! Fusion's stand-in for a dead or stalled worker ([`FrozenStrip`]) and the
//! live stripped-vs-trapped integrity check ([`Integrity`]), on simulated
//! gyros against their truth. Errors in RLG pulses.

use crate::common;

use common::*;
use gyro_sim::{Scenario, Simulator};
use rlg_estimator::{
    AxisEstimator, AxisOutput, EstimatorConfig, FrozenStrip, Integrity, WarmStart,
};

fn warm(o: &AxisOutput) -> WarmStart {
    WarmStart {
        k_gain: o.k_gain,
        bias_counts: o.bias_counts,
        freq_hz: o.freq_hz,
        phase_rad: o.phase_rad,
    }
}

/// What happens to the worker of one axis during `[t0, t0 + d)`.
#[derive(Clone, Copy, PartialEq)]
enum Fault {
    /// Process killed at `t0`, restarted at `t0 + d` warm from the frozen
    /// parameters; stand-in until its first valid output.
    Death,
    /// Stopped (SIGSTOP) at `t0`, continued at `t0 + d`: it strips every
    /// sample, late; fusion published the stall's samples with the stand-in
    /// and takes the worker's output again from the first sample after it.
    Stall,
    /// The increments of the outage are dropped (what fusion without a
    /// stand-in would publish).
    Drop,
}

/// The three axes as fusion publishes them while `axis`'s worker suffers
/// `fault` from `t0` for `d` seconds. Also counts stand-in samples.
fn faulty(
    cfgs: [EstimatorConfig; 3],
    axis: usize,
    fault: Fault,
    t0: f64,
    d: f64,
    stood_in: std::rc::Rc<std::cell::Cell<u64>>,
) -> Method<'static> {
    let mut est = cfgs.clone().map(AxisEstimator::new);
    let mut frozen = cfgs.clone().map(|c| FrozenStrip::new(&c));
    let mut restarted = false;
    let mut worker_valid = [false; 3];
    Box::new(move |a, i, t| {
        let in_outage = a == axis && t.t_s >= t0 && t.t_s < t0 + d;
        if in_outage {
            stood_in.set(stood_in.get() + 1);
            match fault {
                Fault::Death => return (frozen[a].strip(i), false),
                Fault::Stall => {
                    let _late = est[a].update(i); // published by the stand-in instead
                    return (frozen[a].strip(i), false);
                }
                Fault::Drop => return (0.0, false),
            }
        }
        if a == axis && fault == Fault::Death && t.t_s >= t0 + d && !restarted {
            restarted = true;
            est[a] = AxisEstimator::new(cfgs[a].clone());
            est[a].restart(Some(frozen[a].params()));
        }
        let o = est[a].update(i);
        // fusion's rule (crates/rlg-fusion): hand back from the
        // worker's second valid output in a row on
        let steady = o.valid && worker_valid[a];
        worker_valid[a] = o.valid;
        if frozen[a].active() {
            if !steady {
                stood_in.set(stood_in.get() + 1);
                return (frozen[a].strip(i), false);
            }
            frozen[a].release();
        }
        frozen[a].observe(i);
        if o.valid {
            frozen[a].set_params(warm(&o));
        }
        (o.dtheta_counts, o.valid)
    })
}

fn run_fault(scen: Scenario, seed: u64, axis: usize, fault: Fault) -> ([AxisErr; 3], u64) {
    run_fault_d(scen, seed, axis, fault, 1.0)
}

fn run_fault_d(
    scen: Scenario,
    seed: u64,
    axis: usize,
    fault: Fault,
    d: f64,
) -> ([AxisErr; 3], u64) {
    let mut cfg = scen.config(seed);
    cfg.duration_s = 40.0;
    let cfgs = std::array::from_fn(|a| est_config(&cfg, a));
    let n = std::rc::Rc::new(std::cell::Cell::new(0));
    let e = run(
        &cfg,
        faulty(cfgs, axis, fault, 15.0, d, std::rc::Rc::clone(&n)),
        5.0,
    );
    (e, n.get())
}

#[test]
fn a_dead_worker_loses_no_pulse_through_the_stand_in_and_its_warm_restart() {
    for (scen, axis) in [(Scenario::Maneuver, 0), (Scenario::Paper, 2)] {
        let (none, _) = run_fault_d(scen, 11, axis, Fault::Stall, 0.0);
        report("no fault", &none);
        let (clean, _) = run_fault(scen, 11, axis, Fault::Stall);
        let (dead, n) = run_fault(scen, 11, axis, Fault::Death);
        let (dropped, _) = run_fault(scen, 11, axis, Fault::Drop);
        report("stall", &clean);
        report("death", &dead);
        report("dropped", &dropped);
        eprintln!("stand-in samples (death): {n}");
        // 1 s down at 2 kHz (a restart takes ~1 s), then the restarted
        // worker's warm-up (< 1 window)
        assert!((2000..2000 + 1000).contains(&n), "{n} stand-in samples");
        // the stand-in holds the worker's last reported bias (its level
        // filter's slope over 0.5 s); the V/F bias wanders on meanwhile
        for a in 0..3 {
            for (what, e) in [("death", &dead), ("stall", &clean)] {
                assert!(
                    e[a].max < (none[a].max + 1.5).min(3.0),
                    "{scen:?} {what} axis {a}: max {} vs {} without fault",
                    e[a].max,
                    none[a].max
                );
            }
        }
        // the harness can tell: dropping the outage's increments (the case
        // rotation of that second) is far beyond the bound the stand-in meets
        assert!(
            dropped[axis].max > 2.0 * 3.0,
            "dropped: max {}",
            dropped[axis].max
        );
    }
}

/// Stripped and trapped on the same data; `inject` pulses added to axis 0's
/// stripped output at `t_inject`. Returns per axis (worst |error| after the
/// reference, error at the end).
fn integrity(scen: Scenario, duration_s: f64, inject: f64, t_inject: f64) -> [(f64, f64); 3] {
    let mut cfg = scen.config(4);
    cfg.duration_s = duration_s;
    let cfgs: [EstimatorConfig; 3] = std::array::from_fn(|a| est_config(&cfg, a));
    let mut est = cfgs.clone().map(AxisEstimator::new);
    let mut check = cfgs.map(|c| Integrity::new(&c, 1.0, 2.0));
    let mut injected = false;
    for (s, t) in Simulator::new(&cfg).expect("sim") {
        for a in 0..3 {
            let i = input(&s, a);
            let o = est[a].update(i);
            let mut d = o.dtheta_counts;
            if a == 0 && !injected && t.t_s >= t_inject {
                injected = true;
                d += inject;
            }
            check[a].update(i, d, o.valid);
        }
    }
    check.map(|c| {
        assert!(c.crossings() as f64 > 0.9 * duration_s * 300.0);
        (c.worst_pulses(), c.error_pulses().expect("referenced"))
    })
}

#[test]
fn stripped_stays_with_trapped_and_a_lost_pulse_shows() {
    for sc in [
        Scenario::Static,
        Scenario::Paper,
        Scenario::Vibration,
        Scenario::Maneuver,
    ] {
        let clean = integrity(sc, 120.0, 0.0, 0.0);
        eprintln!("{sc:?}: (worst, end) {clean:?}");
        for (a, (worst, _)) in clean.iter().enumerate() {
            assert!(
                *worst < 1.5,
                "{sc:?} axis {a}: stripped-trapped {worst} pulses"
            );
        }
        if sc == Scenario::Maneuver {
            let hit = integrity(sc, 120.0, 10.0, 60.0);
            eprintln!("{sc:?}, 10 pulses added to x at 60 s: {hit:?}");
            assert!(
                (hit[0].1 - clean[0].1 - 10.0).abs() < 0.5,
                "{:?} vs {:?}",
                hit[0],
                clean[0]
            );
            assert_eq!(hit[1], clean[1]);
        }
    }
}
