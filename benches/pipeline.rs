//! End-to-end latency and CPU of the iceoryx2 pipeline: a bare iceoryx2 chain
//! of rlgd's shape (source -> 3 relays -> merge -> subscriber, event-driven,
//! forwarding without computing) and rlgd itself (`rlgd run`), measured in
//! the same invocation so that their ratio is meaningful on a noisy VM.
//!
//! A benchmark binary, not criterion (`harness = false`):
//!
//! ```sh
//! CARGO_TARGET_DIR=/work/target-pipe cargo bench --bench pipeline -- \
//!     [--rate-hz 2000] [--seconds 20] [--busy-seconds 10] [--max-rate-search] [--consumers N]
//! ```
//!
//! * latency = CLOCK_MONOTONIC at receipt - `StrippedRate::t_ns` (the source's
//!   latch time), in an HDR histogram;
//! * drops = sequence gaps (bare chain: also messages missing at the end);
//! * CPU = utime + stime from `/proc/<pid>/stat` of every process over the
//!   measurement window (from the first message received), % of one core;
//! * a busy-polling single hop (source -> subscriber spinning on `receive`);
//! * with `--consumers N`, rlgd once more with N consumer processes on
//!   `rlg/rate` besides this subscriber (two stuck, never reading, one
//!   reader killed with SIGKILL halfway): its latency and drops against the
//!   run alone.
//!
//! `--max-rate-search` replaces the normal run: 5, 10, 20, 40 kHz for 10 s
//! each on the bare chain (and rlgd), reporting the highest rate without drops.
//!
//! The stages are this binary re-executed with a role argument; every process
//! gets the same unique `RLGD_IOX2_PREFIX`, and the bare chain's services are
//! `bench/...`, so nothing collides with a running rlgd. Under `cargo test`
//! (no `--bench` argument) or with `--list` the binary exits at once.

use std::collections::{HashMap, VecDeque};
use std::fmt::Write as _;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use rlg_ipc::{AxisMsg, Inbox, Outbox, Qos, RawMsg, Service, StrippedRate};
use rlg_types::Axis;

/// First argument of a re-executed stage.
const ROLE: &str = "__pipeline_role";
const RAW: Service<RawMsg> = Service::new("bench/raw", Qos::INTERNAL);
const AXES: [Service<AxisMsg>; 3] = [
    Service::new("bench/axis/x", Qos::INTERNAL),
    Service::new("bench/axis/y", Qos::INTERNAL),
    Service::new("bench/axis/z", Qos::INTERNAL),
];
const RATE: Service<StrippedRate> = Service::new("bench/rate", Qos::RATE);
const HOP: Service<RawMsg> = Service::new("bench/hop", Qos::INTERNAL);
/// Internal subscriber buffers (Qos::INTERNAL maximum) and the rate one (ICD §7).
const INTERNAL_BUFFER: usize = 4096;
const RATE_BUFFER: usize = 256;
const SEARCH_RATES: [f64; 4] = [5_000.0, 10_000.0, 20_000.0, 40_000.0];
const SEARCH_SECONDS: f64 = 10.0;

const MS: u64 = 1_000_000;
const S: u64 = 1_000_000_000;

// ---------------------------------------------------------------- basics

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// SIGINT/SIGTERM set [`STOP`]; no SA_RESTART, so blocking waits return.
fn install_signal_handlers() {
    use nix::sys::signal::{sigaction, SaFlags, SigAction, SigHandler, SigSet};
    let sa = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::empty(),
        SigSet::empty(),
    );
    for sig in [Signal::SIGINT, Signal::SIGTERM] {
        // SAFETY: the handler is async-signal-safe (one atomic store).
        if let Err(e) = unsafe { sigaction(sig, &sa) } {
            die("sigaction", e);
        }
    }
}

fn stopped() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// CLOCK_MONOTONIC, ns (the clock of `t_ns`): the daemon's own clock.
fn mono_ns() -> u64 {
    rlgd::daemon::realtime::monotonic_ns()
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns`, as the daemon's
/// driver does.
fn sleep_until(t_ns: u64) {
    rlgd::daemon::realtime::sleep_until_ns(t_ns)
}

fn die(what: &str, e: impl std::fmt::Debug) -> ! {
    eprintln!("pipeline bench: {what}: {e:?}");
    std::process::exit(2)
}

/// A node of this process: in the instance of the prefix `main` set for
/// itself and its children (`RLGD_IOX2_PREFIX`), the bench's edge.
fn node(name: &str) -> Result<Node<ipc::Service>, rlg_ipc::IpcError> {
    let d = rlg_ipc::Discovery {
        prefix: std::env::var(rlg_ipc::PREFIX_ENV).ok(),
        ..rlg_ipc::Discovery::default()
    };
    Ok(rlg_ipc::IpcContext::discover(&d)?.node(name)?)
}

fn waitset() -> WaitSet<ipc::Service> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| die("waitset", e))
}

// ---------------------------------------------------------------- stages (child processes)

fn run_role(args: &[String]) -> i32 {
    install_signal_handlers();
    let arg = |i: usize| args.get(i).map(String::as_str).unwrap_or("");
    match arg(0) {
        "source" => {
            let rate: f64 = arg(1).parse().unwrap_or_else(|e| die("source rate", e));
            let count: u64 = arg(2).parse().unwrap_or_else(|e| die("source count", e));
            let service = if arg(3) == "hop" { HOP } else { RAW };
            role_source(rate, count, service, arg(4) != "0", arg(5) == "spin")
        }
        "relay" => role_relay(
            arg(1)
                .parse::<Axis>()
                .unwrap_or_else(|e| die("relay axis", e)),
        ),
        "merge" => role_merge(),
        "consumer" => role_consumer(arg(1) == "stuck"),
        other => die("unknown role", other),
    }
    0
}

/// A navigation process on `rlg/rate`: opens it (waiting for the daemon),
/// says READY, then reads every message as it comes (WaitSet), or, `stuck`,
/// never reads (its buffer overflows; safe overflow drops its oldest).
fn role_consumer(stuck: bool) {
    let node = node("bench-consumer").unwrap_or_else(|e| die("node", e));
    let t0 = mono_ns();
    let input = loop {
        match open_rlgd_rate(&node) {
            Ok(i) => break i,
            Err(e) if mono_ns() - t0 > 20 * S => die("rlg/rate", e),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    ready();
    if stuck {
        while !stopped() {
            std::thread::sleep(Duration::from_millis(50));
        }
        return;
    }
    let ws = waitset();
    let guard = ws
        .attach_notification(input.listener())
        .unwrap_or_else(|e| die("attach", e));
    let mut n = 0u64;
    while !stopped() {
        let _ = ws.wait_and_process_once_with_timeout(
            |_| {
                consume(&input);
                while recv(&input).is_some() {
                    n += 1;
                }
                CallbackProgression::Stop
            },
            Duration::from_millis(100),
        );
    }
    drop(guard);
    let _ = n;
}

fn ready() {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "READY");
    let _ = out.flush();
}

/// Publishes `count` `RawMsg`s at `rate` Hz, sample `i` due at start + i/rate
/// (absolute deadlines, no drift); late samples go out in one batch with one notify.
/// With `spin` it polls the clock to each deadline (yielding between polls),
/// as rlgd's driver does with `[realtime.driver] spin = true`.
fn role_source(rate: f64, count: u64, service: Service<RawMsg>, notify: bool, spin: bool) {
    let node = node("bench-source").unwrap_or_else(|e| die("node", e));
    let out = Outbox::open(&node, &service).unwrap_or_else(|e| die("outbox", e));
    ready();
    let mut line = String::new();
    if std::io::stdin().lock().read_line(&mut line).unwrap_or(0) == 0 || line.trim() != "GO" {
        return;
    }
    let start = mono_ns() + MS;
    let period = 1e9 / rate;
    let due = |seq: u64| start + (seq as f64 * period).round() as u64;
    let mut seq = 0u64;
    while seq < count && !stopped() {
        let next = due(seq);
        if mono_ns() < next {
            if spin {
                rlgd::daemon::realtime::wait_until_ns(next, true);
            } else {
                sleep_until(next);
            }
            continue;
        }
        loop {
            // stamped with its latch time (the deadline), as rlgd's driver
            // stamps its samples: both latencies include the timer's lateness
            let t_ns = due(seq);
            let msg = RawMsg {
                seq,
                t_ns,
                t_s: seq as f64 / rate,
                span: 1,
                ..RawMsg::default()
            };
            out.publish(msg).unwrap_or_else(|e| die("publish", e));
            seq += 1;
            if seq >= count || due(seq) > mono_ns() {
                break;
            }
        }
        if notify {
            out.notify().unwrap_or_else(|e| die("notify", e));
        }
    }
    // Stay alive (idle) so the parent can read our final CPU figures.
    while !stopped() {
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `bench/raw` -> `bench/axis/<axis>`, one `AxisMsg` per `RawMsg`, nothing computed.
fn role_relay(axis: Axis) {
    let name = format!("bench-relay-{axis}");
    let node = node(&name).unwrap_or_else(|e| die("node", e));
    let inbox = Inbox::open(&node, &RAW, INTERNAL_BUFFER).unwrap_or_else(|e| die("inbox", e));
    let out = Outbox::open(&node, &AXES[axis.index()]).unwrap_or_else(|e| die("outbox", e));
    let ws = waitset();
    let guard = ws
        .attach_notification(inbox.listener())
        .unwrap_or_else(|e| die("attach", e));
    ready();
    while !stopped() {
        let r = ws.wait_and_process_once_with_timeout(
            |id| {
                if id.has_event_from(&guard) {
                    inbox.consume_events().unwrap_or_else(|e| die("events", e));
                }
                let mut sent = false;
                while let Some(m) = inbox.receive().unwrap_or_else(|e| die("receive", e)) {
                    let a = AxisMsg {
                        seq: m.seq,
                        t_ns: m.t_ns,
                        span: m.span,
                        axis: axis.index() as u8,
                        ..AxisMsg::default()
                    };
                    out.publish(a).unwrap_or_else(|e| die("publish", e));
                    sent = true;
                }
                if sent {
                    out.notify().unwrap_or_else(|e| die("notify", e));
                }
                CallbackProgression::Continue
            },
            Duration::from_millis(200),
        );
        if let Err(e) = r {
            die("wait", e);
        }
    }
}

/// Aligns `bench/axis/{x,y,z}` by seq and publishes a `StrippedRate` per complete triple.
fn role_merge() {
    let node = node("bench-merge").unwrap_or_else(|e| die("node", e));
    let inboxes: Vec<Inbox<AxisMsg>> = AXES
        .iter()
        .map(|s| Inbox::open(&node, s, INTERNAL_BUFFER).unwrap_or_else(|e| die("inbox", e)))
        .collect();
    let out = Outbox::open(&node, &RATE).unwrap_or_else(|e| die("outbox", e));
    let ws = waitset();
    let guards: Vec<_> = inboxes
        .iter()
        .map(|i| {
            ws.attach_notification(i.listener())
                .unwrap_or_else(|e| die("attach", e))
        })
        .collect();
    let mut queues: [VecDeque<(u64, u64)>; 3] =
        std::array::from_fn(|_| VecDeque::with_capacity(2 * INTERNAL_BUFFER));
    ready();
    while !stopped() {
        let r = ws.wait_and_process_once_with_timeout(
            |id| {
                for (inbox, guard) in inboxes.iter().zip(&guards) {
                    if id.has_event_from(guard) {
                        inbox.consume_events().unwrap_or_else(|e| die("events", e));
                    }
                }
                for (inbox, q) in inboxes.iter().zip(queues.iter_mut()) {
                    while let Some(m) = inbox.receive().unwrap_or_else(|e| die("receive", e)) {
                        if q.len() == q.capacity() {
                            q.pop_front();
                        }
                        q.push_back((m.seq, m.t_ns));
                    }
                }
                let mut sent = false;
                while queues.iter().all(|q| !q.is_empty()) {
                    let fronts = [queues[0][0], queues[1][0], queues[2][0]];
                    let max = fronts.iter().map(|f| f.0).max().unwrap_or(0);
                    if fronts.iter().all(|f| f.0 == max) {
                        let msg = StrippedRate {
                            seq: max,
                            t_ns: fronts[0].1,
                            span: 1,
                            valid: 7,
                            ..StrippedRate::default()
                        };
                        out.publish(msg).unwrap_or_else(|e| die("publish", e));
                        sent = true;
                        queues.iter_mut().for_each(|q| {
                            q.pop_front();
                        });
                    } else {
                        // An axis lost this seq: drop the older fronts (a gap downstream).
                        for q in queues.iter_mut() {
                            while q.front().is_some_and(|f| f.0 < max) {
                                q.pop_front();
                            }
                        }
                    }
                }
                if sent {
                    out.notify().unwrap_or_else(|e| die("notify", e));
                }
                CallbackProgression::Continue
            },
            Duration::from_millis(200),
        );
        if let Err(e) = r {
            die("wait", e);
        }
    }
}

// ---------------------------------------------------------------- child processes (parent side)

struct Kid {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    /// Own process group (rlgd and its workers): killed as a group at the end.
    group: bool,
}

/// Stdout lines of the stages: (index in [`Kids`], line).
type Lines = (
    mpsc::Sender<(usize, String)>,
    mpsc::Receiver<(usize, String)>,
);

/// Every child of this bench; stopped (SIGTERM, then SIGKILL) and reaped on drop, also on panic.
#[derive(Default)]
struct Kids {
    kids: Vec<Kid>,
    lines: Option<Lines>,
}

impl Kids {
    fn channel(&mut self) -> &Lines {
        self.lines.get_or_insert_with(mpsc::channel)
    }

    /// This binary as stage `args`, stdout lines forwarded to the parent.
    fn spawn_role(&mut self, prefix: &str, name: &str, args: &[String]) -> Result<usize, String> {
        let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
        let mut cmd = Command::new(exe);
        cmd.arg(ROLE)
            .args(args)
            .env("RLGD_IOX2_PREFIX", prefix)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        die_with_parent(&mut cmd);
        let mut child = cmd.spawn().map_err(|e| format!("spawning {name}: {e}"))?;
        let idx = self.kids.len();
        let stdout = child.stdout.take();
        let stdin = child.stdin.take();
        let tx = self.channel().0.clone();
        if let Some(out) = stdout {
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines() {
                    match line {
                        Ok(l) => {
                            let _ = tx.send((idx, l));
                        }
                        Err(_) => break,
                    }
                }
            });
        }
        self.kids.push(Kid {
            name: name.to_string(),
            child,
            stdin,
            group: false,
        });
        Ok(idx)
    }

    fn push(&mut self, name: &str, child: Child, group: bool) -> usize {
        self.kids.push(Kid {
            name: name.to_string(),
            child,
            stdin: None,
            group,
        });
        self.kids.len() - 1
    }

    /// Waits until each of `which` printed READY.
    fn await_ready(&mut self, which: &[usize], timeout: Duration) -> Result<(), String> {
        let deadline = mono_ns() + timeout.as_nanos() as u64;
        let mut pending: Vec<usize> = which.to_vec();
        while !pending.is_empty() {
            let now = mono_ns();
            if now >= deadline || stopped() {
                let names: Vec<&str> = pending
                    .iter()
                    .map(|&i| self.kids[i].name.as_str())
                    .collect();
                return Err(format!("stages not ready after {timeout:?}: {names:?}"));
            }
            for &i in &pending {
                if let Ok(Some(st)) = self.kids[i].child.try_wait() {
                    return Err(format!(
                        "stage {} exited during start-up: {st}",
                        self.kids[i].name
                    ));
                }
            }
            let rx = &self.channel().1;
            if let Ok((i, line)) = rx.recv_timeout(Duration::from_millis(100)) {
                if line.trim() == "READY" {
                    pending.retain(|&p| p != i);
                }
            }
        }
        Ok(())
    }

    fn send_line(&mut self, idx: usize, line: &str) -> Result<(), String> {
        let k = &mut self.kids[idx];
        let stdin = k
            .stdin
            .as_mut()
            .ok_or_else(|| format!("{}: no stdin", k.name))?;
        writeln!(stdin, "{line}")
            .and_then(|_| stdin.flush())
            .map_err(|e| format!("{}: {e}", k.name))
    }

    fn pid(&self, idx: usize) -> i32 {
        self.kids[idx].child.id() as i32
    }

    fn exited(&mut self, idx: usize) -> bool {
        !matches!(self.kids[idx].child.try_wait(), Ok(None))
    }

    /// SIGTERM (after closing stdin), up to 3 s grace, then SIGKILL (the group
    /// for group leaders); reaps everything.
    fn stop_all(&mut self) {
        for k in &mut self.kids {
            k.stdin = None;
        }
        for k in &mut self.kids {
            if matches!(k.child.try_wait(), Ok(None)) {
                // our own child; an error means it is gone already
                let _ = kill(Pid::from_raw(k.child.id() as i32), Signal::SIGTERM);
            }
        }
        let deadline = mono_ns() + 3 * S;
        while mono_ns() < deadline
            && self
                .kids
                .iter_mut()
                .any(|k| matches!(k.child.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for k in &mut self.kids {
            let pid = k.child.id() as i32;
            if k.group {
                // the process group this bench created for the child (pgid = its pid)
                let _ = kill(Pid::from_raw(-pid), Signal::SIGKILL);
            }
            if matches!(k.child.try_wait(), Ok(None)) {
                eprintln!(
                    "pipeline bench: {} did not stop on SIGTERM, killing it",
                    k.name
                );
                let _ = k.child.kill();
            }
            let _ = k.child.wait();
        }
        self.kids.clear();
    }
}

impl Drop for Kids {
    fn drop(&mut self) {
        self.stop_all();
    }
}

/// The child gets SIGTERM when this process dies (even by SIGKILL).
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            nix::sys::prctl::set_pdeathsig(Signal::SIGTERM)?;
            Ok(())
        });
    }
}

// ---------------------------------------------------------------- CPU from /proc (procfs)

/// Of `/proc/<pid>/stat`: utime + stime, and the start time (a reused
/// pid is another process), clock ticks.
struct ProcStat {
    ticks: u64,
    start: u64,
}

fn proc_stat(pid: i32) -> Option<ProcStat> {
    let st = procfs::process::Process::new(pid).ok()?.stat().ok()?;
    Some(ProcStat {
        ticks: st.utime + st.stime,
        start: st.starttime,
    })
}

/// `argv0-basename args..` (at most 48 characters) and the pid.
fn proc_name(pid: i32) -> Option<String> {
    let args = procfs::process::Process::new(pid).ok()?.cmdline().ok()?;
    let mut parts = args.into_iter().filter(|p| !p.is_empty());
    let argv0 = parts.next()?;
    let base = Path::new(&argv0)
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or(argv0);
    let mut name = std::iter::once(base)
        .chain(parts)
        .collect::<Vec<_>>()
        .join(" ");
    if name.len() > 48 {
        let mut cut = 48;
        while !name.is_char_boundary(cut) {
            cut -= 1;
        }
        name.truncate(cut);
        name.push_str("..");
    }
    Some(format!("{name} [{pid}]"))
}

struct Tracked {
    pid: i32,
    name: String,
    start: u64,
    first: (u64, u64),
    last: (u64, u64),
    /// First seen after the window had started.
    late: bool,
}

/// utime+stime of a set of processes (and, optionally, all their descendants)
/// over the measurement window, sampled every 250 ms so that processes that
/// exit before the end are still accounted for.
struct CpuTracker {
    roots: Vec<(i32, String)>,
    descendants: bool,
    procs: Vec<Tracked>,
    last_snap: u64,
    last_scan: u64,
    started: bool,
}

impl CpuTracker {
    fn new(roots: Vec<(i32, String)>, descendants: bool) -> Self {
        Self {
            roots,
            descendants,
            procs: Vec::new(),
            last_snap: 0,
            last_scan: 0,
            started: false,
        }
    }

    fn discover(&mut self, now: u64) {
        let mut want: Vec<(i32, String)> = self.roots.clone();
        if self.descendants {
            let mut children: HashMap<i32, Vec<(i32, String)>> = HashMap::new();
            if let Ok(all) = procfs::process::all_processes() {
                // a process gone between the listing and its stat is skipped
                for st in all.flatten().filter_map(|p| p.stat().ok()) {
                    children.entry(st.ppid).or_default().push((st.pid, st.comm));
                }
            }
            let mut stack: Vec<i32> = self.roots.iter().map(|r| r.0).collect();
            while let Some(p) = stack.pop() {
                for (c, comm) in children.get(&p).cloned().unwrap_or_default() {
                    want.push((c, proc_name(c).unwrap_or_else(|| format!("{comm} [{c}]"))));
                    stack.push(c);
                }
            }
        }
        for (pid, name) in want {
            if self.procs.iter().any(|t| t.pid == pid) {
                continue;
            }
            if let Some(st) = proc_stat(pid) {
                self.procs.push(Tracked {
                    pid,
                    name,
                    start: st.start,
                    first: (now, st.ticks),
                    last: (now, st.ticks),
                    late: self.started,
                });
            }
        }
        self.last_scan = now;
    }

    fn snapshot(&mut self, now: u64) {
        if !self.started || (self.descendants && now - self.last_scan >= S) {
            self.discover(now);
        }
        self.started = true;
        for t in &mut self.procs {
            if let Some(st) = proc_stat(t.pid) {
                if st.start == t.start {
                    t.last = (now, st.ticks);
                }
            }
        }
        self.last_snap = now;
    }

    /// Called often; snapshots every 250 ms once started.
    fn tick(&mut self, now: u64) {
        if !self.started || now - self.last_snap >= 250 * MS {
            self.snapshot(now);
        }
    }

    /// (name, % of one core, appeared late).
    fn report(&self) -> Vec<(String, f64, bool)> {
        let hz = procfs::ticks_per_second().max(1) as f64;
        self.procs
            .iter()
            .filter(|t| t.last.0 > t.first.0)
            .map(|t| {
                let cpu_s = (t.last.1 - t.first.1) as f64 / hz;
                let wall_s = (t.last.0 - t.first.0) as f64 / 1e9;
                (t.name.clone(), 100.0 * cpu_s / wall_s, t.late)
            })
            .collect()
    }
}

// ---------------------------------------------------------------- latency / sequence record

struct Rec {
    hist: Histogram<u64>,
    received: u64,
    first_seq: Option<u64>,
    last_seq: u64,
    gaps: u64,
    out_of_order: u64,
    first_rx: u64,
    last_rx: u64,
}

impl Rec {
    fn new() -> Self {
        Self {
            hist: Histogram::new_with_bounds(1, 120 * S, 3).expect("histogram bounds"),
            received: 0,
            first_seq: None,
            last_seq: 0,
            gaps: 0,
            out_of_order: 0,
            first_rx: 0,
            last_rx: 0,
        }
    }

    #[inline]
    fn record(&mut self, seq: u64, t_ns: u64, now: u64) {
        self.hist.saturating_record(now.saturating_sub(t_ns).max(1));
        self.received += 1;
        self.last_rx = now;
        match self.first_seq {
            None => {
                self.first_seq = Some(seq);
                self.last_seq = seq;
                self.first_rx = now;
            }
            Some(_) if seq > self.last_seq => {
                self.gaps += seq - self.last_seq - 1;
                self.last_seq = seq;
            }
            Some(_) => self.out_of_order += 1,
        }
    }
}

/// `rlg/rate`, opened (never created) with the daemon's own QoS as
/// requirements, once the daemon publishes it.
fn open_rlgd_rate(node: &Node<ipc::Service>) -> Result<Inbox<StrippedRate>, String> {
    Inbox::open_existing(node, &rlg_ipc::RATE, RATE_BUFFER).map_err(|e| e.to_string())
}

/// The next message (the bench dies on a receive error).
fn recv(input: &Inbox<StrippedRate>) -> Option<StrippedRate> {
    input.receive().unwrap_or_else(|e| die("receive", e))
}

/// Consumes the pending notifications (the bench dies on an error).
fn consume(input: &Inbox<StrippedRate>) {
    input.consume_events().unwrap_or_else(|e| die("events", e));
}

/// Receives in a WaitSet (or, with `spin`, busy-polling) until `done` says
/// so; CPU snapshots between wake-ups.
fn measure(
    input: &Inbox<StrippedRate>,
    cpu: &mut CpuTracker,
    spin: bool,
    mut done: impl FnMut(&Rec, u64) -> bool,
) -> Result<Rec, String> {
    if spin {
        let mut rec = Rec::new();
        let mut polls = 0u32;
        loop {
            match recv(input) {
                Some(m) => rec.record(m.seq, m.t_ns, mono_ns()),
                None => rlgd::daemon::realtime::spin_idle(),
            }
            polls = polls.wrapping_add(1);
            if polls.is_multiple_of(1024) {
                consume(input);
                let now = mono_ns();
                if rec.first_seq.is_some() {
                    cpu.tick(now);
                }
                if stopped() || done(&rec, now) {
                    break;
                }
            }
        }
        if rec.first_seq.is_some() {
            cpu.snapshot(mono_ns());
        }
        return Ok(rec);
    }
    let ws = waitset();
    let guard = ws
        .attach_notification(input.listener())
        .map_err(|e| format!("attach: {e:?}"))?;
    let mut rec = Rec::new();
    loop {
        let r = ws.wait_and_process_once_with_timeout(
            |id| {
                if id.has_event_from(&guard) {
                    consume(input);
                }
                while let Some(m) = recv(input) {
                    rec.record(m.seq, m.t_ns, mono_ns());
                }
                CallbackProgression::Continue
            },
            Duration::from_millis(50),
        );
        r.map_err(|e| format!("wait: {e:?}"))?;
        // Also what arrived without a notification (counted like the rest).
        while let Some(m) = recv(input) {
            rec.record(m.seq, m.t_ns, mono_ns());
        }
        let now = mono_ns();
        if rec.first_seq.is_some() {
            cpu.tick(now);
        }
        if stopped() || done(&rec, now) {
            break;
        }
    }
    if rec.first_seq.is_some() {
        cpu.snapshot(mono_ns());
    }
    Ok(rec)
}

// ---------------------------------------------------------------- runs

struct Outcome {
    label: String,
    rec: Rec,
    /// Messages that should have arrived (bare: all published; rlgd: rate x duration).
    expected: u64,
    /// Drops: sequence gaps (+ the missing tail for the bare chain).
    drops: u64,
    cpu: Vec<(String, f64, bool)>,
    window_s: f64,
}

impl Outcome {
    fn p(&self, q: f64) -> u64 {
        self.rec.hist.value_at_quantile(q)
    }
    fn total_cpu(&self) -> f64 {
        self.cpu.iter().map(|c| c.1).sum()
    }
}

fn self_root() -> (i32, String) {
    (
        std::process::id() as i32,
        "subscriber (this bench)".to_string(),
    )
}

/// source -> relay x/y/z -> merge -> this process.
fn run_bare(prefix: &str, rate: f64, secs: f64) -> Result<Outcome, String> {
    let node = node("bench-sub").map_err(|e| e.to_string())?;
    let sink = Inbox::open(&node, &RATE, RATE_BUFFER).map_err(|e| e.to_string())?;
    let mut kids = Kids::default();
    let merge = kids.spawn_role(prefix, "merge", &["merge".into()])?;
    let mut stages = vec![merge];
    for a in Axis::ALL {
        stages.push(kids.spawn_role(
            prefix,
            &format!("relay-{a}"),
            &["relay".into(), a.to_string()],
        )?);
    }
    kids.await_ready(&stages, Duration::from_secs(15))?;
    let count = (rate * secs).round() as u64;
    let source = kids.spawn_role(
        prefix,
        "source",
        &[
            "source".into(),
            rate.to_string(),
            count.to_string(),
            "chain".into(),
            "1".into(),
        ],
    )?;
    kids.await_ready(&[source], Duration::from_secs(15))?;
    stages.insert(0, source);
    let roots = stages
        .iter()
        .map(|&i| (kids.pid(i), kids.kids[i].name.clone()))
        .chain([self_root()])
        .collect();
    let mut cpu = CpuTracker::new(roots, false);
    kids.send_line(source, "GO")?;
    let go = mono_ns();
    let end_nominal = go + (secs * 1e9) as u64;
    let rec = measure(&sink, &mut cpu, false, |r, now| {
        (r.first_seq.is_some() && r.last_seq + 1 >= count)
            || (now > end_nominal + 2 * S && now.saturating_sub(r.last_rx) > S)
            || now > end_nominal + 15 * S
    })?;
    let unique = rec.received - rec.out_of_order;
    let drops = count.saturating_sub(unique);
    let window_s = (rec.last_rx.saturating_sub(rec.first_rx)) as f64 / 1e9;
    let out = Outcome {
        label: format!("bare chain, {rate} Hz x {secs} s"),
        expected: count,
        drops,
        cpu: cpu.report(),
        rec,
        window_s,
    };
    kids.stop_all();
    Ok(out)
}

/// source -> this process, spinning on `receive` (no WaitSet, no notify);
/// with `spin_source` the source also spins to its deadlines (no timer
/// lateness in the stamps), as rlgd's spinning driver does.
fn run_busy_hop(prefix: &str, rate: f64, secs: f64, spin_source: bool) -> Result<Outcome, String> {
    let node = node("bench-busy").map_err(|e| e.to_string())?;
    let inbox = Inbox::open(&node, &HOP, INTERNAL_BUFFER).map_err(|e| e.to_string())?;
    let mut kids = Kids::default();
    let count = (rate * secs).round() as u64;
    let source = kids.spawn_role(
        prefix,
        "source",
        &[
            "source".into(),
            rate.to_string(),
            count.to_string(),
            "hop".into(),
            "0".into(),
            if spin_source { "spin" } else { "sleep" }.into(),
        ],
    )?;
    kids.await_ready(&[source], Duration::from_secs(15))?;
    let mut cpu = CpuTracker::new(
        vec![(kids.pid(source), "source".into()), self_root()],
        false,
    );
    kids.send_line(source, "GO")?;
    let end_nominal = mono_ns() + (secs * 1e9) as u64;
    let mut rec = Rec::new();
    let mut spins = 0u32;
    loop {
        match inbox.receive().map_err(|e| e.to_string())? {
            Some(m) => rec.record(m.seq, m.t_ns, mono_ns()),
            None => rlgd::daemon::realtime::spin_idle(),
        }
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(4096) {
            let now = mono_ns();
            if rec.first_seq.is_some() {
                cpu.tick(now);
            }
            if stopped()
                || (rec.first_seq.is_some() && rec.last_seq + 1 >= count)
                || (now > end_nominal + 2 * S && now.saturating_sub(rec.last_rx) > S)
                || now > end_nominal + 15 * S
            {
                break;
            }
        }
    }
    if rec.first_seq.is_some() {
        cpu.snapshot(mono_ns());
    }
    let unique = rec.received - rec.out_of_order;
    let window_s = (rec.last_rx.saturating_sub(rec.first_rx)) as f64 / 1e9;
    let out = Outcome {
        label: format!(
            "busy-polling single hop ({} source), {rate} Hz x {secs} s",
            if spin_source { "spinning" } else { "sleeping" }
        ),
        expected: count,
        drops: count.saturating_sub(unique),
        cpu: cpu.report(),
        rec,
        window_s,
    };
    kids.stop_all();
    Ok(out)
}

/// The rlgd binary if it exists and `rlgd run --help` knows `--rate-hz`; else why not.
fn find_rlgd() -> Result<PathBuf, String> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("RLGD_BIN") {
        candidates.push(PathBuf::from(p));
    } else {
        // <target>/release/deps/pipeline-<hash> -> <target>/release/rlgd
        if let Some(dir) = std::env::current_exe()
            .ok()
            .and_then(|e| e.parent()?.parent().map(Path::to_path_buf))
        {
            candidates.push(dir.join("rlgd"));
        }
        candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/rlgd"));
    }
    let Some(bin) = candidates.iter().find(|p| p.is_file()) else {
        let list: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
        return Err(format!("no rlgd binary at {}", list.join(" or ")));
    };
    let out = Command::new(bin)
        .args(["run", "--help"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("`{} run --help` failed to start: {e}", bin.display()))?;
    let help = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    if !help.contains("--rate-hz") {
        return Err(format!(
            "`{} run --help` does not mention --rate-hz (no pipeline `run` yet)",
            bin.display()
        ));
    }
    Ok(bin.clone())
}

fn tail(path: &Path, n: usize) -> String {
    let s = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// `rlgd run --rate-hz R --duration D` as a child; this process subscribes to `rlg/rate`.
fn run_rlgd(bin: &Path, prefix: &str, rate: f64, secs: f64) -> Result<Outcome, String> {
    run_rlgd_with(bin, prefix, rate, secs, false, 0)
}

/// With `spin`: every stage busy-polls (`[realtime.*] spin = true`) and so
/// does this subscriber. With `consumers > 0`, that many more consumer
/// processes on `rlg/rate` (two of them stuck, never reading, if there are
/// at least four; one reader killed with SIGKILL halfway through the run).
fn run_rlgd_with(
    bin: &Path,
    prefix: &str,
    rate: f64,
    secs: f64,
    spin: bool,
    consumers: usize,
) -> Result<Outcome, String> {
    use std::os::unix::process::CommandExt;
    let log = std::env::temp_dir().join(format!("{prefix}rlgd.log"));
    let log_file = std::fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let log_err = log_file.try_clone().map_err(|e| e.to_string())?;
    let spin_cfg = std::env::temp_dir().join(format!("{prefix}spin.toml"));
    let mut cmd = Command::new(bin);
    cmd.args([
        "run",
        "--rate-hz",
        &rate.to_string(),
        "--duration",
        &secs.to_string(),
    ]);
    if spin {
        let text = format!(
            "{}\n[realtime.driver]\nspin = true\n[realtime.estimator]\nspin = true\n[realtime.fusion]\nspin = true\n",
            rlg_config::EMBEDDED_DEFAULT
        );
        std::fs::write(&spin_cfg, text).map_err(|e| format!("{}: {e}", spin_cfg.display()))?;
        cmd.arg("--config").arg(&spin_cfg);
    }
    cmd.env("RLGD_IOX2_PREFIX", prefix)
        .stdin(Stdio::null())
        .stdout(log_file)
        .stderr(log_err)
        .process_group(0);
    die_with_parent(&mut cmd);
    let child = cmd.spawn().map_err(|e| format!("spawning rlgd: {e}"))?;
    let mut kids = Kids::default();
    let daemon = kids.push("rlgd", child, true);
    let node = node("bench-rlgd-sub").map_err(|e| e.to_string())?;
    let t0 = mono_ns();
    let input = loop {
        match open_rlgd_rate(&node) {
            Ok(i) => break i,
            Err(e) => {
                if kids.exited(daemon) {
                    return Err(format!(
                        "rlgd exited before rlg/rate opened ({e}); log {}:\n{}",
                        log.display(),
                        tail(&log, 15)
                    ));
                }
                if stopped() {
                    return Err("interrupted".into());
                }
                if mono_ns() - t0 > 10 * S {
                    return Err(format!("rlg/rate did not open within 10 s: {e}"));
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    let mut extra = Vec::with_capacity(consumers);
    for k in 0..consumers {
        let stuck = consumers >= 4 && k >= consumers - 2;
        let role = if stuck { "stuck" } else { "read" };
        extra.push(kids.spawn_role(
            prefix,
            &format!("consumer {k} ({role})"),
            &["consumer".into(), role.into()],
        )?);
    }
    kids.await_ready(&extra, Duration::from_secs(20))?;
    let victim = extra.first().map(|&i| kids.pid(i));
    let mut cpu = CpuTracker::new(vec![(kids.pid(daemon), "rlgd".into()), self_root()], true);
    let opened = mono_ns();
    let mut exited_at: Option<u64> = None;
    let mut first_rx_seen = None;
    let mut killed = false;
    let rec = measure(&input, &mut cpu, spin, |r, now| {
        if exited_at.is_none() && kids.exited(daemon) {
            exited_at = Some(now);
        }
        if let (Some(pid), Some(t), false) = (victim, first_rx_seen, killed) {
            if now > t + (secs * 0.5e9) as u64 {
                killed = true;
                // our own child (a consumer)
                let _ = kill(Pid::from_raw(pid), Signal::SIGKILL);
            }
        }
        if r.first_seq.is_some() && first_rx_seen.is_none() {
            first_rx_seen = Some(r.first_rx);
        }
        let idle = now.saturating_sub(r.last_rx);
        exited_at.is_some_and(|t| now - t > 300 * MS)
            || (r.first_seq.is_none() && now - opened > 10 * S)
            || (r.first_seq.is_some() && idle > 2 * S)
            || first_rx_seen.is_some_and(|t| now > t + ((secs + 5.0) * 1e9) as u64)
    })?;
    if rec.first_seq.is_none() {
        return Err(format!(
            "no message on rlg/rate; log {}:\n{}",
            log.display(),
            tail(&log, 15)
        ));
    }
    let window_s = (rec.last_rx.saturating_sub(rec.first_rx)) as f64 / 1e9;
    let out = Outcome {
        label: format!(
            "rlgd{}{}, {rate} Hz x {secs} s",
            if spin { " busy-polling" } else { "" },
            if consumers > 0 {
                format!(
                    " + {consumers} consumers ({} stuck, 1 killed halfway)",
                    if consumers >= 4 { 2 } else { 0 }
                )
            } else {
                String::new()
            }
        ),
        expected: (rate * secs).round() as u64,
        drops: rec.gaps,
        cpu: cpu.report(),
        rec,
        window_s,
    };
    kids.stop_all();
    let _ = std::fs::remove_file(&log);
    let _ = std::fs::remove_file(&spin_cfg);
    Ok(out)
}

// ---------------------------------------------------------------- report

fn us(ns: u64) -> String {
    if ns >= 10 * MS {
        format!("{:.1} ms", ns as f64 / 1e6)
    } else if ns >= MS {
        format!("{:.2} ms", ns as f64 / 1e6)
    } else {
        format!("{:.1} us", ns as f64 / 1e3)
    }
}

fn print_outcome(o: &Outcome) {
    let r = &o.rec;
    println!(
        "== {}{}",
        o.label,
        if stopped() {
            " (interrupted: partial)"
        } else {
            ""
        }
    );
    println!(
        "   latency   p50 {}  p99 {}  p99.9 {}  max {}  (n = {}, window {:.1} s)",
        us(o.p(0.5)),
        us(o.p(0.99)),
        us(o.p(0.999)),
        us(r.hist.max()),
        r.hist.len(),
        o.window_s
    );
    let span = r.first_seq.map(|f| r.last_seq - f + 1).unwrap_or(0);
    println!(
        "   messages  received {} / expected {}  drops {}  (seq {}..={}, span {}, gaps {}, out of order {})",
        r.received,
        o.expected,
        o.drops,
        r.first_seq.unwrap_or(0),
        r.last_seq,
        span,
        r.gaps,
        r.out_of_order
    );
    println!("   cpu       total {:.1} % of one core:", o.total_cpu());
    let mut line = String::new();
    for (name, pct, late) in &o.cpu {
        let late = if *late { " (started late)" } else { "" };
        let _ = writeln!(line, "{pct:>13.1} %  {name}{late}");
    }
    print!("{line}");
}

fn ratio(a: f64, b: f64) -> String {
    if b > 0.0 {
        format!("{:.2}", a / b)
    } else {
        "n/a".into()
    }
}

fn print_ratios(rlgd: &Outcome, bare: &Outcome) {
    println!(
        "== rlgd / bare   p50 {}  p99 {}  total CPU {}",
        ratio(rlgd.p(0.5) as f64, bare.p(0.5) as f64),
        ratio(rlgd.p(0.99) as f64, bare.p(0.99) as f64),
        ratio(rlgd.total_cpu(), bare.total_cpu())
    );
}

// ---------------------------------------------------------------- shared-memory hygiene

/// Removes what iceoryx2 left under our prefix (only names starting with it).
fn cleanup_prefix(prefix: &str) {
    fn walk(dir: &Path, prefix: &str, depth: u32) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let name = e.file_name();
            let ours = name.to_str().is_some_and(|n| n.starts_with(prefix));
            let Ok(ft) = e.file_type() else { continue };
            if ft.is_dir() {
                if ours {
                    let _ = std::fs::remove_dir_all(e.path());
                } else if depth > 0 {
                    walk(&e.path(), prefix, depth - 1);
                }
            } else if ours {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    walk(Path::new("/dev/shm"), prefix, 0);
    let root = iceoryx2::config::Config::global_config()
        .global
        .root_path()
        .to_string();
    if !root.is_empty() && root != "/" {
        walk(Path::new(&root), prefix, 3);
    }
}

// ---------------------------------------------------------------- main

/// A finite number > 0 (clap value parser).
fn positive(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("`{v}` is not a finite number > 0"))
}

/// End-to-end latency and CPU of the iceoryx2 pipeline: a bare chain of
/// rlgd's shape and `rlgd run`, in the same invocation (benches/README.md).
#[derive(clap::Parser)]
#[command(
    name = "pipeline",
    override_usage = "cargo bench --bench pipeline -- [OPTIONS]"
)]
struct Opts {
    /// Sample rate of the source, Hz.
    #[arg(long, default_value_t = 2000.0, value_parser = positive)]
    rate_hz: f64,
    /// Length of each measured run, s.
    #[arg(long, default_value_t = 20.0, value_parser = positive)]
    seconds: f64,
    /// Length of the busy-polling single hop, s (default: min(--seconds, 10)).
    #[arg(long, value_parser = positive)]
    busy_seconds: Option<f64>,
    /// Instead of the normal run: 5, 10, 20, 40 kHz for 10 s each, the
    /// highest rate without drops.
    #[arg(long)]
    max_rate_search: bool,
    /// Run rlgd once more with this many consumer processes on `rlg/rate`.
    #[arg(long, default_value_t = 0)]
    consumers: usize,
    /// Given by `cargo bench`; without it (`cargo test --benches`) nothing runs.
    #[arg(long)]
    bench: bool,
    /// `cargo test --benches` probes with it: exit at once.
    #[arg(long, hide = true)]
    list: bool,
}

fn main() {
    // Silences "No config file was loaded" in every process; IOX2_LOG_LEVEL still wins.
    set_log_level_from_env_or(LogLevel::Error);
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some(ROLE) {
        std::process::exit(run_role(&args[1..]));
    }
    let opts = <Opts as clap::Parser>::parse();
    if opts.list {
        return;
    }
    if !opts.bench {
        // `cargo test --benches` runs bench binaries without `--bench`: do not run 60 s of processes.
        println!(
            "pipeline: not run (no --bench argument); see `cargo bench --bench pipeline -- --help`"
        );
        return;
    }
    install_signal_handlers();
    let prefix = format!("rlgdbench{}_", std::process::id());
    // Single-threaded here; every node of this process and its children uses the prefix.
    std::env::set_var("RLGD_IOX2_PREFIX", &prefix);
    let code = run(&opts, &prefix);
    cleanup_prefix(&prefix);
    std::process::exit(code);
}

fn run(opts: &Opts, prefix: &str) -> i32 {
    println!(
        "pipeline bench: {} CPUs, iceoryx2 prefix {prefix}, pid {}",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0),
        std::process::id()
    );
    let rlgd = find_rlgd();
    if opts.max_rate_search {
        return max_rate_search(prefix, rlgd);
    }
    let (rate, secs) = (opts.rate_hz, opts.seconds);
    let bare = match run_bare(prefix, rate, secs) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("pipeline bench: bare chain failed: {e}");
            return 1;
        }
    };
    print_outcome(&bare);
    if stopped() {
        println!("== interrupted: the remaining runs were skipped");
        return 130;
    }
    let mut alone = None;
    match &rlgd {
        Ok(bin) => match run_rlgd(bin, prefix, rate, secs) {
            Ok(o) => {
                print_outcome(&o);
                print_ratios(&o, &bare);
                alone = Some(o);
            }
            Err(e) => println!("== rlgd: FAILED: {e}"),
        },
        Err(why) => println!("== rlgd: skipped: {why}"),
    }
    if let (Ok(bin), Some(alone), true) = (&rlgd, &alone, opts.consumers > 0) {
        if stopped() {
            return 130;
        }
        // the same run with more consumers: this subscriber's latency and
        // rate must not change (nothing blocks on a slow or dead reader)
        match run_rlgd_with(bin, prefix, rate, secs, false, opts.consumers) {
            Ok(o) => {
                print_outcome(&o);
                println!(
                    "== with {} consumers vs alone: p50 {} vs {} = {}, p99 {} vs {} = {}, drops {} vs {}",
                    opts.consumers,
                    us(o.p(0.5)),
                    us(alone.p(0.5)),
                    ratio(o.p(0.5) as f64, alone.p(0.5) as f64),
                    us(o.p(0.99)),
                    us(alone.p(0.99)),
                    ratio(o.p(0.99) as f64, alone.p(0.99) as f64),
                    o.drops,
                    alone.drops
                );
            }
            Err(e) => println!("== rlgd with consumers: FAILED: {e}"),
        }
    }
    if stopped() {
        println!("== interrupted: the remaining runs were skipped");
        return 130;
    }
    let busy_secs = opts.busy_seconds.unwrap_or(secs.min(10.0));
    // busy-polling: one bare hop (source spinning to its deadlines, this
    // process spinning on receive) against rlgd with every stage spinning
    // and this process spinning on rlg/rate: 3 hops (driver -> worker ->
    // fusion -> subscriber)
    let hop = match run_busy_hop(prefix, rate, busy_secs, true) {
        Ok(o) => {
            print_outcome(&o);
            Some(o)
        }
        Err(e) => {
            println!("== busy-polling single hop: FAILED: {e}");
            None
        }
    };
    if stopped() {
        return 130;
    }
    if let Ok(bin) = &rlgd {
        match run_rlgd_with(bin, prefix, rate, busy_secs, true, 0) {
            Ok(o) => {
                print_outcome(&o);
                if let Some(h) = &hop {
                    let target = 3.0 * h.p(0.5) as f64;
                    println!(
                        "== busy-polling: rlgd p50 {} vs 3 hops x bare hop p50 {} = {}: ratio {} (target <= 2)",
                        us(o.p(0.5)),
                        us(h.p(0.5)),
                        us(target as u64),
                        ratio(o.p(0.5) as f64, target)
                    );
                }
            }
            Err(e) => println!("== rlgd busy-polling: FAILED: {e}"),
        }
    }
    0
}

fn max_rate_search(prefix: &str, rlgd: Result<PathBuf, String>) -> i32 {
    let mut best_bare = None;
    for rate in SEARCH_RATES {
        if stopped() {
            return 130;
        }
        match run_bare(prefix, rate, SEARCH_SECONDS) {
            Ok(o) => {
                print_outcome(&o);
                if o.drops == 0 {
                    best_bare = Some(rate);
                }
            }
            Err(e) => println!("== bare chain at {rate} Hz: FAILED: {e}"),
        }
    }
    let mut best_rlgd = None;
    match &rlgd {
        Ok(bin) => {
            for rate in SEARCH_RATES {
                if stopped() {
                    return 130;
                }
                match run_rlgd(bin, prefix, rate, SEARCH_SECONDS) {
                    Ok(o) => {
                        print_outcome(&o);
                        if o.drops == 0 {
                            best_rlgd = Some(rate);
                        }
                    }
                    Err(e) => println!("== rlgd at {rate} Hz: FAILED: {e}"),
                }
            }
        }
        Err(why) => println!("== rlgd: skipped: {why}"),
    }
    let show = |b: Option<f64>| {
        b.map(|r| format!("{r} Hz"))
            .unwrap_or_else(|| "none of the rates".into())
    };
    println!(
        "== highest rate without drops ({SEARCH_SECONDS} s each): bare chain {}",
        show(best_bare)
    );
    if rlgd.is_ok() {
        println!(
            "== highest rate without drops ({SEARCH_SECONDS} s each): rlgd {}",
            show(best_rlgd)
        );
    }
    0
}
