//! `rlgd run`: the supervisor. Cleans up stale iceoryx2 resources of dead
//! nodes, starts the stages as child processes (fusion, the three estimator
//! workers, then the driver), restarts a crashed one with backoff, stops them
//! in order (driver, workers, fusion) on SIGINT/SIGTERM or when the source
//! ends, prints one status line per second and publishes the stages' pid,
//! CPU, memory and restarts on `rlg/stages` (1 Hz).

use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use rlg_ipc::{
    AxisMsg, Inbox, IpcContext, Outbox, RawMsg, ServiceWatch, StageHealth, StagesMsg, Subscription,
    AXIS, RATE, RAW, STAGES, STAGE_NAMES,
};

use super::monotonic_ns;
use crate::config::Config;

/// Delay before the first restart of a crashed stage, ms (doubling per
/// crash up to 5 s): short, because a dead driver's gap is stripped as one
/// long sample and a dead worker is stood in for until its successor runs.
const FIRST_BACKOFF_MS: u64 = 20;

/// One stage as a child process.
struct Stage {
    name: &'static str,
    args: Vec<String>,
    /// Appended at the next start (where a restarted stage resumes).
    resume: Vec<String>,
    child: Option<Child>,
    restarts: u32,
    cpu: CpuMeter,
    backoff: Duration,
    next_start: Option<Instant>,
    finished: bool,
}

impl Stage {
    fn new(name: &'static str, args: Vec<String>) -> Self {
        Self {
            name,
            args,
            resume: Vec::new(),
            child: None,
            restarts: 0,
            cpu: CpuMeter::new(),
            backoff: Duration::from_millis(FIRST_BACKOFF_MS),
            next_start: None,
            finished: false,
        }
    }

    fn start(&mut self) -> Result<()> {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe().context("own executable")?;
        let mut cmd = Command::new(exe);
        cmd.args(&self.args).args(std::mem::take(&mut self.resume));
        // SAFETY: prctl is async-signal-safe; it only sets this child's
        // parent-death signal: a stage whose supervisor died (kill -9) gets
        // SIGTERM and shuts down instead of running on as an orphan
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = super::notify::scrub_child_env(&mut cmd)
            .spawn()
            .with_context(|| format!("starting {}", self.name))?;
        tracing::info!(stage = self.name, pid = child.id(), "started");
        self.child = Some(child);
        self.cpu = CpuMeter::new();
        Ok(())
    }

    /// The stage's line of `rlg/stages`.
    fn health(&mut self) -> StageHealth {
        let pid = self.child.as_ref().map(|c| c.id()).unwrap_or(0);
        let usage = (pid != 0).then(|| proc_usage(pid)).flatten();
        StageHealth {
            cpu_pct: usage.map(|(c, _)| self.cpu.percent(c)).unwrap_or(0.0),
            rss_kib: usage.map(|(_, r)| r).unwrap_or(0),
            restarts: self.restarts,
            pid,
            up: u8::from(usage.is_some()),
            pad: [0; 7],
        }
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

/// CPU time (user + system) of a process, s, and its resident set, KiB,
/// from `/proc/<pid>/stat` and `/proc/<pid>/statm` (`None` once it is gone).
fn proc_usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid ... utime(14) stime(15), counted after the comm
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    // SAFETY: as above.
    let page_kib = (unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(4096) / 1024) as u64;
    let statm = std::fs::read_to_string(format!("/proc/{pid}/statm")).ok()?;
    let rss_pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some((ticks / hz, rss_pages * page_kib))
}

/// CPU % of one core between two readings of [`proc_usage`].
struct CpuMeter {
    last: Option<(f64, Instant)>,
}

impl CpuMeter {
    fn new() -> Self {
        Self { last: None }
    }

    /// Percent since the last call with the same process (`0` at the first).
    fn percent(&mut self, cpu_s: f64) -> f64 {
        let now = Instant::now();
        let pct = match self.last {
            Some((c, t)) if now > t => 100.0 * (cpu_s - c) / (now - t).as_secs_f64(),
            _ => 0.0,
        };
        self.last = Some((cpu_s, now));
        pct.max(0.0)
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
fn live_stage_nodes(ipc: &IpcContext) -> usize {
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(ipc.config(), |s| {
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
pub fn run(ipc: &IpcContext, cfg: &Config, o: &RunOptions) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let node = ipc.node("rlgd-supervisor")?;
    let cleaned = node.try_cleanup_dead_nodes();
    if cleaned.cleanups + cleaned.failed_cleanups > 0 {
        tracing::warn!(
            cleanups = cleaned.cleanups,
            failed = cleaned.failed_cleanups,
            "removed stale iceoryx2 resources of dead nodes"
        );
    }
    let live = live_stage_nodes(ipc);
    if live > 1 {
        bail!("another rlgd pipeline is running ({live} live rlgd nodes); stop it first or set RLGD_IOX2_PREFIX");
    }
    // the status view (created before the stages so that nothing is missed)
    let rate = Inbox::open(&node, &RATE, 256)?;
    let axes = [
        Inbox::open(&node, &AXIS[0], 16)?,
        Inbox::open(&node, &AXIS[1], 16)?,
        Inbox::open(&node, &AXIS[2], 16)?,
    ];
    let stages_out = Outbox::open(&node, &STAGES)?;
    let mut own_cpu = CpuMeter::new();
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
    // the consumers first, and the driver only once all four of them
    // (fusion, three workers) subscribe to rlg/raw: a sample published
    // before a worker listens would be stood in for with nominal parameters
    let raw_watch = ServiceWatch::open(&node, &RAW)?;
    for s in stages.iter_mut() {
        if s.name == "driver" {
            let t = Instant::now();
            while raw_watch.subscribers() < 4 && !stop.load(Ordering::Relaxed) {
                if t.elapsed() > Duration::from_secs(10) {
                    tracing::warn!(
                        subscribers = raw_watch.subscribers(),
                        "not every stage subscribed to rlg/raw within 10 s; starting the driver anyway"
                    );
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            tracing::info!(
                wait_ms = t.elapsed().as_millis() as u64,
                "stages subscribed"
            );
        }
        s.start()?;
    }
    // the newest raw sample: where a restarted driver resumes
    let raw_view = Subscription::open(&node, &RAW, 16)?;
    let mut last_raw: Option<RawMsg> = None;
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    let mut last_axis = [AxisMsg::default(); 3];
    // pulse weights and rate for the status line's deg/h, as rlgmon has them
    let nominal = crate::monitor::nominal(cfg);
    let (mut count, mut last_seq, mut valid) = (0u64, 0u64, 0u16);
    let mut lat_us: Vec<f64> = Vec::with_capacity(8192);
    let mut next_status = Instant::now() + Duration::from_secs(1);
    let mut driver_done: Option<Instant> = None;
    let mut input_failed = false;
    let mut last_msg = Instant::now();
    let t0 = Instant::now();
    let mut systemd = super::notify::Notifier::from_env();
    while !stop.load(Ordering::Relaxed) {
        // 10 ms: a crashed stage is noticed (and restarted) within a few periods
        rate.wait(Duration::from_millis(10))?;
        while let Some(m) = rate.receive()? {
            if m.flags & rlg_ipc::rate_flags::REPEAT != 0 {
                // a restarted fusion's republished samples: seen before
                continue;
            }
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
        while let Some(m) = raw_view.receive()? {
            last_raw = Some(m);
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
                } else if s.name == "driver"
                    && st.code() == Some(i32::from(super::driver::EXIT_INPUT))
                {
                    // the recording cannot be read on: a restart would
                    // replay it from the start and fail the same way
                    s.finished = true;
                    input_failed = true;
                    driver_done.get_or_insert_with(Instant::now);
                    tracing::error!("driver: the recording cannot be read on; stopping");
                } else {
                    tracing::error!(stage = s.name, status = %st, seq = last_seq, "exited; restarting in {:?}", s.backoff);
                    s.next_start = Some(Instant::now() + s.backoff);
                    s.backoff = (s.backoff * 2).min(Duration::from_secs(5));
                }
                // where its successor resumes: what the dead stage published last
                match s.name {
                    "fusion" => {
                        while let Some(m) = rate.receive()? {
                            if m.flags & rlg_ipc::rate_flags::REPEAT == 0 {
                                count += 1;
                                last_seq = m.seq;
                            }
                        }
                        if count > 0 {
                            s.resume = vec!["--resume-after".into(), last_seq.to_string()];
                        }
                    }
                    "driver" if !s.finished => {
                        while let Some(m) = raw_view.receive()? {
                            last_raw = Some(m);
                        }
                        if let Some(r) = last_raw {
                            let t0 = r.t_ns.saturating_sub((r.seq + 1) * period_ns);
                            s.resume = vec![
                                "--resume-after".into(),
                                r.seq.to_string(),
                                "--resume-t0-ns".into(),
                                t0.to_string(),
                            ];
                        }
                    }
                    _ => {}
                }
                if !s.resume.is_empty() {
                    let seq = s.resume.get(1).and_then(|v| v.parse::<u64>().ok());
                    tracing::info!(stage = s.name, seq, resume = ?s.resume, "the successor resumes");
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
        systemd.tick(&super::notify::Progress {
            samples: count,
            seq: last_seq,
            valid,
            stages_up: stages.iter().all(|s| s.child.is_some() || s.finished),
            restarts: stages.iter().map(|s| s.restarts).sum(),
        });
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
            let mut msg = StagesMsg {
                t_ns: monotonic_ns(),
                supervisor_cpu_pct: proc_usage(std::process::id())
                    .map(|(c, _)| own_cpu.percent(c))
                    .unwrap_or(0.0),
                ..Default::default()
            };
            for (slot, name) in msg.stages.iter_mut().zip(STAGE_NAMES) {
                if let Some(s) = stages.iter_mut().find(|s| s.name == name) {
                    *slot = s.health();
                }
            }
            stages_out.send(msg)?;
            if !o.quiet {
                lat_us.sort_by(f64::total_cmp);
                let p = |q: f64| {
                    lat_us
                        .get(((lat_us.len() as f64 - 1.0) * q) as usize)
                        .copied()
                        .unwrap_or(f64::NAN)
                };
                let v = crate::config::valid_axes(valid);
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
                    // the V/F bias as the rate error it stands for, as
                    // rlgmon shows it (counts per period mean nothing to
                    // a reader without the pulse weight and the rate)
                    let m = &last_axis[a];
                    line += &format!(
                        " | {n} K {:.5} b {:+.1} deg/h",
                        m.k_gain,
                        rlgmon::model::bias_deg_h(
                            m.bias_counts,
                            m.k_gain,
                            cfg.rate_hz,
                            &nominal.axes[a]
                        )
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
    systemd.stopping();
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
    if input_failed {
        bail!("the driver stopped on its recording's error above, after {count} samples");
    }
    Ok(())
}
