//! `rlgd run`: the supervisor. Cleans up stale iceoryx2 resources of dead
//! nodes, starts the stages as child processes (fusion, the three estimator
//! workers, then the driver), restarts a crashed one with backoff, stops them
//! in order (driver, workers, fusion) on SIGINT/SIGTERM or when the source
//! ends, and prints one status line per second.

use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use rlg_ipc::{AxisMsg, Inbox, Qos, StrippedRate, AXIS_SERVICES, RATE_SERVICE};

use super::monotonic_ns;
use crate::config::Config;

/// One stage as a child process.
struct Stage {
    name: &'static str,
    args: Vec<String>,
    child: Option<Child>,
    restarts: u32,
    backoff: Duration,
    next_start: Option<Instant>,
    finished: bool,
}

impl Stage {
    fn new(name: &'static str, args: Vec<String>) -> Self {
        Self {
            name,
            args,
            child: None,
            restarts: 0,
            backoff: Duration::from_millis(100),
            next_start: None,
            finished: false,
        }
    }

    fn start(&mut self) -> Result<()> {
        let exe = std::env::current_exe().context("own executable")?;
        let child = Command::new(exe)
            .args(&self.args)
            .spawn()
            .with_context(|| format!("starting {}", self.name))?;
        tracing::info!(stage = self.name, pid = child.id(), "started");
        self.child = Some(child);
        Ok(())
    }

    /// Terminates (SIGTERM, then SIGKILL after `grace`) and reaps.
    fn stop(&mut self, grace: Duration) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: kill(2) on our own child's pid.
            unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
            let t = Instant::now();
            while t.elapsed() < grace {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
            tracing::warn!(stage = self.name, "killed after {grace:?}");
        }
    }
}

/// Options of `rlgd run` and of the stages it starts.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Config file passed to every stage (`None`: the embedded default).
    pub config: Option<PathBuf>,
    /// Override of `sampling.rate_hz` for every stage.
    pub rate_hz: Option<f64>,
    /// Driver arguments (source selection), passed through.
    pub driver_args: Vec<String>,
    /// No status lines.
    pub quiet: bool,
}

fn common_args(o: &RunOptions) -> Vec<String> {
    let mut a = Vec::new();
    if let Some(c) = &o.config {
        a.push("--config".into());
        a.push(c.display().to_string());
    }
    if let Some(r) = o.rate_hz {
        a.push("--rate-hz".into());
        a.push(r.to_string());
    }
    a
}

/// Live rlgd stage nodes (another `rlgd run` with this prefix).
fn live_stage_nodes() -> usize {
    let mut n = 0;
    let Ok(cfg) = rlg_ipc::iox2_config() else {
        return 0;
    };
    let _ = Node::<ipc::Service>::list(&cfg, |s| {
        if let NodeState::Alive(v) = s {
            if v.details()
                .as_ref()
                .is_some_and(|d| d.name().as_str().starts_with("rlgd-"))
            {
                n += 1;
            }
        }
        CallbackProgression::Continue
    });
    n
}

/// Runs the pipeline until a signal arrives or the driver's source ends.
pub fn run(cfg: &Config, o: &RunOptions) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let node = rlg_ipc::node("rlgd-supervisor")?;
    let cleaned = node.try_cleanup_dead_nodes();
    if cleaned.cleanups + cleaned.failed_cleanups > 0 {
        tracing::warn!(
            cleanups = cleaned.cleanups,
            failed = cleaned.failed_cleanups,
            "removed stale iceoryx2 resources of dead nodes"
        );
    }
    let live = live_stage_nodes();
    if live > 1 {
        bail!("another rlgd pipeline is running ({live} live rlgd nodes); stop it first or set RLGD_IOX2_PREFIX");
    }
    // the status view (created before the stages so that nothing is missed)
    let rate = Inbox::<StrippedRate>::open(&node, RATE_SERVICE, Qos::RATE, 256)?;
    let axes = [
        Inbox::<AxisMsg>::open(&node, AXIS_SERVICES[0], Qos::INTERNAL, 16)?,
        Inbox::<AxisMsg>::open(&node, AXIS_SERVICES[1], Qos::INTERNAL, 16)?,
        Inbox::<AxisMsg>::open(&node, AXIS_SERVICES[2], Qos::INTERNAL, 16)?,
    ];
    let common = common_args(o);
    let with = |stage: &[&str], extra: &[String]| -> Vec<String> {
        stage
            .iter()
            .map(|s| s.to_string())
            .chain(common.iter().cloned())
            .chain(extra.iter().cloned())
            .collect()
    };
    let mut stages = [
        Stage::new("fusion", with(&["fusion"], &[])),
        Stage::new("estimator-x", with(&["estimator", "--axis", "x"], &[])),
        Stage::new("estimator-y", with(&["estimator", "--axis", "y"], &[])),
        Stage::new("estimator-z", with(&["estimator", "--axis", "z"], &[])),
        Stage::new("driver", with(&["driver"], &o.driver_args)),
    ];
    for s in stages.iter_mut() {
        s.start()?;
        // the consumers first, so that the driver's first samples are seen
        std::thread::sleep(Duration::from_millis(if s.name == "fusion" {
            150
        } else {
            50
        }));
    }
    let mut last_axis = [AxisMsg::default(); 3];
    let (mut count, mut last_seq, mut valid) = (0u64, 0u64, 0u16);
    let mut lat_us: Vec<f64> = Vec::with_capacity(8192);
    let mut next_status = Instant::now() + Duration::from_secs(1);
    let mut driver_done: Option<Instant> = None;
    let mut last_msg = Instant::now();
    let t0 = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        rate.wait(Duration::from_millis(50));
        while let Some(m) = rate.receive()? {
            count += 1;
            last_seq = m.seq;
            valid = m.valid;
            last_msg = Instant::now();
            if lat_us.len() < lat_us.capacity() {
                lat_us.push(monotonic_ns().saturating_sub(m.t_ns) as f64 / 1e3);
            }
        }
        for (a, inbox) in axes.iter().enumerate() {
            while let Some(m) = inbox.receive()? {
                last_axis[a] = m;
            }
        }
        for s in stages.iter_mut() {
            let exited = match s.child.as_mut().map(|c| c.try_wait()) {
                Some(Ok(Some(st))) => Some(st),
                _ => None,
            };
            if let Some(st) = exited {
                s.child = None;
                if s.name == "driver" && st.success() {
                    s.finished = true;
                    driver_done.get_or_insert_with(Instant::now);
                    tracing::info!("driver: source ended");
                } else {
                    tracing::error!(stage = s.name, status = %st, "exited; restarting in {:?}", s.backoff);
                    s.next_start = Some(Instant::now() + s.backoff);
                    s.backoff = (s.backoff * 2).min(Duration::from_secs(5));
                }
            }
            if let Some(t) = s.next_start {
                if Instant::now() >= t {
                    s.next_start = None;
                    s.restarts += 1;
                    s.start()?;
                    let _ = node.try_cleanup_dead_nodes();
                }
            }
        }
        if let Some(t) = driver_done {
            // the source ended: stop once fusion has drained (1 s quiet)
            if last_msg.elapsed() > Duration::from_secs(1)
                && t.elapsed() > Duration::from_millis(200)
            {
                break;
            }
        }
        if Instant::now() >= next_status {
            next_status += Duration::from_secs(1);
            if !o.quiet {
                lat_us.sort_by(f64::total_cmp);
                let p = |q: f64| {
                    lat_us
                        .get(((lat_us.len() as f64 - 1.0) * q) as usize)
                        .copied()
                        .unwrap_or(f64::NAN)
                };
                let v: String = ["x", "y", "z"]
                    .iter()
                    .enumerate()
                    .map(|(a, n)| if valid >> a & 1 == 1 { *n } else { "-" })
                    .collect();
                let mut line = format!(
                    "t {:6.0} s  samples {:>9} (seq {}, {} Hz)  valid {v}  latency p50 {:.0} us max {:.0} us",
                    t0.elapsed().as_secs_f64(),
                    count,
                    last_seq,
                    cfg.rate_hz,
                    p(0.5),
                    p(1.0)
                );
                for (a, n) in ["x", "y", "z"].iter().enumerate() {
                    line += &format!(
                        " | {n} K {:.5} b {:+.4}",
                        last_axis[a].k_gain, last_axis[a].bias_counts
                    );
                }
                let restarts: u32 = stages.iter().map(|s| s.restarts).sum();
                if restarts > 0 {
                    line += &format!(" | restarts {restarts}");
                }
                println!("{line}");
            }
            lat_us.clear();
        }
    }
    // ordered shutdown: the source first, the consumers last
    for name in [
        "driver",
        "estimator-x",
        "estimator-y",
        "estimator-z",
        "fusion",
    ] {
        if let Some(s) = stages.iter_mut().find(|s| s.name == name) {
            s.stop(Duration::from_secs(2));
        }
    }
    let _ = node.try_cleanup_dead_nodes();
    tracing::info!(samples = count, "pipeline stopped");
    Ok(())
}
