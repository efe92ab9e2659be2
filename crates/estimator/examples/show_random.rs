//! Prints the `random` preset's gyro for a seed:
//! `cargo run --release -p rlg-estimator --example show_random -- SEED`.
fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let cfg = gyro_sim::Scenario::Random.config(seed);
    println!("rate {} Hz", cfg.rate_hz);
    for (n, a) in rlg_types::Axis::ALL.into_iter().zip(&cfg.axes) {
        println!(
            "{n}: dither {} (+{:.2} Hz, drift {:.2}) gain {:.3} drift {:.3} lag {:.2} deg offset {:.3}->{:.3} dps pulses {}/{} c0 {:.2}/{:.2}",
            a.nominal_dither_hz, a.freq_offset_hz, a.freq_drift_hz, a.vf_gain, a.gain_drift, a.vf_phase_lag_deg,
            a.offset_initial_dps, a.offset_final_dps, a.rlg_pulse_arcsec, a.vf_pulse_arcsec, a.c0_rlg, a.c0_vf
        );
    }
}
