//! `rlgd run`: the supervisor. Cleans up stale iceoryx2 resources of dead
//! nodes, starts the stages as child processes (fusion, the three estimator
//! workers, then the driver), restarts a crashed one with backoff, stops them
//! in order (driver, workers, fusion) on SIGINT/SIGTERM or when the source
//! ends, prints one status line per second and publishes the stages' pid,
//! CPU, memory and restarts on `rlg/stages` (1 Hz).
//!
//! The rules (start order, what a crash is, backoff, resume points, when
//! and in which order to stop) are [`Supervisor`]'s, a pure state machine;
//! this file is its adapter: it spawns, reaps and kills the children, reads
//! the services for the resume points and the status line, and passes the
//! clock in.

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use rlg_ipc::{
    AxisMsg, Inbox, IpcContext, Outbox, ServiceWatch, StageHealth, StagesMsg, Subscription, AXIS,
    RATE, RAW, STAGES,
};

use super::lifecycle::{
    Action, Axis, End, Exit, Gate, Published, RawAt, Resume, Stage, Supervisor,
};
use super::realtime::monotonic_ns;
use rlg_config::Config;

/// One stage's child process (its rules live in [`Supervisor`]).
struct Proc {
    stage: Stage,
    /// The stage's arguments after `rlgd` (a [`Resume`]'s follow at a restart).
    args: Vec<String>,
    child: Option<Child>,
    cpu: CpuMeter,
}

/// The variable that gives a stage its supervisor's pid.
pub const SUPERVISOR_PID_ENV: &str = "RLGD_SUPERVISOR_PID";

/// Makes a stage started by the supervisor die with it: the parent-death
/// signal SIGTERM (`prctl(PR_SET_PDEATHSIG)`: a stage whose supervisor was
/// killed shuts down instead of running on as an orphan), then a check that
/// the parent is still the supervisor named in [`SUPERVISOR_PID_ENV`] (it
/// may have died between the fork and the prctl, and the signal would then
/// never come). A stage started by hand (no variable) is left alone.
pub fn follow_supervisor() -> Result<()> {
    let Some(v) = std::env::var_os(SUPERVISOR_PID_ENV) else {
        return Ok(());
    };
    let pid: u32 = v
        .to_str()
        .and_then(|s| s.parse().ok())
        .with_context(|| format!("{SUPERVISOR_PID_ENV}={v:?} is not a pid"))?;
    nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).context("prctl(PR_SET_PDEATHSIG)")?;
    let parent = std::os::unix::process::parent_id();
    anyhow::ensure!(
        parent == pid,
        "the supervisor (pid {pid}) is gone: the parent is pid {parent}"
    );
    Ok(())
}

impl Proc {
    fn new(stage: Stage, args: Vec<String>) -> Self {
        Self {
            stage,
            args,
            child: None,
            cpu: CpuMeter::new(),
        }
    }

    fn start(&mut self, resume: Option<Resume>) -> Result<()> {
        let exe = std::env::current_exe().context("own executable")?;
        let mut cmd = Command::new(exe);
        cmd.args(&self.args);
        if let Some(r) = resume {
            cmd.args(r.args());
        }
        // the stage dies with its supervisor (follow_supervisor)
        cmd.env(SUPERVISOR_PID_ENV, std::process::id().to_string());
        let name = self.stage.name();
        let child = super::systemd::scrub_child_env(&mut cmd)
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        tracing::info!(stage = name, pid = child.id(), "started");
        self.child = Some(child);
        self.cpu = CpuMeter::new();
        Ok(())
    }

    /// The exit status, once the child exited (reaped; `None` while it runs).
    fn exited(&mut self) -> Option<ExitStatus> {
        let status = match self.child.as_mut().map(|c| c.try_wait()) {
            Some(Ok(Some(st))) => st,
            _ => return None,
        };
        self.child = None;
        Some(status)
    }

    /// The stage's line of `rlg/stages`.
    fn health(&mut self, restarts: u32) -> StageHealth {
        let pid = self.child.as_ref().map(|c| c.id()).unwrap_or(0);
        let usage = (pid != 0).then(|| proc_usage(pid)).flatten();
        StageHealth {
            cpu_pct: usage.map(|(c, _)| self.cpu.percent(c)).unwrap_or(0.0),
            rss_kib: usage.map(|(_, r)| r).unwrap_or(0),
            restarts,
            pid,
            up: u8::from(usage.is_some()),
            pad: [0; 7],
        }
    }

    /// Terminates (SIGTERM, then SIGKILL after `grace`) and reaps.
    fn stop(&mut self, grace: Duration) {
        if let Some(mut c) = self.child.take() {
            if let Ok(pid) = i32::try_from(c.id()) {
                // our own child, not yet reaped: the pid is still its own
                let _ = kill(Pid::from_raw(pid), Signal::SIGTERM);
            }
            let t = Instant::now();
            while t.elapsed() < grace {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
            tracing::warn!(stage = self.stage.name(), "killed after {grace:?}");
        }
    }
}

/// CPU time (user + system) of a process, s, and its resident set, KiB,
/// from `/proc/<pid>/stat` and `/proc/<pid>/statm` (`None` once it is gone).
fn proc_usage(pid: u32) -> Option<(f64, u64)> {
    let p = procfs::process::Process::new(i32::try_from(pid).ok()?).ok()?;
    let stat = p.stat().ok()?;
    let statm = p.statm().ok()?;
    let hz = procfs::ticks_per_second().max(1) as f64;
    let page_kib = procfs::page_size().max(4096) / 1024;
    Some((
        (stat.utime + stat.stime) as f64 / hz,
        statm.resident * page_kib,
    ))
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
    ipc.alive_node_names()
        .iter()
        .filter(|n| n.starts_with("rlgd-"))
        .count()
}

/// The latency histogram's range, us (1 us to 60 s, 3 significant digits).
const LATENCY_MAX_US: u64 = 60_000_000;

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
    // indexed by `Stage::index`
    let mut procs = Stage::START_ORDER.map(|stage| {
        let own: &[String] = match stage {
            Stage::Driver => &o.driver_args,
            Stage::Fusion | Stage::Worker(_) => &[],
        };
        let args = stage
            .command()
            .iter()
            .map(|s| s.to_string())
            .chain(common.iter().cloned())
            .chain(own.iter().cloned())
            .collect();
        Proc::new(stage, args)
    });
    let period_ns = rlg_source::SimTimebase::period_ns(cfg.rate_hz);
    let mut sup = Supervisor::new(period_ns, i32::from(super::stages::driver::EXIT_INPUT));
    // the consumers first, and the driver only once all of them subscribe
    // to rlg/raw (`Supervisor::driver_gate`)
    let raw_watch = ServiceWatch::open(&node, &RAW)?;
    for stage in Stage::START_ORDER {
        if stage == Stage::Driver {
            let t = Instant::now();
            loop {
                if stop.load(Ordering::Relaxed) {
                    sup.on_signal();
                }
                match sup.driver_gate(raw_watch.subscribers(), t.elapsed()) {
                    Gate::Wait => std::thread::sleep(Duration::from_millis(10)),
                    Gate::Go => break,
                    Gate::GoWithoutAll => {
                        tracing::warn!(
                            subscribers = raw_watch.subscribers(),
                            "not every stage subscribed to rlg/raw within 10 s; starting the driver anyway"
                        );
                        break;
                    }
                }
            }
            tracing::info!(
                wait_ms = t.elapsed().as_millis() as u64,
                "stages subscribed"
            );
        }
        procs[stage.index()].start(None)?;
        sup.started(stage);
    }
    // the newest raw sample: where a restarted driver resumes
    let raw_view = Subscription::open(&node, &RAW, 16)?;
    let mut published = Published::default();
    let mut last_axis = [AxisMsg::default(); 3];
    let (mut count, mut valid) = (0u64, 0u16);
    let mut lat_us =
        Histogram::<u64>::new_with_bounds(1, LATENCY_MAX_US, 3).context("latency histogram")?;
    let mut next_status = Instant::now() + Duration::from_secs(1);
    let mut last_msg = Instant::now();
    let t0 = Instant::now();
    let mut systemd = super::systemd::Notifier::from_env();
    loop {
        if stop.load(Ordering::Relaxed) {
            sup.on_signal();
        }
        if sup.should_stop(Instant::now(), last_msg) {
            // a signal
            break;
        }
        // 10 ms: a crashed stage is noticed (and restarted) within a few periods
        rate.wait(Duration::from_millis(10))?;
        while let Some(m) = rate.receive()? {
            if m.rate_flags().contains(rlg_ipc::RateFlags::REPEAT) {
                // a restarted fusion's republished samples: seen before
                continue;
            }
            count += 1;
            published.rate_seq = Some(m.seq);
            valid = m.valid;
            last_msg = Instant::now();
            lat_us.saturating_record(monotonic_ns().saturating_sub(m.t_ns) / 1_000);
        }
        for (a, inbox) in axes.iter().enumerate() {
            while let Some(m) = inbox.receive()? {
                last_axis[a] = m;
            }
        }
        while let Some(m) = raw_view.receive()? {
            published.raw = Some(RawAt {
                seq: m.seq,
                t_ns: m.t_ns,
            });
        }
        for p in procs.iter_mut() {
            let Some(status) = p.exited() else {
                continue;
            };
            let stage = p.stage;
            // where its successor resumes: what the dead stage published last
            while let Some(m) = rate.receive()? {
                if !m.rate_flags().contains(rlg_ipc::RateFlags::REPEAT) {
                    count += 1;
                    published.rate_seq = Some(m.seq);
                }
            }
            while let Some(m) = raw_view.receive()? {
                published.raw = Some(RawAt {
                    seq: m.seq,
                    t_ns: m.t_ns,
                });
            }
            let last_seq = published.rate_seq.unwrap_or(0);
            match sup.on_exit(stage, Exit::from(status), &published, Instant::now()) {
                Action::Finish(End::SourceEnded) => tracing::info!("driver: source ended"),
                Action::Finish(End::InputFailed) => {
                    tracing::error!("driver: the recording cannot be read on; stopping")
                }
                Action::Restart {
                    backoff, resume, ..
                } => {
                    tracing::error!(stage = stage.name(), %status, seq = last_seq, "exited; restarting in {backoff:?}");
                    if let Some(r) = resume {
                        tracing::info!(stage = stage.name(), seq = r.seq(), resume = ?r, "the successor resumes");
                    }
                }
            }
        }
        while let Some((stage, resume)) = sup.due(Instant::now()) {
            procs[stage.index()].start(resume)?;
            let _ = node.try_cleanup_dead_nodes();
        }
        let last_seq = published.rate_seq.unwrap_or(0);
        systemd.tick(&super::systemd::Progress {
            samples: count,
            seq: last_seq,
            valid,
            stages_up: sup.all_up(),
            restarts: sup.total_restarts(),
        });
        if sup.should_stop(Instant::now(), last_msg) {
            // the source ended and fusion drained
            break;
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
            // `rlg/stages` lists the stages in `Stage::START_ORDER`
            for (slot, p) in msg.stages.iter_mut().zip(procs.iter_mut()) {
                *slot = p.health(sup.restarts(p.stage));
            }
            stages_out.send(msg)?;
            if !o.quiet {
                let p = |q: f64| {
                    if lat_us.is_empty() {
                        f64::NAN
                    } else {
                        lat_us.value_at_quantile(q) as f64
                    }
                };
                let v = rlg_config::valid_axes(valid);
                let mut line = format!(
                    "t {:6.0} s  samples {:>9} (seq {}, {} Hz)  valid {v}  latency p50 {:.0} us max {:.0} us",
                    t0.elapsed().as_secs_f64(),
                    count,
                    last_seq,
                    cfg.rate_hz,
                    p(0.5),
                    p(1.0)
                );
                for a in Axis::ALL {
                    // the V/F bias as the rate error it stands for, as
                    // rlgmon shows it (counts per period mean nothing to
                    // a reader without the pulse weight and the rate)
                    let m = &last_axis[a.index()];
                    line += &format!(
                        " | {} K {:.5} b {:+.1} deg/h",
                        a.as_str(),
                        m.k_gain,
                        cfg.axes[a.index()].bias_deg_h(m.bias_counts, m.k_gain, cfg.rate_hz)
                    );
                }
                let restarts = sup.total_restarts();
                if restarts > 0 {
                    line += &format!(" | restarts {restarts}");
                }
                println!("{line}");
            }
            lat_us.reset();
        }
    }
    systemd.stopping();
    // ordered shutdown: the source first, the consumers last
    for (stage, grace) in sup.stop_plan() {
        procs[stage.index()].stop(grace);
    }
    let _ = node.try_cleanup_dead_nodes();
    tracing::info!(samples = count, "pipeline stopped");
    if sup.end() == Some(End::InputFailed) {
        bail!("the driver stopped on its recording's error above, after {count} samples");
    }
    Ok(())
}
