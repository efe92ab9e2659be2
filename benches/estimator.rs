//! Per-sample cost of the estimator (see `benches/README.md`).
//!
//! * `estimator_update/{rectangular,exponential}`: `AxisEstimator::update`,
//!   one sample of one axis (both channels, solve, gain/phase/frequency,
//!   reconstruction), in steady state: the estimator is first fed
//!   [`WARM_S`] s of simulated data (it must be `Converged` by then), then the
//!   measured loop runs over a pre-generated buffer of the following
//!   [`BUF_S`] s, restarting from a clone of the converged estimator at the
//!   buffer start whenever the buffer is exhausted (clone outside the timed
//!   region), so inputs are always continuous and the simulator is never
//!   timed.
//! * `sliding_fit4_push_solve/{rectangular,exponential}`:
//!   `SlidingFit::<4>::push` + `solve` alone, same data and window length.
//! * `batch_per_sample/rectangular`: the same window re-solved in batch
//!   every sample: `push` + `rows_now` + `batch_solve` (nalgebra QR; allocates).
//! * `ratio` (printed last, not criterion): the whole update against the bare
//!   fit (rectangular), timed in alternation over the same buffer
//!   ([`RATIO_ROUNDS`] rounds of [`BUF_S`] s each), medians and their ratio
//!   (issue 12: <= 1.5x), in this thread's CPU time (what the code costs,
//!   whatever else the machine runs) and in wall time. `cargo bench --bench estimator -- ratio` runs only
//!   this (the filter matches no criterion bench).

#[path = "common/median.rs"]
mod median;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion, Throughput};
use gyro_sim::{Scenario, Simulator};
use rlg_estimator::lse::{batch_solve, Row, SlidingFit};
use rlg_estimator::osc::Osc;
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings, State};
use rlg_estimator::{Reason, WindowKind};

use median::median;

/// Axis of the paper gyro used (x: 412 Hz nominal, 2 kHz rate).
const AXIS: usize = 0;
/// Simulated time fed before measuring (convergence), s.
const WARM_S: f64 = 5.0;
/// Length of the measured buffer, s.
const BUF_S: f64 = 5.0;
const SEED: u64 = 7;

struct Data {
    /// Nominal settings of the simulated axis (defaults otherwise).
    settings: EstimatorSettings,
    /// All inputs: `warm` first, then the measured buffer.
    inputs: Vec<AxisInput>,
    /// Number of warm-up inputs.
    warm: usize,
}

fn data() -> Data {
    let mut sim = Scenario::Paper.config(SEED);
    sim.duration_s = WARM_S + BUF_S;
    let a = &sim.axes[AXIS];
    let settings = EstimatorSettings::with_defaults(
        sim.rate_hz,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    );
    let warm = (WARM_S * sim.rate_hz).round() as usize;
    let inputs = Simulator::new(&sim)
        .expect("valid simulator config")
        .map(|(s, _)| AxisInput::from_sample(&s, rlg_types::Axis::ALL[AXIS]))
        .collect();
    Data {
        settings,
        inputs,
        warm,
    }
}

fn config(d: &Data, kind: WindowKind) -> EstimatorConfig {
    let mut s = d.settings.clone();
    s.window = kind;
    EstimatorConfig::new(s).expect("valid settings")
}

fn kind_name(kind: WindowKind) -> &'static str {
    match kind {
        WindowKind::Rectangular => "rectangular",
        WindowKind::Exponential => "exponential",
    }
}

/// Times `per` over `iters` items of `buf`, restarting from a clone of
/// `start` (untimed) each time the buffer is exhausted.
fn run_cycled<S: Clone, T: Copy>(
    iters: u64,
    start: &S,
    buf: &[T],
    per: impl FnMut(&mut S, T),
) -> Duration {
    run_cycled_on(Clock::Wall, iters, start, buf, per)
}

/// What a measurement reads.
#[derive(Clone, Copy)]
enum Clock {
    /// `Instant` (criterion's benches, as before).
    Wall,
    /// This thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): the time the
    /// thread ran, without the time other processes had its core, which on
    /// this shared 2-vCPU VM is most of a long enough wall-time interval.
    ThreadCpu,
}

impl Clock {
    fn now(self, wall0: Instant) -> Duration {
        match self {
            Clock::Wall => wall0.elapsed(),
            Clock::ThreadCpu => {
                use nix::time::{clock_gettime, ClockId};
                let ts = clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID)
                    .expect("clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
                Duration::from(ts)
            }
        }
    }
}

fn run_cycled_on<S: Clone, T: Copy>(
    clock: Clock,
    iters: u64,
    start: &S,
    buf: &[T],
    mut per: impl FnMut(&mut S, T),
) -> Duration {
    let wall0 = Instant::now();
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let mut st = start.clone();
        let k = (left.min(buf.len() as u64)) as usize;
        let t0 = clock.now(wall0);
        for &x in &buf[..k] {
            per(&mut st, black_box(x));
        }
        total += clock.now(wall0) - t0;
        black_box(&st);
        left -= k as u64;
    }
    total
}

fn bench_update(c: &mut Criterion, d: &Data) {
    let mut g = c.benchmark_group("estimator_update");
    g.throughput(Throughput::Elements(1));
    let buf = &d.inputs[d.warm..];
    for kind in [WindowKind::Rectangular, WindowKind::Exponential] {
        let mut est = AxisEstimator::new(config(d, kind));
        for &i in &d.inputs[..d.warm] {
            est.update(i);
        }
        assert_eq!(
            est.state(),
            State::Converged,
            "{kind:?}: not converged after {WARM_S} s"
        );
        // steady state over the whole buffer: report anything but Converged/Ok
        let mut probe = est.clone();
        let unhealthy = buf
            .iter()
            .map(|&i| probe.update(i))
            .filter(|o| o.state != State::Converged || o.reason != Reason::Ok)
            .count();
        eprintln!(
            "estimator_update/{}: n_window {}, {} of {} buffered samples not Converged/Ok",
            kind_name(kind),
            est.config().n_window,
            unhealthy,
            buf.len()
        );
        g.bench_function(kind_name(kind), |b| {
            b.iter_custom(|iters| {
                run_cycled(iters, &est, buf, |e, i| {
                    black_box(e.update(i));
                })
            })
        });
    }
    g.finish();
}

/// Rows `[cos, sin, 1, 0]` (one period each) of the inputs at the nominal
/// dither frequency, as the estimator builds them.
fn rows(d: &Data, cfg: &EstimatorConfig) -> Vec<Row<4>> {
    let mut osc = Osc::new(cfg.omega0);
    d.inputs
        .iter()
        .map(|i| {
            osc.step();
            Row {
                h: [osc.re, osc.im, 1.0, 0.0],
                end: i.seq + 1,
                z: [i.vf as f64, i.rlg as f64],
            }
        })
        .collect()
}

/// A fit of the estimator's window length filled with the warm-up rows.
fn filled_fit(d: &Data, cfg: &EstimatorConfig, kind: WindowKind, rows: &[Row<4>]) -> SlidingFit<4> {
    let mut fit = SlidingFit::<4>::new(kind, cfg.n_window);
    for &r in &rows[..d.warm] {
        fit.push(r);
    }
    assert!(fit.is_full());
    fit.solve().expect("solvable window");
    fit
}

fn bench_sliding_fit(c: &mut Criterion, d: &Data) {
    let mut g = c.benchmark_group("sliding_fit4_push_solve");
    g.throughput(Throughput::Elements(1));
    for kind in [WindowKind::Rectangular, WindowKind::Exponential] {
        let cfg = config(d, kind);
        let rows = rows(d, &cfg);
        let fit = filled_fit(d, &cfg, kind, &rows);
        let buf = &rows[d.warm..];
        g.bench_function(kind_name(kind), |b| {
            b.iter_custom(|iters| {
                run_cycled(iters, &fit, buf, |f, r| {
                    f.push(r);
                    let _ = black_box(f.solve());
                })
            })
        });
    }
    g.finish();
}

fn bench_batch(c: &mut Criterion, d: &Data) {
    let mut g = c.benchmark_group("batch_per_sample");
    g.throughput(Throughput::Elements(1));
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(3));
    let kind = WindowKind::Rectangular;
    let cfg = config(d, kind);
    let rows = rows(d, &cfg);
    let mut fit = filled_fit(d, &cfg, kind, &rows);
    let ones = vec![1.0; cfg.n_window];
    // the oracle agrees with the recursive solve on this window
    let xb = batch_solve(&fit.rows_now(), &ones).expect("batch solvable");
    let xr = fit.solve().expect("solvable").x;
    for ch in 0..2 {
        for j in 0..4 {
            let tol = 1e-6 * (1.0 + xb[ch][j].abs());
            assert!(
                (xb[ch][j] - xr[ch][j]).abs() < tol,
                "batch {xb:?} vs recursive {xr:?}"
            );
        }
    }
    let buf = &rows[d.warm..];
    g.bench_function(kind_name(kind), |b| {
        b.iter_custom(|iters| {
            run_cycled(iters, &fit, buf, |f, r| {
                f.push(r);
                black_box(batch_solve(&f.rows_now(), &ones));
            })
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let d = data();
    bench_update(c, &d);
    bench_sliding_fit(c, &d);
    bench_batch(c, &d);
}

/// Rounds of the alternating `ratio` measurement.
const RATIO_ROUNDS: usize = 201;

/// The whole update vs the bare fit in one run: each round times both over
/// the same buffer (update, fit; the order alternates round by round), so a
/// change of the machine's speed during the run hits both alike.
fn ratio(quick: bool) {
    let d = data();
    let kind = WindowKind::Rectangular;
    let cfg = config(&d, kind);
    let mut est = AxisEstimator::new(cfg.clone());
    for &i in &d.inputs[..d.warm] {
        est.update(i);
    }
    assert_eq!(est.state(), State::Converged);
    let rows = rows(&d, &cfg);
    let fit = filled_fit(&d, &cfg, kind, &rows);
    let (ibuf, rbuf) = (&d.inputs[d.warm..], &rows[d.warm..]);
    let n = ibuf.len() as u64;
    let per_ns = |t: Duration| t.as_secs_f64() * 1e9 / n as f64;
    let rounds = if quick { 1 } else { RATIO_ROUNDS };
    for (clock, name) in [
        (Clock::ThreadCpu, "thread CPU time"),
        (Clock::Wall, "wall time"),
    ] {
        let time_update = || {
            per_ns(run_cycled_on(clock, n, &est, ibuf, |e, i| {
                black_box(e.update(i));
            }))
        };
        let time_fit = || {
            per_ns(run_cycled_on(clock, n, &fit, rbuf, |f, r| {
                f.push(r);
                let _ = black_box(f.solve());
            }))
        };
        // warm the caches and the branch predictors of both
        time_update();
        time_fit();
        let (mut tu, mut tf) = (Vec::new(), Vec::new());
        for r in 0..rounds {
            if r % 2 == 0 {
                tu.push(time_update());
                tf.push(time_fit());
            } else {
                tf.push(time_fit());
                tu.push(time_update());
            }
        }
        // times in ns, recorded in units of 1e-3 ns
        let (mu, mf) = (median(tu, 1e-3), median(tf, 1e-3));
        println!(
            "ratio ({name}): estimator_update/rectangular median {mu:.1} ns, \
             sliding_fit4_push_solve/rectangular median {mf:.1} ns per sample \
             ({rounds} alternating rounds of {n} samples): update / fit = {:.2}x \
             (target <= 1.5x)",
            mu / mf
        );
    }
}

criterion_group!(estimator, benches);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    estimator();
    Criterion::default().configure_from_args().final_summary();
    if !args.iter().any(|a| a == "--list") {
        ratio(args.iter().any(|a| a == "--test"));
    }
}
