//! The cost of one latched span (lost CAN frames: `span` periods in one
//! sample, every pulse in it) against the same run without it: the worst
//! difference of the integrated stripped angles after the span, per axis,
//! over six span positions, in RLG pulses.
//!
//! `cargo run --release -p rlg-estimator --example span_cost -- [PRESET]`
//! (default `static`; e.g. `demo`, `maneuver`, `realistic`).
#![allow(clippy::needless_range_loop)]

use gyro_sim::{Scenario, Simulator};
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings};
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
    let base = run(&c, &samples, 0, 0);
    println!("{name}: worst |difference| after the span, pulses (x y z)");
    for l in [2u64, 5, 10, 16, 20, 30, 50] {
        let mut worst = [0.0f64; 3];
        for k0 in [12_000u64, 14_321, 16_777, 18_003, 21_111, 25_432] {
            let r = run(&c, &samples, k0, l);
            for a in 0..3 {
                for (x, y) in r[a].iter().zip(&base[a]) {
                    if !x.is_nan() {
                        worst[a] = worst[a].max((x - y).abs());
                    }
                }
            }
        }
        println!(
            "span {l:3}: {:.2} {:.2} {:.2}",
            worst[0], worst[1], worst[2]
        );
    }
    Ok(())
}

/// The integrated angle (counts) per axis at every `seq >= 10000`; inside
/// the span (periods `k0+1 ..= k0+m` latched into one sample) NaN.
fn run(c: &[EstimatorConfig; 3], samples: &[RawSample], k0: u64, m: u64) -> [Vec<f64>; 3] {
    let mut est = c.clone().map(AxisEstimator::new);
    let mut sum = [0.0f64; 3];
    let mut out: [Vec<f64>; 3] = Default::default();
    let mut pending: Option<RawSample> = None;
    let mut held = 0;
    for s in samples {
        let s = if m > 0 && s.seq > k0 && s.seq <= k0 + m {
            match pending.as_mut() {
                Some(p) => p.latch(s),
                None => pending = Some(*s),
            }
            if s.seq < k0 + m {
                held += 1;
                continue;
            }
            pending.take().unwrap_or(*s)
        } else {
            *s
        };
        for a in 0..3 {
            let o = est[a].update(AxisInput::from_sample(&s, rlg_types::Axis::ALL[a]));
            sum[a] += o.dtheta_counts;
            if s.seq >= 10_000 {
                out[a].extend(std::iter::repeat_n(f64::NAN, held));
                out[a].push(sum[a]);
            }
        }
        held = 0;
    }
    out
}
