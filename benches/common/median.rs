//! The benches' median, by the project's one percentile implementation
//! (hdrhistogram); included by `estimator.rs` and `strip.rs`.

/// Median of `v`, recorded in units of `unit` (1e-3 of the value's: a
/// time of ~150 ns given as ns is 150 000 units) at 4 significant digits
/// (1e-4 relative, below what the figures print). The histogram resizes
/// itself as `record` needs (`saturating_record` would clamp every value
/// to its initial range).
pub fn median(v: Vec<f64>, unit: f64) -> f64 {
    let mut h = hdrhistogram::Histogram::<u64>::new(4).expect("4 significant digits");
    for x in v {
        h.record((x / unit).round().max(1.0) as u64)
            .expect("a finite time in range");
    }
    h.value_at_quantile(0.5) as f64 * unit
}
