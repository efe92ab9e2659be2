//! Where the estimator's error on the `realistic` gyro comes from: the
//! estimator and the oracle (true K, bias, phase) on the same data, with
//! each real-gyro behaviour left out in turn and alone.
//!
//! ```text
//! cargo run --release -p rlg-estimator --example ablate               # ablation, realistic, 120 s
//! cargo run --release -p rlg-estimator --example ablate -- maneuver   # the same, realistic-maneuver
//! cargo run --release -p rlg-estimator --example ablate -- multi [N]  # seeds 1..N (6), 60 s, realistic and paper gyro
//! cargo run --release -p rlg-estimator --example ablate -- trace AXIS [PRESET [SEED]]
//!     # one axis ten times a second (realistic, seed 1 by default): error, oracle's, bias part
//! ```
//!
//! Figures are integrated-angle errors against the simulator's truth after
//! 10 s, in RLG pulses, per axis (x/y/z). The trace's bias part is `sum K
//! (b_est - b_true)` over the valid samples: the integrated error the bias
//! estimate alone explains.
#![allow(clippy::needless_range_loop)]

#[path = "../tests/integration/common.rs"]
mod common;

use common::{est_config, estimator, input, oracle, run, AxisErr};
use gyro_sim::{AmplitudeLaw, Scenario, SimConfig, Simulator};
use rlg_estimator::baselines::{OracleStrip, TrueParams};
use rlg_estimator::{AxisEstimator, EstimatorConfig};

const WARMUP_S: f64 = 10.0;

fn cfgs(cfg: &SimConfig) -> [EstimatorConfig; 3] {
    std::array::from_fn(|a| est_config(cfg, a))
}

/// A real-gyro behaviour of the `realistic` preset and how to switch it off.
struct Knob {
    name: &'static str,
    off: fn(&mut SimConfig),
}

const KNOBS: [Knob; 8] = [
    Knob {
        name: "pulsed drive",
        off: |c| {
            c.axes
                .iter_mut()
                .for_each(|a| a.amp_law = AmplitudeLaw::default())
        },
    },
    Knob {
        name: "phase noise",
        off: |c| {
            c.axes
                .iter_mut()
                .for_each(|a| a.phase_noise_deg_per_sqrt_s = 0.0)
        },
    },
    Knob {
        name: "V/F white noise",
        off: |c| {
            c.axes
                .iter_mut()
                .for_each(|a| a.vf_white_noise_dps_per_sqrt_hz = 0.0)
        },
    },
    Knob {
        name: "V/F flicker",
        off: |c| c.axes.iter_mut().for_each(|a| a.vf_flicker_dps = 0.0),
    },
    Knob {
        name: "V/F cubic",
        off: |c| c.axes.iter_mut().for_each(|a| a.vf_cubic = 0.0),
    },
    Knob {
        name: "latch skew",
        off: |c| c.axes.iter_mut().for_each(|a| a.vf_latch_skew_s = 0.0),
    },
    Knob {
        name: "dither coupling",
        off: |c| c.axes.iter_mut().for_each(|a| a.dither_coupling = [0.0; 3]),
    },
    Knob {
        name: "latch jitter",
        off: |c| c.latch_jitter_s = 0.0,
    },
];

fn triple(e: &[AxisErr; 3], f: impl Fn(&AxisErr) -> f64) -> String {
    format!("{:.2}/{:.2}/{:.2}", f(&e[0]), f(&e[1]), f(&e[2]))
}

fn case(name: &str, cfg: &SimConfig) {
    let e = run(cfg, estimator(cfgs(cfg)), WARMUP_S);
    let o = run(cfg, oracle(cfgs(cfg)), WARMUP_S);
    println!(
        "{name:>26}: max {} rms {} | oracle max {} rms {}",
        triple(&e, |x| x.max),
        triple(&e, |x| x.rms),
        triple(&o, |x| x.max),
        triple(&o, |x| x.rms)
    );
}

fn ablation(scen: Scenario) {
    let base = scen.config(1);
    println!("{scen}, seed 1, {} s", base.duration_s);
    case("all", &base);
    let mut none = base.clone();
    KNOBS.iter().for_each(|k| (k.off)(&mut none));
    case("none (the paper gyro)", &none);
    for k in &KNOBS {
        let mut c = base.clone();
        (k.off)(&mut c);
        case(&format!("all but {}", k.name), &c);
    }
    for k in &KNOBS {
        let mut c = base.clone();
        KNOBS
            .iter()
            .filter(|j| j.name != k.name)
            .for_each(|j| (j.off)(&mut c));
        case(&format!("only {}", k.name), &c);
    }
}

fn multi(seeds: u64) {
    for (label, paper) in [("realistic", false), ("paper gyro", true)] {
        let (mut em, mut om) = ([0.0f64; 3], [0.0f64; 3]);
        let (mut er, mut or) = ([0.0f64; 3], [0.0f64; 3]);
        for seed in 1..=seeds {
            let mut c = Scenario::Realistic.config(seed);
            c.duration_s = 60.0;
            if paper {
                c.axes = Scenario::paper_axes();
                c.latch_jitter_s = 0.0;
            }
            let e = run(&c, estimator(cfgs(&c)), WARMUP_S);
            let o = run(&c, oracle(cfgs(&c)), WARMUP_S);
            for a in 0..3 {
                em[a] = em[a].max(e[a].max);
                om[a] = om[a].max(o[a].max);
                er[a] += e[a].rms / seeds as f64;
                or[a] += o[a].rms / seeds as f64;
            }
        }
        println!(
            "{label:>10}, seeds 1-{seeds}, 60 s: max {:.2}/{:.2}/{:.2} (oracle {:.2}/{:.2}/{:.2}), mean rms {:.2}/{:.2}/{:.2} (oracle {:.2}/{:.2}/{:.2})",
            em[0], em[1], em[2], om[0], om[1], om[2], er[0], er[1], er[2], or[0], or[1], or[2]
        );
    }
}

fn trace(cfg: &SimConfig, a: usize) {
    let c = est_config(cfg, a);
    let mut e = AxisEstimator::new(c.clone());
    let mut o = OracleStrip::new(&c);
    let w = cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0;
    let every = (cfg.rate_hz / 10.0).round().max(1.0) as u64;
    let (mut se, mut so, mut bias_part) = (0.0, 0.0, 0.0);
    println!("t_s  error  oracle  bias_part  (pulses, axis {a})");
    let Ok(sim) = Simulator::new(cfg) else {
        eprintln!("invalid simulator configuration");
        return;
    };
    for (s, t) in sim {
        let i = input(&s, a);
        let oe = e.update(i);
        let oo = o.strip_with(
            i,
            TrueParams {
                k_gain: t.k[a],
                bias_counts: t.vf_bias_counts[a],
                phase_rad: t.phase_lag_rad[a],
                freq_hz: t.dither_hz[a],
            },
        );
        se += oe.dtheta_counts;
        so += oo.dtheta_counts;
        if oe.valid {
            bias_part += t.k[a] * (oe.bias_counts - t.vf_bias_counts[a]);
        }
        if s.seq % every == 0 {
            let truth = t.case_angle_rad[a] / w;
            println!(
                "{:6.1} {:+7.3} {:+7.3} {:+7.3}",
                t.t_s,
                se - truth,
                so - truth,
                bias_part
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| args.get(i).map(String::as_str);
    match arg(0) {
        None => ablation(Scenario::Realistic),
        Some("maneuver") => ablation(Scenario::RealisticManeuver),
        Some("multi") => multi(arg(1).and_then(|s| s.parse().ok()).unwrap_or(6)),
        Some("trace") => {
            let axis = arg(1).and_then(|s| s.parse().ok()).unwrap_or(0usize).min(2);
            let scen = arg(2)
                .and_then(|s| Scenario::from_name(s).ok())
                .unwrap_or(Scenario::Realistic);
            let seed = arg(3).and_then(|s| s.parse().ok()).unwrap_or(1);
            trace(&scen.config(seed), axis);
        }
        Some(other) => eprintln!("unknown mode {other:?}: none, maneuver, multi [N], trace AXIS"),
    }
}
