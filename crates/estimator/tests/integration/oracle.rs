//! The recursive window against the paper's batch solve (eq. 11) with
//! nalgebra, over long runs: rounding drift must stay bounded (1e-9 relative).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rlg_estimator::lse::{batch_solve, Row, SlidingFit, CHANNELS};
use rlg_estimator::WindowKind;

/// Feeds `samples` rows of a chirping sinusoid with bias ramp, case-motion-like
/// RLG content, quantisation and occasional multi-period rows; compares with
/// the batch oracle every ~10^4 rows. Returns the worst relative deviation.
fn run<const P: usize>(kind: WindowKind, n: usize, samples: usize, seed: u64) -> f64 {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut sut = SlidingFit::<P>::new(kind, n);
    let mut hist: Vec<Row<P>> = Vec::new();
    let mut phase = 0.3f64;
    let mut omega = 1.29f64;
    let mut end = 0u64;
    let mut worst = 0.0f64;
    let keep = match kind {
        WindowKind::Rectangular => n,
        WindowKind::Exponential => 40 * n, // older weights < e^-40
    };
    for k in 0..samples {
        omega += rng.random_range(-1e-5..1e-5);
        let span: u32 = if rng.random_bool(0.002) {
            rng.random_range(2..5)
        } else {
            1
        };
        let (mut hc, mut hs) = (0.0, 0.0);
        for _ in 0..span {
            phase += omega;
            hc += phase.cos();
            hs += phase.sin();
        }
        end += span as u64;
        let m = span as f64;
        let mut h = [0.0; P];
        h[0] = hc;
        h[1] = hs;
        h[2] = m;
        if P == 4 {
            h[3] = -(m * (m - 1.0) / 2.0) / n as f64;
        }
        let t = end as f64 * 5e-4;
        let z: [f64; CHANNELS] = [
            (110.0 * hc - 20.0 * hs + (0.3 + 1e-3 * t) * m + rng.random_range(-0.5..0.5)).round(),
            (100.0 * hc + 25.0 * hs + 40.0 * m * (0.7 * t).sin() + rng.random_range(-0.5..0.5))
                .round(),
        ];
        let row = Row { h, end, z };
        sut.push(row);
        hist.push(row);
        if hist.len() > 2 * keep {
            hist.drain(..keep);
        }
        if k > 2 * n && k % 9973 == 0 {
            let start = hist.len().saturating_sub(keep);
            let rows: Vec<_> = hist[start..]
                .iter()
                .map(|r| {
                    let mut h = r.h;
                    if P == 4 {
                        h[3] += h[2] * (r.end as f64 - end as f64) / n as f64;
                    }
                    (h, r.z, end - r.end)
                })
                .collect();
            let w: Vec<f64> = rows
                .iter()
                .map(|r| match kind {
                    WindowKind::Rectangular => 1.0,
                    WindowKind::Exponential => sut.lambda().powf(r.2 as f64),
                })
                .collect();
            let oracle = batch_solve::<P>(&rows, &w).expect("oracle solvable");
            let got = sut.solve().expect("window solvable");
            for c in 0..CHANNELS {
                let scale = oracle[c].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                for j in 0..P {
                    worst = worst.max((got.x[c][j] - oracle[c][j]).abs() / scale);
                }
            }
        }
    }
    worst
}

#[test]
fn rectangular_window_matches_batch_over_a_long_run() {
    let worst = run::<4>(WindowKind::Rectangular, 200, 2_000_000, 1);
    assert!(worst < 1e-9, "relative deviation {worst:e}");
    let worst = run::<3>(WindowKind::Rectangular, 97, 500_000, 2);
    assert!(worst < 1e-9, "relative deviation {worst:e}");
}

#[test]
fn exponential_forgetting_matches_weighted_batch() {
    let worst = run::<4>(WindowKind::Exponential, 50, 400_000, 3);
    assert!(worst < 1e-9, "relative deviation {worst:e}");
}
