//! The estimator on what a real gyro does and our first simulator did not
//! (issue 12): a dither that rings down or sags, a cold start with the
//! dither building up late, a corrupted counter value, an amplitude gate
//! that reopens. Every figure is judged against the simulator's truth.

use crate::common;

use common::*;
use gyro_sim::{BitFlip, FlipCounter, Scenario, SimConfig, Simulator};
use rlg_estimator::{AxisEstimator, Reason, State};

fn w_rlg(cfg: &SimConfig, a: usize) -> f64 {
    cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0
}

/// When the axis is first reported not valid after `t0`, the drive's
/// envelope then (`envelope(t)`: 1 before the fault; the simulator draws
/// each cycle's amplitude around it), whether it stayed not valid, and the
/// reason at the end.
struct Death {
    flagged_s: Option<f64>,
    envelope_then: f64,
    stayed: bool,
    last_reason: Option<Reason>,
}

fn dying(cfg: &SimConfig, axis: usize, t0: f64, envelope: impl Fn(f64) -> f64) -> Death {
    let mut e = AxisEstimator::new(est_config(cfg, axis));
    let mut d = Death {
        flagged_s: None,
        envelope_then: 1.0,
        stayed: true,
        last_reason: None,
    };
    for (s, t) in Simulator::new(cfg).expect("sim") {
        let o = e.update(input(&s, axis));
        if t.t_s < t0 {
            assert!(
                t.t_s < 5.0 || o.valid,
                "valid before the fault at {}",
                t.t_s
            );
            continue;
        }
        match d.flagged_s {
            None if !o.valid => {
                d.flagged_s = Some(t.t_s);
                d.envelope_then = envelope(t.t_s);
            }
            Some(_) if o.valid => d.stayed = false,
            _ => {}
        }
        d.last_reason = Some(o.reason);
    }
    d
}

/// Checks a dying dither's report: dither-lost within 1 s after the
/// envelope fell below 30 % (`t30`), never while it was above 40 %, for
/// good.
fn assert_death(what: &str, d: &Death, t30: f64) {
    let flagged = d.flagged_s.unwrap_or(f64::INFINITY);
    eprintln!(
        "{what}: 30 % at {t30:.3} s, flagged at {flagged:.3} s ({:+.3} s, envelope {:.2}), then {:?}",
        flagged - t30,
        d.envelope_then,
        d.last_reason
    );
    assert!(
        flagged <= t30 + 1.0,
        "{what}: flagged {:.3} s after 30 %",
        flagged - t30
    );
    assert!(
        d.envelope_then < 0.4,
        "{what}: flagged at {:.2} of the healthy level",
        d.envelope_then
    );
    assert!(d.stayed, "{what}: valid again");
    assert_eq!(d.last_reason, Some(Reason::DitherLost), "{what}");
}

#[test]
fn a_dither_ringing_down_is_dither_lost_within_a_second_of_30_percent() {
    for tau in [0.05, 0.2, 1.0, 5.0, 30.0] {
        let mut cfg = Scenario::Static.config(3);
        let t0 = 8.0;
        let t30 = t0 + tau * (1.0f64 / 0.3).ln();
        cfg.duration_s = t30 + 3.0;
        for a in cfg.axes.iter_mut() {
            a.ring_down_s = Some(t0);
            a.ring_down_tau_s = tau;
        }
        for axis in 0..3 {
            let d = dying(&cfg, axis, t0, |t| (-(t - t0).max(0.0) / tau).exp());
            assert_death(&format!("ring-down tau {tau} s axis {axis}"), &d, t30);
        }
    }
}

#[test]
fn a_drive_sagging_over_ten_minutes_is_dither_lost_within_a_second_of_30_percent() {
    let mut cfg = Scenario::Static.config(4);
    let (t0, dur, f) = (10.0, 600.0, 0.1);
    cfg.duration_s = t0 + dur;
    cfg.drift_horizon_s = Some(cfg.duration_s);
    for a in cfg.axes.iter_mut() {
        a.sag_start_s = Some(t0);
        a.sag_duration_s = dur;
        a.sag_fraction = f;
    }
    let envelope = |t: f64| 1.0 - (1.0 - f) * ((t - t0) / dur).clamp(0.0, 1.0);
    let t30 = t0 + dur * 0.7 / (1.0 - f);
    for axis in 0..3 {
        let d = dying(&cfg, axis, t0, envelope);
        assert_death(&format!("sag over {dur} s axis {axis}"), &d, t30);
    }
}

/// Integrated error vs truth, pulses, from `from_s` on: (max, at the end),
/// relative to the error at `ref_s` (a locked-in RLG before the dither
/// starts counts nothing of the case's rotation: that is the gyro's loss,
/// not the estimator's).
fn error_after(cfg: &SimConfig, ref_s: f64, from_s: f64) -> [(f64, f64); 3] {
    let mut e = [0, 1, 2].map(|a| AxisEstimator::new(est_config(cfg, a)));
    let mut sum = [0.0f64; 3];
    let mut out = [(0.0f64, 0.0f64); 3];
    let mut prev_valid = [false; 3];
    let mut prev_d = [0.0f64; 3];
    let mut reference = [None::<f64>; 3];
    for (s, t) in Simulator::new(cfg).expect("sim") {
        for a in 0..3 {
            let o = e[a].update(input(&s, a));
            sum[a] += o.dtheta_counts;
            // the convergence correction never lands in a valid sample: a
            // valid sample after a not-valid one is no step
            if o.valid && !prev_valid[a] && t.t_s > 1.0 {
                assert!(
                    (o.dtheta_counts - prev_d[a]).abs() < 400.0,
                    "axis {a} at {} s: the first valid sample jumps by {}",
                    t.t_s,
                    o.dtheta_counts - prev_d[a]
                );
            }
            prev_valid[a] = o.valid;
            prev_d[a] = o.dtheta_counts;
            let err = sum[a] - t.case_angle_rad[a] / w_rlg(cfg, a);
            if t.t_s >= ref_s && reference[a].is_none() {
                reference[a] = Some(err);
            }
            if t.t_s >= from_s {
                let err = err - reference[a].unwrap_or(0.0);
                out[a].0 = out[a].0.max(err.abs());
                out[a].1 = err;
            }
        }
    }
    out
}

#[test]
fn a_cold_start_with_the_dither_building_up_over_three_seconds_is_within_the_bound_after_ten() {
    for (start, build) in [(0.0, 3.0), (1.0, 3.0), (6.0, 3.0)] {
        let mut cfg = Scenario::Static.config(5);
        cfg.duration_s = start + build + 30.0;
        for a in cfg.axes.iter_mut() {
            a.dither_start_s = Some(start);
            a.dither_build_s = build;
        }
        let e = error_after(&cfg, start, start + 10.0);
        eprintln!(
            "dither from {start} s, built in {build} s: after {} s max/end {e:.2?} pulses",
            start + 10.0
        );
        for a in 0..3 {
            assert!(
                e[a].0 <= 2.5,
                "start {start} s axis {a}: max {:.2} pulses after 10 s",
                e[a].0
            );
        }
    }
}

#[test]
fn a_warm_up_longer_than_the_buffer_counts_nothing_twice() {
    // no dither for 12 s (the buffer, ~4.5 s, drains twice), then 1 s of
    // build-up: every pulse once, whatever the warm-up's length
    let mut cfg = Scenario::Static.config(6);
    cfg.duration_s = 35.0;
    for a in cfg.axes.iter_mut() {
        a.dither_start_s = Some(12.0);
        a.dither_build_s = 1.0;
    }
    let e = error_after(&cfg, 12.0, 25.0);
    eprintln!("dither from 12 s: after 25 s max/end {e:.2?} pulses");
    for a in 0..3 {
        assert!(e[a].0 <= 2.5, "axis {a}: max {:.2} pulses", e[a].0);
    }
}

/// One corrupted counter value (bit `bit` of `counter` on axis 0 at 10 s):
/// max |difference| of the integrated angle against the same run without
/// it, and the difference at the end, per axis, pulses. The plausibility
/// rule flags it; for a latched counter the corrupted sample is latched
/// onto the next one, as `rlg_source::CounterAssembler` does.
fn flip_cost(scen: Scenario, counter: FlipCounter, bit: u32, latched: bool) -> [(f64, f64); 3] {
    let mut cfg = scen.config(2);
    cfg.duration_s = 20.0;
    let clean = cfg.clone();
    cfg.counter_faults.bit_flips = vec![BitFlip {
        at_s: 10.0,
        axis: 0,
        counter,
        bit,
        latched,
    }];
    // the configured maximum rate's bound (rlgd's default [can] max_rate_dps)
    let max_counts = (2000.0 * 3600.0 / 1.0 / cfg.rate_hz).ceil() as u32;
    let run = |cfg: &SimConfig| -> Vec<[f64; 3]> {
        let mut e = [0, 1, 2].map(|a| AxisEstimator::new(est_config(cfg, a)));
        let mut sum = [0.0f64; 3];
        let mut out = Vec::new();
        let mut held: Option<rlg_types::RawSample> = None;
        for (mut s, _) in Simulator::new(cfg).expect("sim") {
            if let Some(mut h) = held.take() {
                h.latch(&s);
                h.flags &= !(rlg_types::SampleFlags::COUNTER_AMBIGUITY
                    | rlg_types::SampleFlags::IMPLAUSIBLE_ANY);
                h.flag_implausible(max_counts);
                s = h;
            } else if latched && s.clone().flag_implausible(max_counts) {
                held = Some(s);
                out.push([f64::NAN; 3]);
                continue;
            } else {
                s.flag_implausible(max_counts);
            }
            for a in 0..3 {
                sum[a] += e[a].update(input(&s, a)).dtheta_counts;
            }
            out.push(sum);
        }
        out
    };
    let (a, b) = (run(&cfg), run(&clean));
    let mut r = [(0.0f64, 0.0f64); 3];
    for (x, y) in a.iter().zip(&b) {
        for k in 0..3 {
            if !x[k].is_nan() {
                r[k].0 = r[k].0.max((x[k] - y[k]).abs());
                r[k].1 = x[k] - y[k];
            }
        }
    }
    r
}

#[test]
fn a_corrupted_counter_value_costs_at_most_one_pulse_and_leaves_no_offset() {
    for scen in [Scenario::Static, Scenario::Maneuver] {
        for (counter, latched) in [
            (FlipCounter::Vf, true),
            (FlipCounter::Rlg, true),
            (FlipCounter::Vf, false),
            (FlipCounter::Rlg, false),
        ] {
            for bit in [12, 14] {
                let r = flip_cost(scen, counter, bit, latched);
                eprintln!(
                "{scen}: bit {bit} of {counter:?} (latched {latched}): max/end against the clean run {r:.3?} pulses"
            );
                for a in 0..3 {
                    if scen == Scenario::Static {
                        assert!(
                            r[a].0 <= 1.0,
                            "{scen} {counter:?} bit {bit} latched {latched} axis {a}: {:.3}",
                            r[a].0
                        );
                    }
                }
                if latched {
                    // the latched counter returns: nothing is lost
                    assert!(
                        r[0].1.abs() < 0.1,
                        "{counter:?} bit {bit}: offset {:.3}",
                        r[0].1
                    );
                }
            }
        }
    }
}

#[test]
fn the_frequency_loop_is_not_kicked_when_the_gain_gate_reopens() {
    // the V/F's counts drop to 85 % for 0.4 s (the gate holds K, phase and
    // frequency) and come back: the tracked frequency after the hold is
    // within 0.01 Hz of the truth, as before it
    let mut cfg = Scenario::Static.config(8);
    cfg.duration_s = 14.0;
    let mut e = AxisEstimator::new(est_config(&cfg, 0));
    let (mut scaled, mut worst_before, mut worst_after) = (0.0f64, 0.0f64, 0.0f64);
    let mut gated = false;
    for (s, t) in Simulator::new(&cfg).expect("sim") {
        let mut i = input(&s, 0);
        let g = if (8.0..8.4).contains(&t.t_s) {
            0.85
        } else {
            1.0
        };
        let before = scaled.round();
        scaled += g * i.vf as f64;
        i.vf = (scaled.round() - before) as i32;
        let o = e.update(i);
        let err = (o.freq_hz - t.dither_hz[0]).abs();
        gated |= (8.0..8.4).contains(&t.t_s) && !o.valid;
        if (5.0..8.0).contains(&t.t_s) {
            worst_before = worst_before.max(err);
        } else if t.t_s > 8.4 {
            worst_after = worst_after.max(err);
        }
        assert!(t.t_s < 5.0 || o.state != State::Warming);
    }
    eprintln!("frequency error before {worst_before:.4} Hz, after the gate {worst_after:.4} Hz");
    assert!(gated, "the V/F dip was seen");
    assert!(worst_after < 0.01, "kicked: {worst_after} Hz");
}

#[test]
fn a_long_csv_gap_kicks_neither_the_frequency_nor_the_gain() {
    // 10 s of CSV rows missing (their pulses gone, ICD §3). While no data
    // comes the dither's frequency and K drift on unseen (the frequency
    // coasts on the loop's learned drift): the error at the first sample
    // after the gap is what the gap left. From there it may only shrink,
    // within the noise before the gap. Before the learning was held for
    // the window over the hole, the loop read the phase the dither had
    // drifted by over the gap as a frequency error while the window slid
    // across it: 0.83 Hz off, valid. The integrated angle from the gap on
    // stays within 2 pulses of the truth's (the missing pulses are gone)
    let mut cfg = Scenario::Static.config(8);
    cfg.duration_s = 24.0;
    let w = w_rlg(&cfg, 0);
    let mut e = AxisEstimator::new(est_config(&cfg, 0));
    let mut missing = 0u32;
    let (mut f_before, mut k_before) = (0.0f64, 0.0f64);
    let mut at_gap: Option<(f64, f64)> = None;
    let (mut f_after, mut k_after) = (0.0f64, 0.0f64);
    let (mut base, mut sum, mut worst_valid) = (None::<f64>, 0.0f64, 0.0f64);
    for (s, t) in Simulator::new(&cfg).expect("sim") {
        if (8.0..18.0).contains(&t.t_s) {
            missing += 1;
            continue;
        }
        let mut i = input(&s, 0);
        i.missing = std::mem::take(&mut missing);
        let o = e.update(i);
        let ef = (o.freq_hz - t.dither_hz[0]).abs();
        let ek = (o.k_gain / t.k[0] - 1.0).abs();
        if (5.0..8.0).contains(&t.t_s) {
            f_before = f_before.max(ef);
            k_before = k_before.max(ek);
        } else if t.t_s >= 18.0 {
            at_gap.get_or_insert((ef, ek));
            f_after = f_after.max(ef);
            k_after = k_after.max(ek);
            let b = *base.get_or_insert(t.case_angle_rad[0] / w);
            sum += o.dtheta_counts;
            if o.valid {
                worst_valid = worst_valid.max((sum - (t.case_angle_rad[0] / w - b)).abs());
            }
        }
    }
    let (f0, k0) = at_gap.expect("samples after the gap");
    eprintln!(
        "10 s gap: frequency error before {f_before:.4} Hz, at the gap's end {f0:.4}, after {f_after:.4}; \
         K error before {:.3} %, at the gap's end {:.3} %, after {:.3} %; \
         worst valid angle error from the gap on {worst_valid:.2} pulses",
        100.0 * k_before,
        100.0 * k0,
        100.0 * k_after
    );
    assert!(
        f_after <= f0 + f_before,
        "frequency kicked: {f_after} Hz after, {f0} at the gap's end"
    );
    assert!(
        k_after <= k0 + k_before,
        "K kicked: {k_after} after, {k0} at the gap's end"
    );
    assert!(worst_valid < 2.0, "{worst_valid} pulses");
}
