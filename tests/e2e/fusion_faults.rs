//! Fusion's stand-in driven exactly as in the daemon, without processes:
//! the raw stream, three workers' messages (the workers' estimator and
//! message code), a worker that dies and is restarted warm from the health
//! parameters, or stalls; deterministic, so that the angle error of the
//! hand-over itself is measured (the process tests in `pipeline.rs` add the
//! scheduling).

use crate::common;
use gyro_sim::{Scenario, Simulator};
use rlg_config::Config;
use rlg_estimator::{AxisEstimator, AxisInput, WarmStart};
use rlg_fusion::{axis_msg, Fusion};
use rlg_ipc::{AxisHealth, RateFlags, RawMsg};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    None,
    /// Dead at `at`, a new worker from `at + down` on (warm from the
    /// parameters of 100 ms before the death).
    Death {
        down: f64,
    },
    /// Stopped at `at` for `down`; its raw buffer (4096) overflows beyond 2 s.
    Stall {
        down: f64,
    },
}

/// Returns the integrated error vs truth (max pulses after 5 s) per axis and
/// the stand-in samples.
fn run(fault: Fault, axis: usize, at: f64) -> ([f64; 3], u64) {
    let cfg = Config::embedded_default();
    let mut sc = Scenario::Demo.config(1);
    sc.drift_horizon_s = Some(sc.duration_s);
    sc.duration_s = 16.0;
    let period_ns = 500_000u64;
    let mut fusion = Fusion::new(&cfg.estimators, 4096, None);
    let mut est = cfg.estimators.clone().map(AxisEstimator::new);
    let mut health_params: Option<WarmStart> = None;
    let mut restarted = false;
    let mut backlog: std::collections::VecDeque<RawMsg> = Default::default();
    let w: [f64; 3] = std::array::from_fn(|a| cfg.estimators[a].rlg_pulse_rad);
    let mut sum = [0.0; 3];
    let mut worst = [0.0f64; 3];
    let mut stood = 0;
    let mut truth = std::collections::VecDeque::new();
    for (s, t) in Simulator::new(&sc).expect("sim") {
        let now = s.seq * period_ns + 1_000_000_000;
        let raw = RawMsg::from_sample(&s, now);
        truth.push_back(t);
        fusion.push_raw(raw, now);
        for a in 0..3 {
            let (down, dead) = match fault {
                Fault::Death { down } => (down, true),
                Fault::Stall { down } => (down, false),
                Fault::None => (0.0, false),
            };
            let out_of_service = a == axis && t.t_s >= at && t.t_s < at + down;
            if out_of_service {
                if !dead {
                    backlog.push_back(raw);
                    if backlog.len() > 4096 {
                        backlog.pop_front(); // iceoryx2 safe overflow
                    }
                }
                continue;
            }
            if a == axis && dead && !restarted && t.t_s >= at + down {
                restarted = true;
                est[a] = AxisEstimator::new(cfg.estimators[a].clone());
                est[a].restart(health_params);
            }
            // a continued worker drains its backlog first
            while let Some(b) = (a == axis).then(|| backlog.pop_front()).flatten() {
                let o = est[a].update(AxisInput::from_sample(&b.sample(), rlg_types::Axis::ALL[a]));
                fusion.push(axis_msg(a, &b, &o));
            }
            let o = est[a].update(AxisInput::from_sample(&s, rlg_types::Axis::ALL[a]));
            let m = axis_msg(a, &raw, &o);
            if a == axis && t.t_s < at - 0.1 && m.valid != 0 {
                let h = AxisHealth::from(&m);
                health_params = Some(WarmStart {
                    k_gain: h.k_gain,
                    bias_counts: h.bias_counts,
                    freq_hz: h.freq_hz,
                    phase_rad: h.phase_rad,
                });
            }
            fusion.push(m);
        }
        while let Some(r) = fusion.pop(now) {
            let t = truth.pop_front().expect("truth of every sample");
            assert_eq!(t.seq, r.seq, "one output per raw sample, in order");
            if r.rate_flags().contains(RateFlags::STAND_IN) {
                stood += 1;
            }
            for a in 0..3 {
                sum[a] += r.dtheta_rad[a];
                if t.t_s > 5.0 {
                    worst[a] = worst[a].max(((sum[a] - t.case_angle_rad[a]) / w[a]).abs());
                }
            }
        }
    }
    (worst, stood)
}

/// The stand-in holds the worker's last reported bias (see `FrozenStrip`):
/// its angle departs from the worker's as the V/F bias of these simulated
/// gyros wanders on (measured: 0.86 pulse for a 1 s death, 3.7 for a 3 s
/// stall).
#[test]
fn death_and_stall_cost_at_most_a_pulse_and_a_half_per_second_stood_in() {
    let _turn = common::turn();
    let (none, n) = run(Fault::None, 1, 8.0);
    assert_eq!(n, 0);
    eprintln!("no fault: {none:?}");
    for (f, axis) in [
        (Fault::Death { down: 0.4 }, 1),
        (Fault::Death { down: 1.0 }, 2),
        (Fault::Stall { down: 1.0 }, 2),
        (Fault::Stall { down: 3.0 }, 0),
    ] {
        let (e, n) = run(f, axis, 8.0);
        eprintln!("{f:?} axis {axis}: {e:?}, {n} stood in");
        assert!(n > 0);
        let bound = (1.5 * n as f64 / 2000.0).max(1.0);
        for a in 0..3 {
            assert!(
                e[a] < none[a] + bound,
                "{f:?} axis {a}: {} vs {} without fault",
                e[a],
                none[a]
            );
        }
    }
}

/// A fusion killed after publishing sample 15999 and restarted 0.1 s later
/// (`resume_after`): it takes the samples it missed from the services'
/// history (the last 2048 of each), republishes its predecessor's last
/// `REPUBLISH` unchanged (flagged `REPEAT`), publishes every later one once,
/// and its own integrity check starts anew and holds.
#[test]
fn a_restarted_fusion_continues_from_the_history() {
    let _turn = common::turn();
    let cfg = Config::embedded_default();
    let mut sc = Scenario::Demo.config(1);
    sc.drift_horizon_s = Some(sc.duration_s);
    sc.duration_s = 16.0;
    let period_ns = 500_000u64;
    let mut est = cfg.estimators.clone().map(AxisEstimator::new);
    let mut fusion = Fusion::new(&cfg.estimators, 4096, None);
    let (last_published, restart_at) = (15_999u64, 16_200u64);
    let mut history: std::collections::VecDeque<(RawMsg, [rlg_ipc::AxisMsg; 3])> =
        Default::default();
    let w: [f64; 3] = std::array::from_fn(|a| cfg.estimators[a].rlg_pulse_rad);
    let (mut sum, mut worst) = ([0.0; 3], [0.0f64; 3]);
    let mut truth = std::collections::VecDeque::new();
    let mut next = 0u64;
    let (mut published, mut repeats) = (Vec::<rlg_ipc::StrippedRate>::new(), 0u64);
    for (s, t) in Simulator::new(&sc).expect("sim") {
        let now = s.seq * period_ns + 1_000_000_000;
        let raw = RawMsg::from_sample(&s, now);
        truth.push_back(t);
        let msgs: [rlg_ipc::AxisMsg; 3] = std::array::from_fn(|a| {
            let o = est[a].update(AxisInput::from_sample(&s, rlg_types::Axis::ALL[a]));
            axis_msg(a, &raw, &o)
        });
        history.push_back((raw, msgs));
        if history.len() > 2048 {
            history.pop_front();
        }
        if s.seq <= last_published || s.seq >= restart_at {
            if s.seq == restart_at {
                // the successor: resumes after the last sample published, from the history
                fusion = Fusion::new(&cfg.estimators, 4096, None);
                fusion.resume_after(last_published);
                for (r, ms) in &history {
                    fusion.push_raw(*r, now);
                    for m in ms {
                        fusion.push(*m);
                    }
                }
            } else {
                fusion.push_raw(raw, now);
                for m in msgs {
                    fusion.push(m);
                }
            }
        }
        while let Some(r) = fusion.pop(now) {
            if r.rate_flags().contains(RateFlags::REPEAT) {
                // the predecessor's last samples again, as they were
                let p = published[r.seq as usize];
                assert!(r.seq <= last_published, "seq {} repeated", r.seq);
                assert_eq!(
                    (r.dtheta_rad, r.valid, r.span),
                    (p.dtheta_rad, p.valid, p.span),
                    "seq {}: a repeat is the sample published",
                    r.seq
                );
                repeats += 1;
                continue;
            }
            published.push(r);
            assert_eq!(r.seq, next, "every sample once, in order");
            assert!(!r.rate_flags().contains(RateFlags::GAP));
            next += 1;
            while truth.front().is_some_and(|t| t.seq < r.seq) {
                truth.pop_front();
            }
            let t = truth.pop_front().expect("truth");
            for a in 0..3 {
                sum[a] += r.dtheta_rad[a];
                if t.t_s > 5.0 {
                    worst[a] = worst[a].max(((sum[a] - t.case_angle_rad[a]) / w[a]).abs());
                }
            }
        }
    }
    assert_eq!(next, 32_000);
    assert_eq!(
        repeats,
        rlg_ipc::REPUBLISH,
        "the predecessor's last samples again"
    );
    let mut h = AxisHealth::default();
    let integrity: Vec<f64> = (0..3)
        .map(|a| {
            fusion.axis_health(a, &mut h);
            h.integrity_pulses
        })
        .collect();
    eprintln!("angle vs truth {worst:?}, integrity after the restart {integrity:?}");
    for a in 0..3 {
        assert!(worst[a] < 1.5, "axis {a}: {}", worst[a]);
        assert!(
            integrity[a].abs() < 1.5,
            "axis {a}: integrity {}",
            integrity[a]
        );
    }
}
