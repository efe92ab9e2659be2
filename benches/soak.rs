//! Soak: `rlgd run` on its simulated gyro for a long time, watched from
//! outside as a navigation process would watch it (issue 6).
//!
//! ```sh
//! benches/soak.sh 60                 # 1 hour at 2 kHz, a row a minute
//! benches/soak.sh 10 20000 30        # 10 minutes at 20 kHz, a row every 30 s
//! # the same without the script:
//! CARGO_TARGET_DIR=/work/target-bench cargo bench --bench soak -- --minutes 60 [--rate-hz 2000] [--every 60]
//! ```
//!
//! Every `--every` seconds one row: messages received, drops (`seq` gaps on
//! `rlg/rate`), latency (latch `t_ns` to receipt here) p50 / p99 / max over
//! the interval, resident memory of every stage (from the supervisor's
//! `rlg/stages`) and of the supervisor (`/proc`), stand-ins so far (from
//! `rlg/health`) and the integrated-angle error against the simulator's
//! truth so far (max |error| over the three axes after a 5 s warm-up, in
//! RLG pulses; the truth is regenerated here with `gyro_sim` exactly as the
//! driver simulates: `Scenario::Demo`, seed 1). At the end: totals, RSS of
//! every process at the start (the first `rlg/stages` after 10 s, warm) and
//! at the end, and a verdict (no drop, no stage growing by more than
//! `--rss-growth-pct`, default 5 %). Exit status 1 on a failed verdict.
//!
//! Without `--bench` (as `cargo test --benches` runs it) the binary exits at once.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gyro_sim::{Scenario, Simulator};
use hdrhistogram::Histogram;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use rlg_ipc::{HealthMsg, Inbox, StagesMsg, StrippedRate, HEALTH, RATE, STAGES, STAGE_NAMES};

/// Embedded default config's RLG pulse weights, rad.
const PULSE_RAD: [f64; 3] = [
    1.5 * std::f64::consts::PI / 648_000.0,
    1.5 * std::f64::consts::PI / 648_000.0,
    1.2 * std::f64::consts::PI / 648_000.0,
];
/// Angle errors count from here on (the estimator's warm-up), s.
const WARMUP_S: f64 = 5.0;
/// The start RSS is taken this long into the run (allocations done), s.
const WARM_RSS_S: f64 = 10.0;

/// A finite number > 0 (clap value parser).
fn positive(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("`{v}` is not a finite number > 0"))
}

/// Soak of the daemon: `rlgd run` on its simulated gyro, watched from
/// outside (benches/soak.sh, benches/README.md).
#[derive(clap::Parser)]
#[command(
    name = "soak",
    override_usage = "cargo bench --bench soak -- [OPTIONS]"
)]
struct Opts {
    /// Length of the run, minutes.
    #[arg(long, default_value_t = 60.0, value_parser = positive)]
    minutes: f64,
    /// Sample rate of the simulated gyro, Hz.
    #[arg(long, default_value_t = 2000.0, value_parser = positive)]
    rate_hz: f64,
    /// One row every this many seconds.
    #[arg(long = "every", default_value_t = 60.0, value_parser = positive)]
    every_s: f64,
    /// The verdict fails when a stage's RSS grows by more than this, %.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    rss_growth_pct: f64,
    /// Given by `cargo bench`; without it (`cargo test --benches`) nothing runs.
    #[arg(long)]
    bench: bool,
    /// `cargo test --benches` probes with it: exit at once.
    #[arg(long, hide = true)]
    list: bool,
}

/// Resident set of a process, KiB.
fn rss_kib(pid: u32) -> Option<u64> {
    let statm = procfs::process::Process::new(pid as i32)
        .ok()?
        .statm()
        .ok()?;
    Some(statm.resident * procfs::page_size() / 1024)
}

fn mono_ns() -> u64 {
    let ts = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
        .expect("clock_gettime(CLOCK_MONOTONIC)");
    ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64
}

/// Memory of the five stages and the supervisor, KiB.
type Rss = [u64; 6];

fn rss_of(s: &StagesMsg, supervisor: u32) -> Rss {
    let mut r = [0; 6];
    for (k, st) in s.stages.iter().enumerate() {
        r[k] = st.rss_kib;
    }
    r[5] = rss_kib(supervisor).unwrap_or(0);
    r
}

fn mib(kib: u64) -> String {
    format!("{:.1}", kib as f64 / 1024.0)
}

/// One interval's figures.
struct Interval {
    hist: Histogram<u64>,
    received: u64,
    drops: u64,
}

impl Interval {
    fn new() -> Self {
        Self {
            hist: Histogram::new_with_bounds(1, 120_000_000_000, 3).expect("histogram bounds"),
            received: 0,
            drops: 0,
        }
    }
}

/// The integrated angle of `rlg/rate` against the simulator's truth.
struct Truth {
    sim: Simulator,
    next_seq: u64,
    sum: [f64; 3],
    worst: [f64; 3],
}

impl Truth {
    fn new(rate_hz: f64, secs: f64) -> Self {
        // exactly the driver's simulated gyro (src/daemon/stages/driver.rs)
        let mut sc = Scenario::Demo.config(1);
        sc.rate_hz = rate_hz;
        sc.drift_horizon_s = Some(sc.duration_s);
        sc.duration_s = secs;
        Self {
            sim: Simulator::new(&sc).expect("simulated gyro"),
            next_seq: 0,
            sum: [0.0; 3],
            worst: [0.0; 3],
        }
    }

    fn add(&mut self, m: &StrippedRate) {
        // the truth at m.seq (samples lost on the way are skipped, their
        // increments are missing from the sum and show as error)
        let mut t = None;
        while self.next_seq <= m.seq {
            t = self.sim.next().map(|(_, t)| t);
            self.next_seq += 1;
        }
        let Some(t) = t else { return };
        for (a, w) in PULSE_RAD.iter().enumerate() {
            self.sum[a] += m.dtheta_rad[a];
            if t.t_s > WARMUP_S {
                let e = ((self.sum[a] - t.case_angle_rad[a]) / w).abs();
                self.worst[a] = self.worst[a].max(e);
            }
        }
    }

    fn worst(&self) -> f64 {
        self.worst.iter().copied().fold(0.0, f64::max)
    }
}

struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        // our own child; an error means it is gone already
        let _ = kill(Pid::from_raw(self.0.id() as i32), Signal::SIGTERM);
        let _ = self.0.wait();
    }
}

fn main() {
    let o = <Opts as clap::Parser>::parse();
    if o.list {
        return;
    }
    if !o.bench {
        println!("soak: not run (no --bench argument); see `cargo bench --bench soak -- --help`");
        return;
    }
    std::process::exit(soak(&o));
}

fn soak(o: &Opts) -> i32 {
    let secs = o.minutes * 60.0;
    let prefix = format!("rlgds{}_", std::process::id());
    let node = rlg_ipc::IpcContext::with_prefix(&prefix)
        .expect("prefix")
        .node("soak-watcher")
        .expect("node");
    let rate = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let stages = Inbox::open(&node, &STAGES, 64).expect("rlg/stages");
    let health = Inbox::open(&node, &HEALTH, 64).expect("rlg/health");
    let child = Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(["run", "--quiet", "--rate-hz", &o.rate_hz.to_string()])
        .args(["--duration", &secs.to_string()])
        .env("RLGD_IOX2_PREFIX", &prefix)
        .stdout(Stdio::null())
        .spawn()
        .expect("rlgd run");
    let supervisor = child.id();
    let mut g = Guard(child);
    let n_expected = (secs * o.rate_hz).round() as u64;
    println!(
        "soak: rlgd run --rate-hz {} --duration {secs} (simulated gyro, embedded default config), a row every {} s",
        o.rate_hz, o.every_s
    );
    println!(
        "\n| t (s) | messages | drops | p50 (us) | p99 (us) | max (us) | RSS MiB: fusion / est x / est y / est z / driver / supervisor | stand-ins | angle error max (pulses) |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---|---:|---:|");
    let mut truth = Truth::new(o.rate_hz, secs);
    let mut iv = Interval::new();
    let mut total = Interval::new();
    let mut last_seq: Option<u64> = None;
    let mut out_of_order = 0u64;
    let mut first_rx: Option<Instant> = None;
    let mut next_row = o.every_s;
    // the newest rlg/stages with every stage up, read with the supervisor's
    // own RSS at receipt (it is gone once the supervisor exits)
    let mut newest_rss: Option<Rss> = None;
    let mut warm_rss: Option<Rss> = None;
    let mut newest_health: Option<HealthMsg> = None;
    let mut invalid_after_warmup = 0u64;
    let limit = Instant::now() + Duration::from_secs_f64(secs + 120.0);
    let mut finished = false;
    while !finished {
        rate.wait(Duration::from_millis(20)).expect("wait");
        while let Some(m) = rate.receive().expect("receive") {
            let now = mono_ns();
            iv.hist.saturating_record(now.saturating_sub(m.t_ns).max(1));
            iv.received += 1;
            first_rx.get_or_insert_with(Instant::now);
            match last_seq {
                None if m.seq > 0 => iv.drops += m.seq,
                Some(p) if m.seq <= p => out_of_order += 1,
                Some(p) => iv.drops += m.seq - p - 1,
                _ => {}
            }
            last_seq = Some(last_seq.map_or(m.seq, |p| p.max(m.seq)));
            if m.seq as f64 / o.rate_hz > WARMUP_S && m.valid != 0b111 {
                invalid_after_warmup += 1;
            }
            truth.add(&m);
        }
        while let Some(s) = stages.receive().expect("stages") {
            let up = s.stages.iter().all(|st| st.up == 1);
            let t_run = first_rx.map_or(0.0, |t| t.elapsed().as_secs_f64());
            if up && warm_rss.is_none() && t_run >= WARM_RSS_S {
                warm_rss = Some(rss_of(&s, supervisor));
            }
            if up {
                newest_rss = Some(rss_of(&s, supervisor));
            }
        }
        while let Some(h) = health.receive().expect("health") {
            newest_health = Some(h);
        }
        let exited = matches!(g.0.try_wait(), Ok(Some(_)));
        finished = exited || Instant::now() > limit;
        let t_run = first_rx.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if t_run >= next_row || (finished && iv.received > 0) {
            next_row += o.every_s;
            let q = |f: f64| iv.hist.value_at_quantile(f) as f64 / 1e3;
            let rss = newest_rss
                .map(|r| r.map(mib).join(" / "))
                .unwrap_or_else(|| "-".into());
            println!(
                "| {t_run:.0} | {} | {} | {:.0} | {:.0} | {:.0} | {rss} | {} | {:.2} |",
                iv.received,
                iv.drops,
                q(0.5),
                q(0.99),
                iv.hist.max() as f64 / 1e3,
                newest_health.as_ref().map_or(0, |h| h.stand_ins),
                truth.worst(),
            );
            total.hist.add(&iv.hist).expect("histogram add");
            total.received += iv.received;
            total.drops += iv.drops;
            iv = Interval::new();
        }
    }
    let status = g.0.wait().ok();
    // samples at the end that never arrived are drops too
    let tail = n_expected.saturating_sub(last_seq.map_or(0, |s| s + 1));
    let drops = total.drops + tail;
    let q = |f: f64| total.hist.value_at_quantile(f) as f64 / 1e3;
    println!(
        "\ntotal: {} of {n_expected} messages, drops {drops} (gaps {}, missing at the end {tail}), out of order {out_of_order}; \
         latency p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; rlgd run exit {}",
        total.received,
        total.drops,
        q(0.5),
        q(0.99),
        q(0.999),
        total.hist.max() as f64 / 1e3,
        status.map_or("?".into(), |s| s.to_string())
    );
    println!(
        "integrated angle vs truth after {WARMUP_S} s, max |error| per axis: {:.2} / {:.2} / {:.2} pulses; \
         messages after the warm-up with an axis not valid: {invalid_after_warmup}",
        truth.worst[0], truth.worst[1], truth.worst[2]
    );
    if let Some(h) = &newest_health {
        println!(
            "rlg/health at the end: published {}, stand-ins {}, axis (re)starts {}, fusion dropped {}, gap samples {}, source {}",
            h.published, h.stand_ins, h.restarts, h.fusion_dropped, h.gap_samples, h.source.stats
        );
    }
    let names: Vec<&str> = STAGE_NAMES.iter().copied().chain(["supervisor"]).collect();
    let mut growth_ok = true;
    match (warm_rss, newest_rss) {
        (Some(start), Some(end)) => {
            println!("\n| process | RSS at {WARM_RSS_S} s (MiB) | RSS at the end (MiB) | growth |");
            println!("|---|---:|---:|---:|");
            for k in 0..6 {
                if end[k] == 0 || start[k] == 0 {
                    println!("| {} | {} | - | - |", names[k], mib(start[k]));
                    continue;
                }
                let pct = 100.0 * (end[k] as f64 - start[k] as f64) / start[k].max(1) as f64;
                growth_ok &= pct <= o.rss_growth_pct;
                println!(
                    "| {} | {} | {} | {pct:+.1} % |",
                    names[k],
                    mib(start[k]),
                    mib(end[k])
                );
            }
        }
        _ => {
            growth_ok = false;
            println!("no rlg/stages readings: cannot judge memory");
        }
    }
    let ok = drops == 0 && growth_ok;
    println!(
        "\nverdict: {} (drops {drops} == 0: {}; every RSS growth <= {} %: {})",
        if ok { "PASS" } else { "FAIL" },
        drops == 0,
        o.rss_growth_pct,
        growth_ok
    );
    i32::from(!ok)
}
