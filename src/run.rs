//! `rlgd run` (first step): the estimator on the built-in simulated gyro,
//! paced at the INS rate with absolute deadlines, one status line per
//! second. The multi-process iceoryx2 pipeline (driver, per-axis workers,
//! fusion, ICD §7) replaces the in-process loop in the pipeline issue; the
//! per-sample step is the same (`Strippers::step`).

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use gyro_sim::{Scenario, Simulator};

use crate::config::Config;
use crate::strip::{Method, Strippers};

/// Options of `rlgd run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Stop after this long, s (`None`: until interrupted).
    pub duration_s: Option<f64>,
    /// Run as fast as possible instead of at the INS rate.
    pub unpaced: bool,
    /// Seed of the simulated gyro.
    pub seed: u64,
}

/// Runs the simulated gyro through the estimator; prints a status line per second.
pub fn run(cfg: &Config, o: &RunOptions) -> Result<()> {
    let mut sim_cfg = Scenario::Demo.config(o.seed);
    sim_cfg.rate_hz = cfg.rate_hz;
    if let Some(d) = o.duration_s {
        sim_cfg.duration_s = d;
        sim_cfg.drift_horizon_s = Some(Scenario::Demo.config(o.seed).duration_s);
    }
    let sim = Simulator::new(&sim_cfg).context("simulated gyro")?;
    let mut strippers = Strippers::new(cfg, Method::Estimator);
    let w_rlg: [f64; 3] = std::array::from_fn(|a| cfg.estimators[a].rlg_pulse_rad);
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let start = Instant::now();
    let mut angle = [0.0f64; 3];
    let per_line = cfg.rate_hz.round() as u64;
    for (k, (s, _)) in sim.enumerate() {
        if !o.unpaced {
            // absolute deadline: sample k latches at start + (k+1) T
            let deadline = start + period * (k as u32 + 1);
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
        }
        let (row, outs) = strippers.step(&s, &w_rlg);
        for a in 0..3 {
            angle[a] += row.dtheta_rad[a];
        }
        if (k as u64 + 1).is_multiple_of(per_line) {
            let valid: String = ["x", "y", "z"]
                .iter()
                .enumerate()
                .map(|(a, n)| if row.valid >> a & 1 == 1 { *n } else { "-" })
                .collect();
            let mut line = format!("t {:7.1} s  samples {:>9}  valid {valid}", s.t_s, k + 1);
            if let Some(outs) = outs {
                for (a, n) in ["x", "y", "z"].iter().enumerate() {
                    line += &format!(
                        " | {n} K {:.5} b {:+.4} f {:.2} Hz angle {:+.4} deg",
                        outs[a].k_gain,
                        outs[a].bias_counts,
                        outs[a].freq_hz,
                        angle[a].to_degrees()
                    );
                }
            }
            println!("{line}");
        }
    }
    Ok(())
}
