//! Scenario tests: the estimator against the simulator's truth, and the
//! baselines shown to fail where DESIGN.md says they fail. Errors are in RLG
//! pulses of the integrated angle after a 5 s warm-up; every test prints its
//! table (`cargo test --release -- --nocapture`).
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use gyro_sim::{Scenario, SimConfig};
use rlg_estimator::baselines::{Differentiation, PaperLse, StdRatio, Trapping};
use rlg_estimator::{EstimatorConfig, EstimatorSettings, WindowKind};

const WARMUP_S: f64 = 5.0;

fn cfgs(cfg: &SimConfig) -> [EstimatorConfig; 3] {
    [0, 1, 2].map(|a| est_config(cfg, a))
}

fn cfgs_with(cfg: &SimConfig, f: impl Fn(&mut EstimatorSettings)) -> [EstimatorConfig; 3] {
    [0, 1, 2].map(|a| {
        let mut s = settings(cfg, a);
        f(&mut s);
        EstimatorConfig::new(s).expect("valid settings")
    })
}

fn max_of(e: &[AxisErr; 3]) -> f64 {
    e.iter().map(|x| x.max).fold(0.0, f64::max)
}

fn min_of(e: &[AxisErr; 3]) -> f64 {
    e.iter().map(|x| x.max).fold(f64::INFINITY, f64::min)
}

#[test]
fn paper_long_run_stays_within_two_pulses_of_truth() {
    let cfg = Scenario::Paper.config(7);
    assert_eq!(cfg.duration_s, 2000.0);
    let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    report("estimator", &e);
    for (a, x) in e.iter().enumerate() {
        assert!(x.max < 2.0, "axis {a}: max {} pulses", x.max);
        assert!(x.rms < 1.0, "axis {a}: rms {} pulses", x.rms);
        assert_eq!(x.invalid, 0, "axis {a} lost validity");
    }
}

#[test]
fn paper_baselines_drift_far_beyond_the_estimator() {
    let cfg = Scenario::Paper.config(7);
    let c = cfgs(&cfg);
    let est = run(&cfg, estimator(c.clone()), WARMUP_S);
    let std = run(
        &cfg,
        boxed(c.clone().map(|c| StdRatio::new(&c, 30.0))),
        WARMUP_S,
    );
    let paper = run(&cfg, boxed(c.clone().map(|c| PaperLse::new(&c))), WARMUP_S);
    let diff = run(
        &cfg,
        boxed(c.map(|c| Differentiation::new(&c, 30.0))),
        WARMUP_S,
    );
    report("estimator", &est);
    report("std-ratio", &std);
    report("paper-lse", &paper);
    report("differentiation", &diff);
    // eq. (1) without bias compensation integrates the V/F offset
    assert!(
        min_of(&std) > 1000.0 * max_of(&est),
        "STD ratio should drift by thousands of pulses"
    );
    // the published fixed-frequency LSE with per-sample K and per-increment
    // stripping: bias jitter and frequency offset leave tens of pulses
    assert!(
        min_of(&paper) > 10.0 * max_of(&est),
        "paper LSE should degrade"
    );
    // differentiation: AM of the dither and the drifting bias
    assert!(
        min_of(&diff) > 10.0 * max_of(&est),
        "differentiation should degrade"
    );
}

#[test]
fn maneuvers_stay_within_three_pulses_at_every_sample_and_trapping_lags() {
    let cfg = Scenario::Maneuver.config(7);
    let c = cfgs(&cfg);
    let est = run(&cfg, estimator(c.clone()), WARMUP_S);
    let exp = run(
        &cfg,
        estimator(cfgs_with(&cfg, |s| s.window = WindowKind::Exponential)),
        WARMUP_S,
    );
    let trap = run(&cfg, boxed(c.map(|c| Trapping::new(&c))), WARMUP_S);
    report("rectangular", &est);
    report("exponential", &exp);
    report("trapping", &trap);
    for (a, x) in est.iter().chain(exp.iter()).enumerate() {
        assert!(
            x.max < 3.0,
            "window {} axis {}: max {} pulses",
            a / 3,
            a % 3,
            x.max
        );
    }
    assert!(
        min_of(&trap) > 100.0 * max_of(&est),
        "trapping lags a dither cycle at INS rate"
    );
}

#[test]
fn residual_dither_is_within_twice_the_oracle() {
    for scen in [Scenario::Maneuver, Scenario::Static] {
        let cfg = scen.config(11);
        let est = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
        let orc = run(&cfg, oracle(cfgs(&cfg)), WARMUP_S);
        report("estimator", &est);
        report("oracle", &orc);
        for a in 0..3 {
            assert!(
                est[a].residual_dither <= 2.0 * orc[a].residual_dither,
                "{scen}: axis {a}: residual dither {} vs oracle {}",
                est[a].residual_dither,
                orc[a].residual_dither
            );
        }
    }
}

#[test]
fn phase_compensation_removes_the_pickoff_lag_error() {
    let mut cfg = Scenario::Paper.config(3);
    cfg.duration_s = 120.0;
    let on = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    let off = run(
        &cfg,
        estimator(cfgs_with(&cfg, |s| s.phase_compensation = false)),
        WARMUP_S,
    );
    report("phase comp on", &on);
    report("phase comp off", &off);
    // axis x lags 1.8 deg: several pulses without compensation
    assert!(
        off[0].max > 3.0,
        "a 1.8 deg lag alone costs several pulses: {}",
        off[0].max
    );
    assert!(on[0].max < 2.0 && off[0].max > 2.0 * on[0].max);
}

#[test]
fn ramp_column_removes_the_lag_of_a_drifting_bias() {
    let mut cfg = Scenario::Maneuver.config(5);
    cfg.duration_s = 30.0;
    let ramp = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    let plain = run(
        &cfg,
        estimator(cfgs_with(&cfg, |s| s.ramp = false)),
        WARMUP_S,
    );
    report("ramp", &ramp);
    report("no ramp", &plain);
    assert!(
        min_of(&plain) > 2.0 * max_of(&ramp),
        "a causal window without ramp lags the drifting bias"
    );
}

#[test]
fn frequency_tracking_beats_a_fixed_model_frequency() {
    let mut cfg = Scenario::Maneuver.config(5);
    cfg.duration_s = 30.0;
    let track = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    let fixed = run(
        &cfg,
        estimator(cfgs_with(&cfg, |s| s.track_frequency = false)),
        WARMUP_S,
    );
    report("tracking", &track);
    report("fixed", &fixed);
    for a in 0..3 {
        // 1.2-1.7 Hz off nominal: the fixed model leaves dither in the output
        assert!(
            fixed[a].residual_dither > 2.0 * track[a].residual_dither,
            "axis {a}"
        );
    }
}

#[test]
fn random_gyros_within_the_icd_ranges_stay_within_bounds() {
    for seed in 1..=6 {
        let cfg = Scenario::Random.config(seed);
        let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
        report(&format!("random {seed}"), &e);
        for (a, x) in e.iter().enumerate() {
            assert!(x.max < 3.0, "seed {seed} axis {a}: max {} pulses", x.max);
            assert!(x.rms < 1.0, "seed {seed} axis {a}: rms {} pulses", x.rms);
        }
    }
}

#[test]
fn latched_counter_gaps_lose_no_pulses() {
    let mut cfg = Scenario::Maneuver.config(9);
    cfg.duration_s = 30.0;
    let e = run_merged(&cfg, estimator(cfgs(&cfg)), WARMUP_S, 0.01, 1);
    report("1 % spans", &e);
    for (a, x) in e.iter().enumerate() {
        assert!(x.max < 3.0, "axis {a}: max {} pulses", x.max);
    }
}

#[test]
fn dropped_csv_rows_keep_the_estimator_converged() {
    let mut cfg = Scenario::Static.config(9);
    cfg.duration_s = 30.0;
    cfg.faults.drop_fraction = 0.001;
    let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    report("0.1 % rows lost", &e);
    for (a, x) in e.iter().enumerate() {
        // the case motion of a lost row is lost with it; static: < 0.01 pulse each
        assert!(x.max < 3.0, "axis {a}: max {} pulses", x.max);
        assert_eq!(x.invalid, 0);
    }
}

#[test]
fn zz_blocks() {
    if std::env::var("BLOCKS").is_err() {
        return;
    }
    let cfg = Scenario::Static.config(11);
    let m = if std::env::var("ORC").is_ok() {
        oracle(cfgs(&cfg))
    } else {
        estimator(cfgs(&cfg))
    };
    let e = run(&cfg, m, WARMUP_S);
    report("x", &e);
}
