//! Runs a preset and prints a summary: `cargo run --release -p gyro-sim
//! --example run_scenario -- [SCENARIO] [SEED] [DURATION_S]`.

use std::time::Instant;

use gyro_sim::{Scenario, Simulator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scenario = Scenario::from_name(&args.next().unwrap_or_else(|| "paper".into()))?;
    let seed: u64 = args.next().map_or(Ok(1), |s| s.parse())?;
    let mut cfg = scenario.config(seed);
    if let Some(d) = args.next() {
        cfg.duration_s = d.parse()?;
    }
    let start = Instant::now();
    let sim = Simulator::new(&cfg)?;
    let n = sim.len();
    let (mut rlg, mut vf) = ([0i64; 3], [0i64; 3]);
    let mut last = None;
    for (s, t) in sim {
        for i in 0..3 {
            rlg[i] += i64::from(s.rlg[i]);
            vf[i] += i64::from(s.vf[i]);
        }
        last = Some(t);
    }
    let elapsed = start.elapsed();
    let t = last.ok_or("empty run")?;
    println!(
        "{scenario} seed {seed}: {n} samples x 3 axes in {:.3} s",
        elapsed.as_secs_f64()
    );
    println!("sum rlg {rlg:?}  sum vf {vf:?}");
    println!(
        "final truth: case {:?} rad, f {:?} Hz, K {:?}",
        t.case_angle_rad, t.dither_hz, t.k
    );
    Ok(())
}
