//! `rlgd strip` end-to-end throughput on a 2000 s, 2 kHz recording (the
//! paper preset): CSV in and out, and candump in. Prints the median of the
//! runs in samples/s. Target (issue 2): >= 1 M samples/s. CSV in and out is
//! also run with `--method trapping` (the I/O floor) in alternation with the
//! estimator, and the ratio of the median wall times printed (issue 12:
//! <= 1.2x), with the median of each round's ratio beside it.
//!
//! `cargo bench --bench strip` (writes ~0.5 GB to a temp folder, removed after).

#[path = "common/median.rs"]
mod median;

use std::time::Instant;

use median::median;

use rlg_config::Config;
use rlgd::cli::sim::{Scenario, SimOptions};
use rlgd::cli::strip::{Method, StripOptions};

/// Alternating estimator / trapping runs of CSV in, CSV out (the VM's
/// speed moves by tens of % between runs a few seconds apart).
const RATIO_ROUNDS: usize = 9;

/// User + system CPU time of this process so far (all its threads), s.
fn cpu_s() -> f64 {
    use nix::sys::resource::{getrusage, UsageWho};
    let ru = getrusage(UsageWho::RUSAGE_SELF).expect("getrusage(RUSAGE_SELF)");
    let tv = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
    tv(ru.user_time()) + tv(ru.system_time())
}

/// `rlgd strip` throughput on the paper preset (benches/README.md).
#[derive(clap::Parser)]
#[command(name = "strip", override_usage = "cargo bench --bench strip")]
struct Opts {
    /// Given by `cargo bench` (the bench runs either way).
    #[arg(long, hide = true)]
    bench: bool,
    /// `cargo test --benches` probes with it: exit at once.
    #[arg(long, hide = true)]
    list: bool,
}

fn main() -> anyhow::Result<()> {
    if <Opts as clap::Parser>::parse().list {
        return Ok(()); // `cargo test --benches` probes with --list
    }
    let dir = tempfile::tempdir()?;
    let t = Instant::now();
    let files = rlgd::cli::sim::run(&SimOptions {
        scenario: Scenario::Paper,
        seed: 7,
        duration_s: None,
        out: dir.path().to_path_buf(),
        candump: true,
        progress: false,
    })?;
    eprintln!(
        "simulated {} samples in {:.1} s",
        files.samples,
        t.elapsed().as_secs_f64()
    );
    let cfg = Config::load(&files.config)?;
    // (samples/s, wall s, process CPU s)
    let strip = |input: &std::path::Path, method: Method| -> anyhow::Result<(f64, f64, f64)> {
        let c = cpu_s();
        let t = Instant::now();
        let s = rlgd::cli::strip::run(
            &cfg,
            &StripOptions {
                input: input.to_path_buf(),
                output: dir.path().join("stripped.csv"),
                format: None,
                method,
                diagnostics: false,
                lenient: false,
                progress: false,
            },
        )?;
        Ok((
            s.rows as f64 / s.seconds,
            t.elapsed().as_secs_f64(),
            cpu_s() - c,
        ))
    };
    let list = |v: &[f64], scale: f64| {
        v.iter()
            .map(|r| format!("{:.2}", r / scale))
            .collect::<Vec<_>>()
            .join(", ")
    };

    // CSV in, CSV out: the estimator and trapping (the I/O floor: the same
    // parse and write, a near-free strip) in alternation, so that both see
    // the same machine; the ratio of the median wall times (issue 12: <= 1.2x)
    let (mut est_wall, mut trap_wall, mut rates) = (Vec::new(), Vec::new(), Vec::new());
    let (mut est_cpu, mut trap_cpu) = (Vec::new(), Vec::new());
    for r in 0..RATIO_ROUNDS {
        let order = if r % 2 == 0 {
            [Method::Estimator, Method::Trapping]
        } else {
            [Method::Trapping, Method::Estimator]
        };
        for m in order {
            let (rate, wall, cpu) = strip(&files.raw_csv, m)?;
            if m == Method::Estimator {
                rates.push(rate);
                est_wall.push(wall);
                est_cpu.push(cpu);
            } else {
                trap_wall.push(wall);
                trap_cpu.push(cpu);
            }
        }
    }
    println!(
        "strip      csv -> csv: median {:.2} M samples/s (runs: {})",
        median(rates.clone(), 1.0) / 1e6,
        list(&rates, 1e6)
    );
    // times in s, recorded in units of 1 us
    let (me, mt) = (
        median(est_wall.clone(), 1e-6),
        median(trap_wall.clone(), 1e-6),
    );
    println!(
        "strip csv -> csv wall time, median of {RATIO_ROUNDS} alternating runs: estimator \
         {me:.2} s (runs: {}), --method trapping {mt:.2} s (runs: {}): estimator / trapping \
         = {:.2}x (target <= 1.2x)",
        list(&est_wall, 1.0),
        list(&trap_wall, 1.0),
        me / mt
    );
    // each round's pair ran seconds apart: their ratio drifts less with the
    // machine's speed than the medians do
    let ratios: Vec<f64> = est_wall
        .iter()
        .zip(&trap_wall)
        .map(|(e, t)| e / t)
        .collect();
    println!(
        "strip csv -> csv wall time, each round's estimator / trapping: median {:.2}x (rounds: {})",
        median(ratios.clone(), 1e-4),
        list(&ratios, 1.0)
    );
    let (ce, ct) = (
        median(est_cpu.clone(), 1e-6),
        median(trap_cpu.clone(), 1e-6),
    );
    println!(
        "strip csv -> csv CPU time (all threads), median of {RATIO_ROUNDS} alternating runs: \
         estimator {ce:.2} s (runs: {}), --method trapping {ct:.2} s (runs: {}): estimator \
         / trapping = {:.2}x",
        list(&est_cpu, 1.0),
        list(&trap_cpu, 1.0),
        ce / ct
    );

    let candump = files.candump.clone().expect("candump written");
    let mut rates = Vec::new();
    for _ in 0..3 {
        rates.push(strip(&candump, Method::Estimator)?.0);
    }
    println!(
        "strip  candump -> csv: median {:.2} M samples/s (runs: {})",
        median(rates.clone(), 1.0) / 1e6,
        list(&rates, 1e6)
    );
    Ok(())
}
