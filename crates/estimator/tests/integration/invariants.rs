//! Invariants of the estimator: no pulse lost (proptest), warm start,
//! health states on a stopped V/F or dither.

use crate::common;

use common::*;
use gyro_sim::{Scenario, Simulator};
use proptest::prelude::*;
use rlg_estimator::{
    AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings, Reason, State, WarmStart,
};

fn cfg() -> EstimatorConfig {
    let mut s = EstimatorSettings::with_defaults(2000.0, 412.0, 1.5, 1.2);
    s.converge_s = 0.3;
    EstimatorConfig::new(s).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// No pulse is lost (ICD §7), judged against the simulator's truth: a
    /// gyro whose CAN frames are lost in runs (latched counters: one sample
    /// covering the run, every pulse in it) ends, against the true case
    /// angle, where the same gyro without the losses ends, and within the
    /// stated bound. The losses end by 16 s and the run at 24 s: after a
    /// span of seconds the level filter's bias rate takes seconds to
    /// settle (the bias inside the span is its prediction), and the
    /// difference with it. Measured on seed 353 with spans of 0.84 s and
    /// 1.47 s, the last ending at 16.0 s: 0.052 pulse at 18 s, 0.019 at
    /// 20 s, 0.003 at 22 s.
    #[test]
    fn no_pulse_is_lost(
        seed in 0u64..1000,
        losses in proptest::collection::vec((11_000u64..30_000, 1u64..3000), 1..6),
    ) {
        let mut cfg = Scenario::Static.config(seed);
        cfg.duration_s = 24.0;
        let w = std::array::from_fn::<f64, 3, _>(|a| cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0);
        let end_error = |lost: &[(u64, u64)]| -> [f64; 3] {
            let mut e = [0, 1, 2].map(|a| AxisEstimator::new(est_config(&cfg, a)));
            let mut sum = [0.0f64; 3];
            let mut pending: Option<rlg_types::RawSample> = None;
            let mut err = [0.0f64; 3];
            for (s, t) in Simulator::new(&cfg).expect("sim") {
                let s = match pending.take() {
                    Some(mut p) => {
                        p.latch(&s);
                        p
                    }
                    None => s,
                };
                if lost.iter().any(|&(k, m)| s.seq >= k && s.seq < k + m) && t.t_s < 16.0 {
                    pending = Some(s);
                    continue;
                }
                for a in 0..3 {
                    sum[a] += e[a].update(input(&s, a)).dtheta_counts;
                    err[a] = sum[a] - t.case_angle_rad[a] / w[a];
                }
            }
            err
        };
        let clean = end_error(&[]);
        let lossy = end_error(&losses);
        for a in 0..3 {
            prop_assert!((lossy[a] - clean[a]).abs() < 0.05, "axis {}: ends {:+.3} against truth, {:+.3} without the losses", a, lossy[a], clean[a]);
            prop_assert!(lossy[a].abs() < 3.0, "axis {}: ends {:+.3} pulses off the truth", a, lossy[a]);
        }
    }

    /// Whatever the input (garbage counts, gaps, spans, implausible flags,
    /// restarts), every output is finite and the estimator never panics.
    #[test]
    fn garbage_in_finite_out(
        steps in proptest::collection::vec((-400i32..400, -400i32..400, 1u32..4, 0u32..3, 0u8..200), 200..3000),
    ) {
        let mut sut = AxisEstimator::new(cfg());
        let mut seq = 0u64;
        for (rlg, vf, span, missing, ev) in steps {
            let missing = if ev < 5 { missing } else { 0 };
            let span = if ev > 190 { span } else { 1 };
            if ev == 100 {
                sut.restart(None);
            }
            seq += u64::from(missing) + u64::from(span);
            let o = sut.update(AxisInput {
                seq,
                span,
                missing,
                rlg,
                vf,
                rlg_implausible: ev == 50,
                vf_implausible: ev == 51,
            });
            prop_assert!(o.dtheta_counts.is_finite());
        }
    }
}

fn static_sim(duration: f64) -> gyro_sim::SimConfig {
    let mut c = Scenario::Static.config(2);
    c.duration_s = duration;
    c
}

#[test]
fn warm_start_is_valid_again_within_one_window_and_accurate() {
    let sim = static_sim(20.0);
    let ec = est_config(&sim, 0);
    let n = ec.n_window as u64;
    let w = sim.axes[0].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0;
    let mut cold = AxisEstimator::new(ec.clone());
    let mut warm: Option<AxisEstimator> = None;
    let mut restart_seq = 0;
    let mut valid_after = None;
    // integrated angle: the cold estimator's output until the restart, the
    // warm one's after (a restarted worker taking over)
    let mut sum = 0.0f64;
    let mut worst = 0.0f64;
    for (s, t) in Simulator::new(&sim).unwrap() {
        let o = cold.update(input(&s, 0));
        if s.seq == 20_000 {
            assert!(o.valid, "cold estimator converged by 10 s");
            let mut e = AxisEstimator::new(ec.clone());
            e.restart(Some(WarmStart {
                k_gain: o.k_gain,
                bias_counts: o.bias_counts,
                freq_hz: o.freq_hz,
                phase_rad: o.phase_rad,
            }));
            warm = Some(e);
            restart_seq = s.seq;
            sum += o.dtheta_counts;
            continue;
        }
        match warm.as_mut() {
            None => sum += o.dtheta_counts,
            Some(e) => {
                let ow = e.update(input(&s, 0));
                sum += ow.dtheta_counts;
                if ow.valid && valid_after.is_none() {
                    valid_after = Some(s.seq - restart_seq);
                }
                if ow.valid {
                    worst = worst.max((sum - t.case_angle_rad[0] / w).abs());
                }
            }
        }
    }
    let after = valid_after.expect("warm-started estimator becomes valid");
    assert!(after <= n + 1, "valid after {after} samples, window {n}");
    assert!(
        worst < 3.0,
        "integrated angle across the warm restart: {worst} pulses"
    );
}

#[test]
fn stopped_vf_degrades_the_axis_and_says_why() {
    let mut sim = static_sim(12.0);
    sim.axes[0].vf_stop_s = Some(8.0);
    let mut e = AxisEstimator::new(est_config(&sim, 0));
    let mut seen = None;
    let (mut k_before, mut k_frozen) = (0.0, 0.0);
    let mut detected_s = None;
    for (s, t) in Simulator::new(&sim).unwrap() {
        let o = e.update(input(&s, 0));
        if t.t_s > 5.0 && t.t_s < 8.0 {
            assert!(o.valid);
            k_before = o.k_gain;
        }
        if t.t_s > 8.0 && detected_s.is_none() && o.state == State::Degraded {
            detected_s = Some(t.t_s);
        }
        if t.t_s > 9.0 {
            assert!(!o.valid);
            assert_eq!(o.state, State::Degraded);
            seen = Some(o.reason);
            k_frozen = o.k_gain;
        }
    }
    assert_eq!(seen, Some(Reason::VfLost));
    // the gain is frozen at what it was before the V/F stopped, not at what
    // the dying V/F amplitude made of it on the way to the detection
    let drift = (k_frozen / k_before - 1.0).abs();
    eprintln!("V/F stopped at 8 s, detected at {detected_s:?} s; K {k_before:.6} -> frozen {k_frozen:.6} ({:.3} %)", drift * 100.0);
    assert!(
        drift < 2e-3,
        "K drifted {:.3} % before the freeze",
        drift * 100.0
    );
}

#[test]
fn stopped_dither_is_reported_as_dither_lost() {
    let mut sim = static_sim(12.0);
    sim.axes[1].dither_stop_s = Some(8.0);
    let mut e = AxisEstimator::new(est_config(&sim, 1));
    let mut last = None;
    for (s, t) in Simulator::new(&sim).unwrap() {
        let o = e.update(input(&s, 1));
        if t.t_s > 9.0 {
            assert!(!o.valid);
            last = Some(o.reason);
        }
    }
    assert_eq!(last, Some(Reason::DitherLost));
}

#[test]
fn a_vf_gain_step_is_followed_not_held() {
    // the V/F's gain drops 12 % at 8 s (its counts scaled, the dither the
    // same): the amplitude gate holds K for two windows, then takes the
    // lower amplitude as the new reference and K follows to K / 0.88
    let sim = static_sim(20.0);
    let mut e = AxisEstimator::new(est_config(&sim, 0));
    let w = sim.axes[0].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0;
    let (mut k_before, mut k_end) = (0.0, 0.0);
    let (mut sum, mut scaled, mut err_end) = (0.0f64, 0.0f64, 0.0f64);
    let mut k_true_end = 0.0;
    let mut valid_end = false;
    let mut within_1pct_s = None;
    for (s, t) in Simulator::new(&sim).unwrap() {
        let mut i = input(&s, 0);
        if t.t_s >= 8.0 {
            // integer counts of the scaled V/F counter (nothing lost to rounding)
            let before = scaled.round();
            scaled += 0.88 * i.vf as f64;
            i.vf = (scaled.round() - before) as i32;
        }
        let o = e.update(i);
        sum += o.dtheta_counts;
        if t.t_s < 8.0 {
            k_before = o.k_gain;
        }
        k_end = o.k_gain;
        valid_end = o.valid;
        let k_true = if t.t_s >= 8.0 { t.k[0] / 0.88 } else { t.k[0] };
        let k_err = o.k_gain / k_true - 1.0;
        let within = t.t_s > 8.0 && k_err.abs() < 0.01;
        // the valid bit is the product: K far off makes the dither stay;
        // the window's amplitudes show the change once a quarter of the
        // window holds it (60 ms)
        assert!(
            !o.valid || k_err.abs() < 0.03 || (8.0..8.07).contains(&t.t_s),
            "valid at {} s with K {:.2} % off the truth",
            t.t_s,
            k_err * 100.0
        );
        match (within, within_1pct_s) {
            (true, None) => within_1pct_s = Some(t.t_s),
            (false, Some(_)) => within_1pct_s = None,
            _ => {}
        }
        err_end = sum - t.case_angle_rad[0] / w;
        k_true_end = t.k[0] / 0.88;
    }
    // the truth: the simulated gyro's K (it drifts) over the new V/F gain
    let want = k_true_end;
    eprintln!(
        "K {k_before:.6} -> {k_end:.6} (want {want:.6}), within 1 % for good from {within_1pct_s:?} s, valid {valid_end}, error at the end {err_end:+.3} pulses"
    );
    // held while the window's ratio is off K by more than the gate (two
    // windows), then the gain average restarts from the new ratio
    let settled = within_1pct_s.expect("K settles");
    assert!(settled < 8.0 + 1.5, "K within 1 % only from {settled} s");
    assert!(
        (k_end / want - 1.0).abs() < 2e-3,
        "K {k_end} instead of {want}"
    );
    assert!(valid_end, "valid again");
    assert!(err_end.abs() < 2.0, "error {err_end} pulses");
}
