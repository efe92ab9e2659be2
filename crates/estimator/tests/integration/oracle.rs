//! The recursive window against the paper's batch solve (eq. 11) with
//! nalgebra, over long runs: rounding drift must stay bounded (1e-9 relative),
//! whether each row's sums follow at once or wait for the solve
//! ([`SlidingFit::push_deferred`]).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rlg_estimator::lse::{batch_solve, Row, SlidingFit, CHANNELS};
use rlg_estimator::WindowKind;

/// Feeds `samples` rows of a chirping sinusoid with bias ramp, case-motion-like
/// RLG content, quantisation and occasional multi-period rows; compares with
/// the batch oracle every ~10^4 rows. With `defer` > 0, rows are pushed
/// deferred but every `defer`-th (the estimator's pattern: a solve every
/// 8th), and periods go missing now and then (the ramp's origin moves over
/// them). Returns the worst relative deviation.
fn run<const P: usize>(kind: WindowKind, n: usize, samples: usize, seed: u64, defer: usize) -> f64 {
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
        if defer > 0 && rng.random_bool(0.001) {
            let missing = rng.random_range(1..3 * n as u64);
            for _ in 0..missing {
                phase += omega;
            }
            end += missing;
        }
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
        if defer > 0 && k % defer != 0 {
            sut.push_deferred(row);
        } else {
            sut.push(row);
        }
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

/// The recursive solution within rounding (1e-9 relative) of the batch's.
fn within_rounding(worst: f64) {
    assert!(worst < 1e-9, "relative deviation {worst:e}");
}

#[test]
fn rectangular_window_matches_batch_over_a_long_run() {
    within_rounding(run::<4>(WindowKind::Rectangular, 200, 2_000_000, 1, 0));
    within_rounding(run::<3>(WindowKind::Rectangular, 97, 500_000, 2, 0));
}

/// Deferred rows: every 8th pushed at once (the estimator's), and a window
/// shorter than the rows that may wait (`LAZY_ROWS`), whose deferred rows
/// leave it again before they reach the sums.
#[test]
fn deferred_rows_match_batch_over_a_long_run() {
    within_rounding(run::<4>(WindowKind::Rectangular, 200, 1_000_000, 4, 8));
    within_rounding(run::<4>(WindowKind::Rectangular, 5, 200_000, 5, 40));
    within_rounding(run::<3>(WindowKind::Rectangular, 97, 300_000, 6, 3));
    within_rounding(run::<4>(WindowKind::Exponential, 50, 200_000, 7, 8));
}

#[test]
fn exponential_forgetting_matches_weighted_batch() {
    within_rounding(run::<4>(WindowKind::Exponential, 50, 400_000, 3, 0));
}

/// A rectangular window with rows still deferred, copied as an exponential
/// one (the warm-up's hand-over to the live fit): the copy holds the
/// rectangular window's sums, its deferred rows in and the rows that left
/// out, not the deferred state read under the other kind.
#[test]
fn a_copy_with_deferred_rows_keeps_the_window_it_copied() {
    let n = 50;
    let mut rng = Pcg64::seed_from_u64(8);
    let mut rect = SlidingFit::<4>::new(WindowKind::Rectangular, n);
    let mut hist = Vec::new();
    for k in 0..(3 * n + 7) as u64 {
        let p = 0.9 * k as f64;
        let h = [p.cos(), p.sin(), 1.0, 0.0];
        let z = [
            (80.0 * h[0] + 30.0 * h[1] + 0.4 + rng.random_range(-0.5..0.5)).round(),
            (70.0 * h[0] - 20.0 * h[1] + rng.random_range(-0.5..0.5)).round(),
        ];
        let row = Row { h, end: k + 1, z };
        // every 8th at once; the last 7 wait
        if k % 8 == 0 {
            rect.push(row);
        } else {
            rect.push_deferred(row);
        }
        hist.push(row);
    }
    let end = hist.last().map_or(0, |r| r.end);
    let rows: Vec<_> = hist[hist.len() - n..]
        .iter()
        .map(|r| {
            let mut h = r.h;
            h[3] += h[2] * (r.end as f64 - end as f64) / n as f64;
            (h, r.z, end - r.end)
        })
        .collect();
    let oracle = batch_solve::<4>(&rows, &vec![1.0; n]).expect("oracle solvable");
    let mut copy = SlidingFit::<4>::new(WindowKind::Exponential, n);
    copy.copy_from(&rect, WindowKind::Exponential);
    let got = copy.solve().expect("window solvable");
    let mut worst = 0.0f64;
    for c in 0..CHANNELS {
        let scale = oracle[c].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for j in 0..4 {
            worst = worst.max((got.x[c][j] - oracle[c][j]).abs() / scale);
        }
    }
    within_rounding(worst);
}
