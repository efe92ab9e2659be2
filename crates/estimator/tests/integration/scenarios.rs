//! Scenario tests: the estimator against the simulator's truth, and the
//! baselines shown to fail where docs/validation.md says they fail. Errors are in RLG
//! pulses of the integrated angle after a 5 s warm-up; every test prints its
//! table (`cargo test --release -- --nocapture`).

use crate::common;

use common::*;
use gyro_sim::{Scenario, SimConfig, Simulator};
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

/// The 2000 s `paper` run (seed 7), the test binary's longest, simulated
/// once for the estimator and the three baselines (in that order) by
/// whichever of the two tests below gets here first; the other waits.
fn paper_runs() -> &'static [[AxisErr; 3]] {
    static ERRORS: std::sync::OnceLock<Vec<[AxisErr; 3]>> = std::sync::OnceLock::new();
    ERRORS.get_or_init(|| {
        let cfg = Scenario::Paper.config(7);
        assert_eq!(cfg.duration_s, 2000.0);
        let c = cfgs(&cfg);
        let methods = vec![
            estimator(c.clone()),
            boxed(c.clone().map(|c| StdRatio::new(&c, 30.0))),
            boxed(c.clone().map(|c| PaperLse::new(&c))),
            boxed(c.map(|c| Differentiation::new(&c, 30.0))),
        ];
        run_many(&cfg, methods, WARMUP_S, 0.0, 0)
    })
}

#[test]
fn paper_long_run_stays_within_two_pulses_of_truth() {
    let e = paper_runs()[0];
    report("estimator", &e);
    for (a, x) in e.iter().enumerate() {
        assert!(x.max < 2.0, "axis {a}: max {} pulses", x.max);
        assert!(x.rms < 1.0, "axis {a}: rms {} pulses", x.rms);
        assert_eq!(x.invalid, 0, "axis {a} lost validity");
    }
}

#[test]
fn paper_baselines_drift_far_beyond_the_estimator() {
    let [est, std, paper, diff] = paper_runs() else {
        unreachable!("four methods")
    };
    report("estimator", est);
    report("std-ratio", std);
    report("paper-lse", paper);
    report("differentiation", diff);
    // eq. (1) without bias compensation integrates the V/F offset
    assert!(
        min_of(std) > 1000.0 * max_of(est),
        "STD ratio should drift by thousands of pulses"
    );
    // the published fixed-frequency LSE with per-sample K and per-increment
    // stripping: bias jitter and frequency offset leave tens of pulses
    assert!(
        min_of(paper) > 10.0 * max_of(est),
        "paper LSE should degrade"
    );
    // differentiation: AM of the dither and the drifting bias
    assert!(
        min_of(diff) > 10.0 * max_of(est),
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

/// The V/F bias drifts through the run (gain and offset settling); the
/// level tracker's rate state follows it without lag, so the window's ramp
/// column (which once removed the causal half-window lag of the window's
/// bias, 5-8 pulses without it) no longer matters for the angle.
#[test]
fn a_drifting_bias_is_followed_without_lag_with_or_without_the_ramp_column() {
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
    for a in 0..3 {
        for (what, e) in [("ramp", &ramp), ("no ramp", &plain)] {
            assert!(e[a].max < 2.0, "axis {a} {what}: max {} pulses", e[a].max);
        }
    }
}

#[test]
fn dither_frequency_is_tracked_from_two_hertz_off() {
    // nominal 1.2-1.7 Hz off the truth, drifting 0.5 Hz over 60 s
    let cfg = Scenario::Maneuver.config(5);
    let mut est = cfgs(&cfg).map(rlg_estimator::AxisEstimator::new);
    let mut worst = [0.0f64; 3];
    for (s, t) in gyro_sim::Simulator::new(&cfg).unwrap() {
        for a in 0..3 {
            let o = est[a].update(input(&s, a));
            if t.t_s > WARMUP_S {
                worst[a] = worst[a].max((o.freq_hz - t.dither_hz[a]).abs());
            }
        }
    }
    eprintln!("worst frequency error after warm-up: {worst:?} Hz");
    for a in 0..3 {
        assert!(worst[a] < 0.02, "axis {a}: {} Hz", worst[a]);
    }
}

#[test]
fn dither_frequency_two_hertz_off_drifting_at_the_physical_limit_is_tracked() {
    // ICD §1: nominal up to +-2 Hz off, drifting up to 0.05 Hz/s
    let mut cfg = Scenario::Maneuver.config(8);
    cfg.duration_s = 40.0;
    cfg.drift_horizon_s = Some(40.0);
    for (a, sign) in cfg.axes.iter_mut().zip([1.0, -1.0, 1.0]) {
        a.freq_offset_hz = 2.0 * sign;
        a.freq_drift_hz = 0.0495 * 40.0 * sign; // just below the simulator's 0.05 Hz/s bound
        a.freq_rw_hz_per_sqrt_s = 0.0;
    }
    let mut est = cfgs(&cfg).map(rlg_estimator::AxisEstimator::new);
    let mut worst_f = [0.0f64; 3];
    for (s, t) in gyro_sim::Simulator::new(&cfg).unwrap() {
        for a in 0..3 {
            let o = est[a].update(input(&s, a));
            if t.t_s > WARMUP_S {
                worst_f[a] = worst_f[a].max((o.freq_hz - t.dither_hz[a]).abs());
                assert!(o.valid, "axis {a} at {} s: {:?}", t.t_s, o.reason);
            }
        }
    }
    eprintln!("worst frequency error: {worst_f:?} Hz");
    let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
    report("2 Hz + 0.05 Hz/s", &e);
    for a in 0..3 {
        // type-2 loop: no steady lag under a linear drift (measured ~0.013 Hz)
        assert!(worst_f[a] < 0.03, "axis {a}: {} Hz", worst_f[a]);
        assert!(e[a].max < 3.0, "axis {a}: {} pulses", e[a].max);
    }
}

#[test]
fn fixed_frequency_paper_lse_degrades_when_the_frequency_is_off() {
    let mut cfg = Scenario::Static.config(5);
    cfg.duration_s = 30.0;
    // no pickoff lag, so that the frequency is the only difference
    for a in cfg.axes.iter_mut() {
        a.vf_phase_lag_deg = 0.0;
    }
    let mut on_nominal = cfg.clone();
    for a in on_nominal.axes.iter_mut() {
        a.freq_offset_hz = 0.0;
        a.freq_drift_hz = 0.0;
    }
    let off = run(&cfg, boxed(cfgs(&cfg).map(|c| PaperLse::new(&c))), WARMUP_S);
    let on = run(
        &on_nominal,
        boxed(cfgs(&on_nominal).map(|c| PaperLse::new(&c))),
        WARMUP_S,
    );
    report("paper, f nominal", &on);
    report("paper, f off", &off);
    for a in 0..3 {
        assert!(
            off[a].residual_dither > 3.0 * on[a].residual_dither,
            "axis {a}"
        );
    }
}

#[test]
fn random_gyros_within_the_icd_ranges_stay_within_the_oracle_bounds() {
    // Gyros drawn within the ICD ranges (rate 1-4 kHz, dither 300-800 Hz,
    // pulses 1-2 arcsec, random counter phases c0), seeds 1-20, none left
    // out: the quantisation floor itself differs per gyro, so each is
    // judged against the oracle (true K, bias, phase) on the same data:
    // max within oracle + 0.5 pulse, RMS within oracle + 0.3 (issue 12).
    let mut failed = Vec::new();
    for seed in 1..=20 {
        let cfg = Scenario::Random.config(seed);
        let [e, o] = run_many(
            &cfg,
            vec![estimator(cfgs(&cfg)), oracle(cfgs(&cfg))],
            WARMUP_S,
            0.0,
            0,
        )[..] else {
            unreachable!("two methods")
        };
        report(&format!("random {seed}"), &e);
        report("oracle", &o);
        for (a, x) in e.iter().enumerate() {
            if x.max > o[a].max + 0.5 || x.rms > o[a].rms + 0.3 {
                failed.push(format!(
                    "seed {seed} axis {a}: max {:.2} (oracle {:.2}), rms {:.2} (oracle {:.2})",
                    x.max, o[a].max, x.rms, o[a].rms
                ));
            }
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

#[test]
fn lost_can_frames_keep_the_axes_valid_and_within_three_pulses() {
    // issue 12 point 2: 1 % of the samples' frames lost in runs of 2-50
    // (latched counters: the run arrives as one sample covering it)
    for scen in [Scenario::Static, Scenario::Maneuver] {
        let mut cfg = scen.config(9);
        cfg.duration_s = 60.0;
        cfg.counter_faults = gyro_sim::CounterFaults::lossy_can();
        let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
        let samples = Simulator::new(&cfg)
            .expect("sim")
            .filter(|(_, t)| t.t_s >= WARMUP_S)
            .count() as f64;
        report(&format!("{scen} 1 % lost"), &e);
        for (a, x) in e.iter().enumerate() {
            assert!(x.max <= 3.0, "{scen} axis {a}: max {:.2} pulses", x.max);
            assert!(
                x.invalid as f64 <= 0.01 * samples,
                "{scen} axis {a}: {} of {samples} samples not valid",
                x.invalid
            );
        }
    }
}

#[test]
fn missing_csv_rows_cost_no_more_than_twice_the_oracle_and_keep_the_axes_valid() {
    // CSV semantics (ICD §3): the pulses of missing rows are not in the
    // recording; model rows stand in for them in the fit, so that the bias
    // filter stays time-invariant and the dither's leakage telescopes.
    // 1 % of the rows lost in runs of 1-60, static and with maneuvers.
    for scen in [Scenario::Static, Scenario::Maneuver] {
        let mut cfg = scen.config(9);
        cfg.duration_s = 60.0;
        cfg.faults.drop_fraction = 0.01;
        cfg.faults.drop_burst_max = 60;
        let (e, gaps) = run_gaps(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
        let (o, _) = run_gaps(&cfg, oracle(cfgs(&cfg)), WARMUP_S);
        let samples = ((cfg.duration_s - WARMUP_S) * cfg.rate_hz * 0.99) as u64;
        report(&format!("{scen} gaps {gaps}"), &e);
        report("oracle", &o);
        assert!(gaps > 20, "{scen}: the run has gaps: {gaps}");
        for a in 0..3 {
            assert!(
                e[a].max <= 2.0 * o[a].max,
                "{scen} axis {a}: max {:.2} pulses vs oracle {:.2}",
                e[a].max,
                o[a].max
            );
            assert!(
                (e[a].invalid as f64) <= 0.01 * samples as f64,
                "{scen} axis {a}: {} of {samples} samples not valid",
                e[a].invalid
            );
        }
    }
}

#[test]
fn the_realistic_gyro_is_within_the_oracle_bounds_static_and_maneuvering() {
    // issue 12 point 7: the paper gyro with every real-gyro behaviour
    // (pulsed drive, phase noise, V/F noise and nonlinearity, latch jitter
    // and skew, cross-coupling), 120 s
    let mut failed = Vec::new();
    for scen in [Scenario::Realistic, Scenario::RealisticManeuver] {
        let cfg = scen.config(1);
        let e = run(&cfg, estimator(cfgs(&cfg)), WARMUP_S);
        let o = run(&cfg, oracle(cfgs(&cfg)), WARMUP_S);
        let samples = (cfg.duration_s - WARMUP_S) * cfg.rate_hz;
        report(&format!("{scen}"), &e);
        report("oracle", &o);
        for a in 0..3 {
            let arcsec = e[a].residual_dither * cfg.axes[a].rlg_pulse_arcsec;
            let valid = 1.0 - e[a].invalid as f64 / samples;
            if e[a].max > 2.5 || e[a].max > 1.5 * o[a].max || arcsec > 0.1 || valid < 0.995 {
                failed.push(format!(
                    "{scen} axis {a}: max {:.2} (oracle {:.2}), residual dither {arcsec:.3} arcsec, valid {:.2} %",
                    e[a].max,
                    o[a].max,
                    valid * 100.0
                ));
            }
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
