//! Prints the estimator's state against the simulator's truth over time:
//! `cargo run --release -p rlg-estimator --example trace -- SCENARIO AXIS SECONDS [exp]`.
use gyro_sim::{Scenario, Simulator};
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings, WindowKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let scen = Scenario::from_name(args.get(1).map(String::as_str).unwrap_or("paper"))?;
    let a: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let mut cfg = scen.config(
        std::env::var("SEED")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(7),
    );
    cfg.duration_s = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    if let Some(d) = std::env::var("DROP").ok().and_then(|v| v.parse().ok()) {
        cfg.faults.drop_fraction = d;
    }
    let ax = &cfg.axes[a];
    let mut s = EstimatorSettings::with_defaults(
        cfg.rate_hz,
        ax.nominal_dither_hz,
        ax.rlg_pulse_arcsec,
        ax.vf_pulse_arcsec,
    );
    if args.get(4).is_some_and(|v| v == "exp") {
        s.window = WindowKind::Exponential;
    }
    if std::env::var("NOTRACK").is_ok() {
        s.track_frequency = false;
    }
    if std::env::var("NOPHASE").is_ok() {
        s.phase_compensation = false;
    }
    let mut e = AxisEstimator::new(EstimatorConfig::new(s)?);
    if std::env::var("WARM").is_ok() {
        let t0 = Simulator::new(&cfg)?
            .next()
            .map(|x| x.1)
            .unwrap_or_default();
        e.restart(Some(rlg_estimator::WarmStart {
            k_gain: t0.k[a],
            bias_counts: t0.vf_bias_counts[a],
            freq_hz: t0.dither_hz[a],
            phase_rad: t0.phase_lag_rad[a],
        }));
    }
    let w = ax.rlg_pulse_arcsec * std::f64::consts::PI / 648000.0;
    let (mut sum, mut bsum_est, mut bsum_true) = (0.0, 0.0, 0.0);
    let every = (cfg.rate_hz / 4.0) as u64;
    let mut last_err = 0.0;
    let mut after = 0;
    for (smp, t) in Simulator::new(&cfg)? {
        let o = e.update(AxisInput::from_sample(&smp, rlg_types::Axis::ALL[a]));
        sum += o.dtheta_counts;
        bsum_est += o.bias_counts;
        bsum_true += t.vf_bias_counts[a];

        if smp.missing > 0 {
            after = 4;
        }
        if after > 0 {
            after -= 1;
            println!(
                "seq {} missing {} span {} err {:.3} -> {:.3} state {:?}",
                smp.seq,
                smp.missing,
                smp.span,
                last_err,
                sum - t.case_angle_rad[a] / w,
                o.state
            );
        }
        last_err = sum - t.case_angle_rad[a] / w;
        if smp.seq % every == 0
            || (std::env::var("FINE").is_ok()
                && (1900..2400).contains(&smp.seq)
                && smp.seq % 20 == 0)
        {
            println!(
                "t {:7.3} {:>9} ar {:.1} err {:8.3} K {:.6}/{:.6} b {:.4}/{:.4} sum(b) diff {:9.3} f {:.4}/{:.4} ph {:.5}/{:.5} res {:.2} amp {:.1}",
                t.t_s,
                o.reason.as_str(),
                o.amp_rlg_counts,
                sum - t.case_angle_rad[a] / w,
                o.k_gain,
                t.k[a],
                o.bias_counts,
                t.vf_bias_counts[a],
                bsum_est - bsum_true,
                o.freq_hz,
                t.dither_hz[a],
                o.phase_rad,
                t.phase_lag_rad[a],
                o.residual_counts,
                o.amp_vf_counts
            );
        }
    }
    Ok(())
}
