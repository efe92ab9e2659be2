//! Deployment (issue 7): what the systemd unit and the access model rely
//! on, with real processes, real sockets and real Unix users.
//!
//! * `notify_*`: `rlgd run` under a fake `NOTIFY_SOCKET` (a datagram socket
//!   bound here): `READY=1` only once every stage runs and samples arrived,
//!   `WATCHDOG=1` while `rlg/rate` flows, none while the driver is stopped
//!   (`SIGSTOP`), again after `SIGCONT`; no watchdog without `WATCHDOG_USEC`.
//! * `outsider_*`: the access model with three Unix users (service
//!   account, a member of the subscriber group, an outsider): the service
//!   account subscribes; the others are refused with a clear error and
//!   cannot open any of the pipeline's files for writing.
//! * `journald_*`: under systemd (`JOURNAL_STREAM`) the log goes to journald
//!   as structured entries (a fake journald socket in a private mount
//!   namespace).
//! * `install_*`: `deploy/install.sh` into a temporary root, twice, then
//!   `--uninstall`.
//!
//! The tests that create users or mount namespaces need root and the tools
//! (`useradd`, `setpriv`, `unshare`): a plain `cargo test` ignores them, saying why, and
//! `.ci/run` (root) runs them with `--ignored`, where a missing tool fails. `helper_*` are not tests of their own: the
//! access test runs this binary again as another user with
//! `RLGD_DEPLOY_HELPER` set, and they do the work there.

use std::collections::BTreeMap;
use std::io::Read;
use std::os::unix::fs::MetadataExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::common;
use common::{child_pids, watchdog, Guard};

const RLGD: &str = env!("CARGO_BIN_EXE_rlgd");

fn prefix(tag: &str) -> String {
    format!("rlgdd{}{tag}_", std::process::id())
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Fails, naming what is missing, unless root with every one of `tools`.
fn require_root_with(tools: &[&str]) {
    assert!(
        is_root(),
        "run as root (this test runs with cargo test -- --ignored, as .ci/run does)"
    );
    if let Some(t) = tools.iter().find(|t| !have(t)) {
        panic!("`{t}` not found on PATH");
    }
}

// ---------------------------------------------------------------- notify

/// Datagrams on a fake `NOTIFY_SOCKET`, with their arrival times.
struct FakeSystemd {
    path: PathBuf,
    rx: mpsc::Receiver<(Instant, String)>,
    log: Vec<(Instant, String)>,
}

impl FakeSystemd {
    fn bind(dir: &Path) -> Self {
        let path = dir.join("notify.sock");
        let sock = UnixDatagram::bind(&path).expect("bind notify socket");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = sock.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
                if tx.send((Instant::now(), msg)).is_err() {
                    return;
                }
            }
        });
        Self {
            path,
            rx,
            log: Vec::new(),
        }
    }

    /// Waits until a datagram containing `line` (one of its lines) arrives;
    /// returns its time and text.
    fn wait_for(&mut self, line: &str, limit: Duration) -> Option<(Instant, String)> {
        let t = Instant::now();
        while t.elapsed() < limit {
            if let Ok(m) = self.rx.recv_timeout(Duration::from_millis(50)) {
                self.log.push(m.clone());
                if m.1.lines().any(|l| l == line) {
                    return Some(m);
                }
            }
        }
        None
    }

    /// Collects for `d`.
    fn collect(&mut self, d: Duration) {
        let t = Instant::now();
        while t.elapsed() < d {
            if let Ok(m) = self.rx.recv_timeout(Duration::from_millis(20)) {
                self.log.push(m);
            }
        }
    }

    fn count(&self, line: &str, from: Instant, to: Instant) -> usize {
        self.log
            .iter()
            .filter(|(t, m)| *t >= from && *t <= to && m.lines().any(|l| l == line))
            .count()
    }
}

fn spawn_notified(p: &str, secs: f64, sock: &Path, watchdog_usec: Option<u64>) -> Guard {
    let mut c = Command::new(RLGD);
    c.args(["run", "--duration", &secs.to_string(), "--quiet"])
        .env("RLGD_IOX2_PREFIX", p)
        .env("NOTIFY_SOCKET", sock)
        .env_remove("WATCHDOG_USEC")
        .env_remove("WATCHDOG_PID")
        .stdout(Stdio::null());
    if let Some(u) = watchdog_usec {
        c.env("WATCHDOG_USEC", u.to_string());
    }
    Guard(c.spawn().expect("rlgd run"))
}

#[test]
fn notify_ready_after_samples_and_watchdog_only_while_they_flow() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    let d = tempfile::tempdir().expect("tmp");
    let mut sd = FakeSystemd::bind(d.path());
    // WatchdogSec=1s: pings every 0.5 s
    let g = spawn_notified(&prefix("n"), 10.0, &sd.path, Some(1_000_000));
    let pid = g.0.id();
    let (t_ready, ready) = sd
        .wait_for("READY=1", Duration::from_secs(30))
        .expect("READY=1 within 30 s");
    // every stage was running when READY came, and samples had arrived
    for stage in [
        &["fusion"][..],
        &["estimator", "--axis", "x"],
        &["estimator", "--axis", "y"],
        &["estimator", "--axis", "z"],
        &["driver"],
    ] {
        assert_eq!(
            child_pids(pid, stage).len(),
            1,
            "{stage:?} not running at READY"
        );
    }
    let samples: u64 = ready
        .lines()
        .find_map(|l| l.strip_prefix("STATUS=samples "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no STATUS with samples in {ready:?}"));
    assert!(samples >= 1, "READY before the first sample: {ready:?}");
    assert!(
        !sd.log[..sd.log.len() - 1]
            .iter()
            .any(|(_, m)| m.contains("WATCHDOG=1")),
        "WATCHDOG before READY: {:?}",
        sd.log
    );
    // samples flow: pings every 0.5 s
    sd.collect(Duration::from_millis(2000));
    let flowing = sd.count("WATCHDOG=1", t_ready, Instant::now());
    assert!(flowing >= 3, "WATCHDOG=1 while samples flow: {flowing}");
    // stop the driver: no samples, no pings (after the interval that was running)
    let driver = *child_pids(pid, &["driver"]).first().expect("driver child");
    // SAFETY: signalling a child of our child.
    unsafe { libc::kill(driver, libc::SIGSTOP) };
    let t_stop = Instant::now();
    sd.collect(Duration::from_millis(3000));
    let t_cont = Instant::now();
    // SAFETY: as above.
    unsafe { libc::kill(driver, libc::SIGCONT) };
    let stalled = sd.count("WATCHDOG=1", t_stop + Duration::from_millis(1100), t_cont);
    assert_eq!(stalled, 0, "WATCHDOG=1 while the driver was stopped");
    assert!(
        sd.log
            .iter()
            .any(|(t, m)| *t > t_stop && m.contains("STATUS=NO SAMPLES")),
        "STATUS says no samples: {:?}",
        sd.log
            .iter()
            .filter(|(t, _)| *t > t_stop)
            .collect::<Vec<_>>()
    );
    let resumed = sd.wait_for("WATCHDOG=1", Duration::from_secs(10));
    assert!(resumed.is_some(), "WATCHDOG=1 again after SIGCONT");
    assert!(
        sd.wait_for("STOPPING=1", Duration::from_secs(30)).is_some(),
        "STOPPING=1 at the end"
    );
    eprintln!(
        "notify: READY at {samples} samples; WATCHDOG=1 x{flowing} in 2 s flowing, x{stalled} in the 1.9 s after the driver's SIGSTOP (+1.1 s)"
    );
    for (t, m) in sd.log.iter().take(12) {
        eprintln!(
            "  +{:5.2} s {}",
            (*t - t_ready).as_secs_f64(),
            m.trim().replace('\n', " | ")
        );
    }
    drop(g);
}

#[test]
fn notify_without_watchdog_usec_sends_no_watchdog() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(90));
    let d = tempfile::tempdir().expect("tmp");
    let mut sd = FakeSystemd::bind(d.path());
    let mut g = spawn_notified(&prefix("w"), 3.0, &sd.path, None);
    assert!(sd.wait_for("READY=1", Duration::from_secs(30)).is_some());
    assert!(sd.wait_for("STOPPING=1", Duration::from_secs(30)).is_some());
    let st = g.0.wait().expect("rlgd run exits");
    assert!(st.success(), "{st}");
    assert!(
        !sd.log.iter().any(|(_, m)| m.contains("WATCHDOG=1")),
        "{:?}",
        sd.log
    );
    assert!(sd.log.iter().any(|(_, m)| m.contains("STATUS=samples")));
}

// ---------------------------------------------------------------- access

const SVC: &str = "rlgdtest-svc";
const MEMBER: &str = "rlgdtest-mem";
const OUTSIDER: &str = "rlgdtest-out";
const GROUP: &str = "rlgdtest-sub";

/// Creates the test users and group (idempotent) and removes them on drop.
struct Users;

impl Users {
    fn create() -> Self {
        let run = |args: &[&str]| {
            let _ = Command::new(args[0])
                .args(&args[1..])
                .stderr(Stdio::null())
                .status();
        };
        run(&["groupadd", "--system", GROUP]);
        for u in [SVC, MEMBER, OUTSIDER] {
            run(&[
                "useradd",
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                u,
            ]);
        }
        run(&["usermod", "-a", "-G", GROUP, MEMBER]);
        Users
    }
}

impl Drop for Users {
    fn drop(&mut self) {
        for u in [SVC, MEMBER, OUTSIDER] {
            let _ = Command::new("userdel").arg(u).status();
        }
        let _ = Command::new("groupdel").arg(GROUP).status();
    }
}

/// `cmd` as `user` with its groups (`setpriv --init-groups`).
fn as_user(user: &str, program: &str) -> Command {
    let mut c = Command::new("setpriv");
    c.args([
        "--reuid",
        user,
        "--regid",
        user,
        "--init-groups",
        "--",
        program,
    ])
    .current_dir("/")
    .env("HOME", "/nonexistent");
    c
}

/// Runs this test binary's helper `name` as `user`; its `HELPER ` lines.
/// A copy of `program` in `dir` (0755) that other users can execute: the
/// build directory may be private to its owner (a CI clone under
/// `mktemp -d` is 0700), and a process run as another user re-executes its
/// own path (the supervisor starts the stages from `current_exe()`).
fn public_copy(program: &Path, dir: &Path) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).expect("bin dir");
    std::fs::set_permissions(&bin, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let to = bin.join(program.file_name().expect("a file name"));
    std::fs::copy(program, &to).expect("copy the binary");
    std::fs::set_permissions(&to, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    to
}

/// The test binary's `helper_role` as `user`, from `exe` (a public copy of
/// this test binary).
fn helper(exe: &Path, user: &str, role: &str, env: &[(&str, &str)]) -> Vec<String> {
    let mut c = as_user(user, exe.to_str().expect("utf-8"));
    c.args([
        "--exact",
        "deploy::helper_role",
        "--nocapture",
        "--test-threads",
        "1",
    ])
    .env("RLGD_DEPLOY_HELPER", role);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("helper runs");
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<String> = out
        .lines()
        // libtest may print `test helper_role ... ` before the first line
        .filter_map(|l| l.find("HELPER ").map(|i| l[i + 7..].to_string()))
        .collect();
    assert!(
        !lines.is_empty(),
        "helper {role} as {user}: no output; stdout {out}; stderr {}",
        String::from_utf8_lossy(&o.stderr)
    );
    lines
}

/// Not a test of its own: the access test runs it as another user.
#[test]
fn helper_role() {
    let Ok(role) = std::env::var("RLGD_DEPLOY_HELPER") else {
        return;
    };
    match role.as_str() {
        "subscribe" => match rlg_client::RateClient::open("rlgdtest-sub") {
            Ok(mut c) => {
                let mut n = 0;
                let t = Instant::now();
                while n < 200 && t.elapsed() < Duration::from_secs(10) {
                    if let Ok(Some(_)) = c.recv_timeout(Duration::from_millis(100)) {
                        n += 1;
                    }
                }
                println!("HELPER received {n}");
            }
            Err(e) => println!("HELPER error {e}"),
        },
        "open-files" => {
            let files = std::env::var("RLGD_DEPLOY_FILES").unwrap_or_default();
            let mut results = BTreeMap::<String, usize>::new();
            for f in files.lines().filter(|f| !f.is_empty()) {
                let r = std::fs::OpenOptions::new().read(true).write(true).open(f);
                let key = match r {
                    Ok(_) => format!("opened-rw {f}"),
                    Err(e) => format!("{:?}", e.kind()),
                };
                *results.entry(key).or_default() += 1;
            }
            // and creating a file where the services live
            let root = std::env::var("RLGD_DEPLOY_ROOT").unwrap_or_default();
            let create = std::fs::File::create(Path::new(&root).join("intruder"));
            println!("HELPER create {:?}", create.map_err(|e| e.kind()).err());
            for (k, n) in results {
                println!("HELPER open {n} {k}");
            }
        }
        other => println!("HELPER unknown role {other}"),
    }
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            out.push(p.clone());
            if p.is_dir() {
                walk(&p, out);
            }
        }
    }
}

#[test]
#[ignore = "needs root with useradd, groupadd, userdel and setpriv; .ci/run runs it as root with --ignored"]
fn outsider_is_refused_and_cannot_write_the_pipelines_memory() {
    let _s = common::turn();
    require_root_with(&["useradd", "groupadd", "userdel", "setpriv"]);
    let _watchdog = watchdog(Duration::from_secs(180));
    let _users = Users::create();
    // the installed layout in miniature: iceoryx2's root path in a
    // directory of the service account and the subscriber group, 0750
    let d = tempfile::tempdir().expect("tmp");
    std::fs::set_permissions(
        d.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    let run_dir = d.path().join("run");
    std::fs::create_dir(&run_dir).expect("run dir");
    let st = Command::new("chown")
        .arg(format!("{SVC}:{GROUP}"))
        .arg(&run_dir)
        .status()
        .expect("chown");
    assert!(st.success());
    std::fs::set_permissions(
        &run_dir,
        std::os::unix::fs::PermissionsExt::from_mode(0o750),
    )
    .expect("chmod");
    let root = run_dir.join("iceoryx2");
    let p = prefix("acc");
    let iox = d.path().join("iceoryx2.toml");
    std::fs::write(
        &iox,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{p}\"\n",
            root.display()
        ),
    )
    .expect("iceoryx2.toml");
    let iox_s = iox.to_str().expect("utf-8").to_string();
    let env = [("RLGD_IOX2_CONFIG", iox_s.as_str())];
    let rlgd = public_copy(Path::new(RLGD), d.path());
    let me = public_copy(&std::env::current_exe().expect("test binary"), d.path());
    // the daemon as the service account
    let mut c = as_user(SVC, rlgd.to_str().expect("utf-8"));
    c.args(["run", "--duration", "60", "--quiet"])
        .env("RLGD_IOX2_CONFIG", &iox)
        .env_remove("RLGD_IOX2_PREFIX")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut g = Guard(c.spawn().expect("rlgd run as the service account"));
    // the service account subscribes (the access model's subscriber)
    let t = Instant::now();
    let mut got = Vec::new();
    while t.elapsed() < Duration::from_secs(30) {
        got = helper(&me, SVC, "subscribe", &env);
        if got.iter().any(|l| l.starts_with("received")) {
            break;
        }
        if let Ok(Some(st)) = g.0.try_wait() {
            let mut e = String::new();
            let _ = g.0.stderr.take().map(|mut s| s.read_to_string(&mut e));
            panic!("rlgd run as {SVC} exited: {st}: {e}");
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    let received: usize = got
        .iter()
        .find_map(|l| l.strip_prefix("received "))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("service account could not subscribe: {got:?}"));
    assert_eq!(received, 200, "{got:?}");
    // a member of the subscriber group and an outsider: refused, clearly
    for user in [MEMBER, OUTSIDER] {
        let r = helper(&me, user, "subscribe", &env);
        let e = r
            .iter()
            .find_map(|l| l.strip_prefix("error "))
            .unwrap_or_else(|| panic!("{user} was not refused: {r:?}"));
        eprintln!("{user}: {e}");
        for want in ["permission denied", SVC, "deploy/README.md"] {
            assert!(e.contains(want), "{user}: `{want}` not in: {e}");
        }
    }
    // every file of the pipeline belongs to the service account, owner-only
    let mut files = Vec::new();
    walk(&root, &mut files);
    for e in std::fs::read_dir("/dev/shm").expect("/dev/shm").flatten() {
        if e.file_name().to_string_lossy().starts_with(&p) {
            files.push(e.path());
        }
    }
    let svc_uid = std::fs::metadata(&root).expect("root path").uid();
    let (mut owner_only, mut counters) = (0, Vec::new());
    for f in &files {
        let m = std::fs::symlink_metadata(f).expect("stat");
        assert_eq!(
            m.uid(),
            svc_uid,
            "{} not the service account's",
            f.display()
        );
        let mode = m.mode() & 0o777;
        let name = f.to_string_lossy();
        if name.ends_with(".global_mgmt") {
            // iceoryx2's node counter (16 bytes, no pipeline data), which it
            // creates world-writable on purpose
            counters.push(format!("{name} {mode:o} {} bytes", m.len()));
            continue;
        }
        if m.is_dir() {
            assert_eq!(mode & 0o027, 0, "{name}: {mode:o}");
        } else {
            assert_eq!(mode & 0o077, 0, "{name}: {mode:o} is not owner-only");
            owner_only += 1;
        }
    }
    assert!(owner_only >= 40, "pipeline files found: {owner_only}");
    // the outsider tries to open each of them for writing
    let list: String = files
        .iter()
        .filter(|f| f.is_file() || f.to_string_lossy().starts_with("/dev/shm"))
        .map(|f| format!("{}\n", f.display()))
        .collect();
    let root_s = root.to_str().expect("utf-8");
    for user in [OUTSIDER, MEMBER] {
        let r = helper(
            &me,
            user,
            "open-files",
            &[("RLGD_DEPLOY_FILES", &list), ("RLGD_DEPLOY_ROOT", root_s)],
        );
        eprintln!("{user} opening the pipeline's files read-write: {r:?}");
        assert!(
            r.iter().any(|l| l == "create Some(PermissionDenied)"),
            "{user} created a file in the root path: {r:?}"
        );
        for l in &r {
            if let Some(rest) = l.strip_prefix("open ") {
                let opened = rest.split_once(' ').map(|(_, k)| k).unwrap_or("");
                assert!(
                    opened == "PermissionDenied"
                        || (opened.starts_with("opened-rw ") && opened.ends_with(".global_mgmt")),
                    "{user}: {l}"
                );
            }
        }
    }
    eprintln!(
        "{} files of the pipeline, {owner_only} owner-only (0600/0400), owned by {SVC}; iceoryx2's world-writable node counter: {counters:?}",
        files.len()
    );
}

// ---------------------------------------------------------------- journald

/// One journald native-protocol datagram as fields.
fn parse_journal(d: &[u8]) -> BTreeMap<String, String> {
    let mut f = BTreeMap::new();
    let mut i = 0;
    while i < d.len() {
        let end = d[i..].iter().position(|&b| b == b'\n').map(|p| i + p);
        let line = &d[i..end.unwrap_or(d.len())];
        if let Some(eq) = line.iter().position(|&b| b == b'=') {
            f.insert(
                String::from_utf8_lossy(&line[..eq]).into_owned(),
                String::from_utf8_lossy(&line[eq + 1..]).into_owned(),
            );
            i = end.map(|e| e + 1).unwrap_or(d.len());
        } else {
            // KEY\n<u64 LE length><value>\n
            let Some(e) = end else { break };
            let key = String::from_utf8_lossy(line).into_owned();
            let Some(len) = d.get(e + 1..e + 9) else {
                break;
            };
            let n = u64::from_le_bytes(len.try_into().unwrap_or([0; 8])) as usize;
            let v = d.get(e + 9..e + 9 + n).unwrap_or_default();
            f.insert(key, String::from_utf8_lossy(v).into_owned());
            i = e + 9 + n + 1;
        }
    }
    f
}

#[test]
#[ignore = "needs root with unshare and mount, and /run/systemd; .ci/run runs it as root with --ignored"]
fn journald_gets_structured_entries_under_systemd() {
    let _s = common::turn();
    require_root_with(&["unshare", "mount"]);
    assert!(
        Path::new("/run/systemd").is_dir(),
        "no /run/systemd to mount over"
    );
    let _watchdog = watchdog(Duration::from_secs(120));
    let d = tempfile::tempdir().expect("tmp");
    let jsock = d.path().join("journal.sock");
    let journal = UnixDatagram::bind(&jsock).expect("bind journal socket");
    journal
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let notify = d.path().join("notify.sock");
    let _n = UnixDatagram::bind(&notify).expect("bind notify socket");
    let cfg = d.path().join("c.toml");
    std::fs::write(
        &cfg,
        format!(
            "{}\n[log]\nlevel = \"info\"\n",
            rlg_config::EMBEDDED_DEFAULT
        ),
    )
    .expect("config");
    let err = d.path().join("stderr.log");
    let errf = std::fs::File::create(&err).expect("stderr file");
    let m = errf.metadata().expect("stat");
    // rlgd sees journald at /run/systemd/journal/socket in its own mount namespace
    let script = format!(
        "mount -t tmpfs tmpfs /run/systemd && mkdir /run/systemd/journal && \
         ln -s {} /run/systemd/journal/socket && exec {RLGD} run --duration 3 --quiet --config {}",
        jsock.display(),
        cfg.display()
    );
    let child = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .env("JOURNAL_STREAM", format!("{}:{}", m.dev(), m.ino()))
        .env("NOTIFY_SOCKET", &notify)
        .env("RLGD_IOX2_PREFIX", prefix("j"))
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(errf)
        .spawn()
        .expect("unshare");
    let mut g = Guard(child);
    let mut entries = Vec::new();
    let t = Instant::now();
    let mut buf = vec![0u8; 65536];
    loop {
        match journal.recv(&mut buf) {
            Ok(n) if n > 0 => entries.push(parse_journal(&buf[..n])),
            _ => {
                if let Ok(Some(_)) = g.0.try_wait() {
                    break;
                }
            }
        }
        assert!(t.elapsed() < Duration::from_secs(60), "rlgd run hung");
    }
    let find = |pred: &dyn Fn(&BTreeMap<String, String>) -> bool| entries.iter().find(|e| pred(e));
    let worker = find(&|e| {
        e.get("STAGE").is_some_and(|s| s == "estimator") && e.get("AXIS").is_some_and(|a| a == "y")
    })
    .unwrap_or_else(|| panic!("no estimator y entry in {entries:?}"));
    assert_eq!(
        worker.get("SYSLOG_IDENTIFIER").map(String::as_str),
        Some("rlgd")
    );
    assert_eq!(
        worker.get("PRIORITY").map(String::as_str),
        Some("6"),
        "info"
    );
    assert!(worker.contains_key("MESSAGE"));
    let ready = find(&|e| e.get("MESSAGE").is_some_and(|m| m.contains("ready")))
        .unwrap_or_else(|| panic!("no ready entry in {entries:?}"));
    assert!(ready.contains_key("SEQ"), "{ready:?}");
    assert!(find(&|e| e.get("STAGE").is_some_and(|s| s == "fusion")).is_some());
    assert!(find(&|e| e.get("STAGE").is_some_and(|s| s == "driver")).is_some());
    let stderr = std::fs::read_to_string(&err).expect("stderr");
    assert!(
        !stderr.contains("INFO"),
        "the log went to stderr too: {stderr}"
    );
    eprintln!("{} journal entries; e.g. {worker:?}", entries.len());
}

// ---------------------------------------------------------------- install

#[test]
fn install_is_idempotent_and_uninstalls() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    let d = tempfile::tempdir().expect("tmp");
    let dest = d.path().join("root");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/install.sh");
    let install = |extra: &[&str]| {
        let o = Command::new("bash")
            .arg(&script)
            .args([
                "--destdir",
                dest.to_str().expect("utf-8"),
                "--bin",
                RLGD,
                "--no-users",
            ])
            .args(extra)
            .output()
            .expect("install.sh runs");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(o.status.success(), "install.sh {extra:?}: {text}");
        text
    };
    let first = install(&[]);
    let files = [
        "usr/local/bin/rlgd",
        "etc/rlgd/rlgd.toml",
        "etc/rlgd/iceoryx2.toml",
        "etc/systemd/system/rlgd.service",
        "etc/systemd/system/rlgd-sim.service",
        "usr/lib/sysusers.d/rlgd.conf",
        "usr/lib/tmpfiles.d/rlgd.conf",
    ];
    for f in files {
        assert!(dest.join(f).exists(), "{f} not installed: {first}");
    }
    // the installed config is valid and the binary runs
    let o = Command::new(dest.join("usr/local/bin/rlgd"))
        .arg("check-config")
        .arg(dest.join("etc/rlgd/rlgd.toml"))
        .output()
        .expect("check-config");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // a changed config survives a second run, which changes nothing else
    let conf = dest.join("etc/rlgd/rlgd.toml");
    let mut text = std::fs::read_to_string(&conf).expect("config");
    text.push_str("\n# site change\n");
    std::fs::write(&conf, &text).expect("config");
    let second = install(&[]);
    assert_eq!(std::fs::read_to_string(&conf).expect("config"), text);
    assert!(second.contains("kept"), "{second}");
    assert!(
        !second
            .lines()
            .any(|l| l.starts_with("install.sh: installed ")),
        "second run changed files: {second}"
    );
    // uninstall removes what it installed and keeps the changed config
    let out = install(&["--uninstall"]);
    for f in files.iter().filter(|f| !f.ends_with("rlgd.toml")) {
        assert!(!dest.join(f).exists(), "{f} left after uninstall: {out}");
    }
    assert!(conf.exists(), "a changed config is kept: {out}");
    install(&["--uninstall", "--purge"]);
    assert!(!dest.join("etc/rlgd").exists());
}
