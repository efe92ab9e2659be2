//! The cost of one latched span (lost CAN frames: `span` periods in one
//! sample, every pulse in it) against the same run without it: the worst
//! difference of the integrated stripped angles after the span, per axis,
//! over six span positions, in RLG pulses.
//!
//! `cargo run --release -p rlg-estimator --example span_cost -- [PRESET]`
//! (default `static`; e.g. `demo`, `maneuver`, `realistic`).
#![allow(clippy::needless_range_loop)]

#[path = "../tests/integration/common.rs"]
mod common;

use gyro_sim::{Scenario, Simulator};
use rlg_estimator::{EstimatorConfig, EstimatorSettings};
use rlg_types::RawSample;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "static".into());
    let mut cfg = Scenario::from_name(&name)?.config(7);
    cfg.duration_s = 20.0;
    let c: [EstimatorConfig; 3] = std::array::from_fn(|a| {
        let x = &cfg.axes[a];
        EstimatorConfig::new(EstimatorSettings::with_defaults(
            cfg.rate_hz,
            x.nominal_dither_hz,
            x.rlg_pulse_arcsec,
            x.vf_pulse_arcsec,
        ))
        .expect("valid settings")
    });
    let samples: Vec<RawSample> = Simulator::new(&cfg)?.map(|(s, _)| s).collect();
    let base = common::latched_run(&c, &samples, 10_000, 0, 0).0;
    println!("{name}: worst |difference| after the span, pulses (x y z)");
    for l in [2u64, 5, 10, 16, 20, 30, 50] {
        let mut worst = [0.0f64; 3];
        for k0 in [12_000u64, 14_321, 16_777, 18_003, 21_111, 25_432] {
            let r = common::latched_run(&c, &samples, 10_000, k0, l).0;
            common::widen_worst(&mut worst, &r, &base);
        }
        println!(
            "span {l:3}: {:.2} {:.2} {:.2}",
            worst[0], worst[1], worst[2]
        );
    }
    Ok(())
}
