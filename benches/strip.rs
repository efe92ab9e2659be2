//! `rlgd strip` end-to-end throughput on a 2000 s, 2 kHz recording (the
//! paper preset): CSV in and out, and candump in. Prints the median of three
//! runs in samples/s. Target (issue 2): >= 1 M samples/s.
//!
//! `cargo bench --bench strip` (writes ~0.5 GB to a temp folder, removed after).

use std::time::Instant;

use rlgd::config::Config;
use rlgd::sim::{Scenario, SimOptions};
use rlgd::strip::{Method, StripOptions};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(()); // `cargo test --benches` probes with --list
    }
    let dir = tempfile::tempdir()?;
    let t = Instant::now();
    let files = rlgd::sim::run(&SimOptions {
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
    for (name, input) in [
        ("csv", files.raw_csv.clone()),
        ("candump", files.candump.clone().expect("candump written")),
    ] {
        let mut rates = Vec::new();
        for _ in 0..3 {
            let s = rlgd::strip::run(
                &cfg,
                &StripOptions {
                    input: input.clone(),
                    output: dir.path().join("stripped.csv"),
                    format: None,
                    method: Method::Estimator,
                    diagnostics: false,
                    lenient: false,
                    progress: false,
                },
            )?;
            rates.push(s.rows as f64 / s.seconds);
        }
        println!(
            "strip {name:>8} -> csv: median {:.2} M samples/s (runs: {})",
            median(rates.clone()) / 1e6,
            rates
                .iter()
                .map(|r| format!("{:.2}", r / 1e6))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}
