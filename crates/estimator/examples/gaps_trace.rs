//! Experiment: CSV gaps from the simulator's drop faults; the integrated
//! error (case rotation over the missing rows excluded) at every gap,
//! estimator and oracle.
#![allow(clippy::needless_range_loop)]

use gyro_sim::{Scenario, Simulator};
use rlg_estimator::baselines::{OracleStrip, TrueParams};
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings};

fn main() {
    let mut cfg = Scenario::Static.config(9);
    cfg.duration_s = 60.0;
    cfg.faults.drop_fraction = 0.01;
    cfg.faults.drop_burst_max = 60;
    let c: [EstimatorConfig; 3] = std::array::from_fn(|a| {
        let x = &cfg.axes[a];
        EstimatorConfig::new(EstimatorSettings::with_defaults(
            cfg.rate_hz,
            x.nominal_dither_hz,
            x.rlg_pulse_arcsec,
            x.vf_pulse_arcsec,
        ))
        .unwrap()
    });
    let mut clean_cfg = cfg.clone();
    clean_cfg.faults.drop_fraction = 0.0;
    let clean: Vec<[f64; 3]> = Simulator::new(&clean_cfg)
        .unwrap()
        .map(|(_, t)| t.case_angle_rad)
        .collect();
    let mut est = c.clone().map(AxisEstimator::new);
    let mut orc = c.clone().map(|c| OracleStrip::new(&c));
    let w: [f64; 3] =
        std::array::from_fn(|a| cfg.axes[a].rlg_pulse_arcsec * std::f64::consts::PI / 648_000.0);
    let (mut se, mut so, mut lost) = ([0.0f64; 3], [0.0f64; 3], [0.0f64; 3]);
    let mut prev = None::<u64>;
    for (s, t) in Simulator::new(&cfg).unwrap() {
        if s.missing > 0 {
            let p = prev.unwrap();
            for a in 0..3 {
                lost[a] += clean[(s.seq - 1) as usize][a] - clean[p as usize][a];
            }
            let e: Vec<String> = (0..3)
                .map(|a| {
                    format!(
                        "{:+.2}/{:+.2}",
                        se[a] - (t.case_angle_rad[a] - lost[a]) / w[a],
                        so[a] - (t.case_angle_rad[a] - lost[a]) / w[a]
                    )
                })
                .collect();
            println!(
                "t {:6.3} gap {:3} before: est/oracle {}",
                t.t_s,
                s.missing,
                e.join("  ")
            );
        }
        prev = Some(s.seq);
        for a in 0..3 {
            let i = AxisInput::from_sample(&s, rlg_types::Axis::ALL[a]);
            se[a] += est[a].update(i).dtheta_counts;
            so[a] += orc[a]
                .strip_with(
                    i,
                    TrueParams {
                        k_gain: t.k[a],
                        bias_counts: t.vf_bias_counts[a],
                        phase_rad: t.phase_lag_rad[a],
                        freq_hz: t.dither_hz[a],
                    },
                )
                .dtheta_counts;
        }
    }
}
