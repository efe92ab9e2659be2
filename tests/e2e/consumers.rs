//! Consumer faults (issue 6): eight subscribers on `rlg/rate` at once, two
//! of them stuck (subscribed, never reading), one killed with `kill -9`
//! mid-run. The daemon must neither block nor slow down: every reading
//! consumer gets every sample, `rlg/health` keeps reporting the full rate,
//! and the run ends on time. Consumers are this test binary re-executed in
//! a role (`consumer_role`), linking `rlg-client` as a navigation process
//! would.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common;
use common::{spawn_run, watchdog};
use rlg_client::{RateClient, SeqTracker};
use rlg_ipc::{Inbox, IpcContext, StrippedRate, HEALTH, RATE};

const ROLE: &str = "RLGD_CONSUMER_ROLE";

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Not a test of its own: the consumer process of
/// `stuck_and_killed_consumers_do_not_block_the_daemon` (returns at once
/// unless started in a role). `read`: receive until no message for 2 s,
/// then print `messages gaps duplicates`; `stuck`: open and never read.
#[test]
fn consumer_role() {
    let Ok(role) = std::env::var(ROLE) else {
        return;
    };
    let name = format!("consumer-{role}-{}", std::process::id());
    // a consumer opens rlg/rate (never creates it): wait for the daemon
    let t = Instant::now();
    let mut client = loop {
        match RateClient::builder(&name).buffer(256).open() {
            Ok(c) => break c,
            Err(e) if t.elapsed() < Duration::from_secs(20) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("rlg/rate did not open: {e}"),
        }
    };
    println!("OPEN");
    if role == "stuck" {
        std::thread::sleep(Duration::from_secs(120));
        return;
    }
    let mut seq = SeqTracker::new();
    let mut idle = Instant::now();
    while idle.elapsed() < Duration::from_secs(2) {
        if let Some(m) = client
            .recv_timeout(Duration::from_millis(50))
            .expect("recv")
        {
            seq.observe(&m);
            idle = Instant::now();
        }
    }
    println!("{} {} {}", seq.messages(), seq.gaps(), seq.duplicates());
}

fn consumer(role: &str, prefix: &str) -> (Kill, BufReader<std::process::ChildStdout>) {
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "consumers::consumer_role",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(ROLE, role)
        .env("RLGD_IOX2_PREFIX", prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("consumer");
    let out = BufReader::new(child.stdout.take().expect("stdout"));
    (Kill(child), out)
}

fn wait_line(out: &mut BufReader<std::process::ChildStdout>, want: &str) -> String {
    let mut line = String::new();
    loop {
        line.clear();
        if out.read_line(&mut line).expect("read") == 0 {
            panic!("consumer ended before `{want}`");
        }
        if line.contains(want) || want.is_empty() {
            return line.trim().to_string();
        }
    }
}

#[test]
fn stuck_and_killed_consumers_do_not_block_the_daemon() {
    let _turn = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    let prefix = common::prefix("cons");
    let secs = 10.0;
    let n = (secs * 2000.0) as u64;
    let started = Instant::now();
    // the shipped defaults
    let (_d, daemon) = spawn_run(&prefix, secs, rlg_config::EMBEDDED_DEFAULT);
    // this test's own subscriber, and rlg/health
    let ctx = IpcContext::with_prefix(&prefix).expect("prefix");
    let node = ctx.node("consumers-test").expect("node");
    let rate = Inbox::open(&node, &RATE, 256).expect("rate");
    let health = Inbox::open(&node, &HEALTH, 64).expect("health");
    // eight consumers: five reading, two stuck, one killed mid-run
    let roles = [
        "read", "read", "read", "read", "read", "stuck", "stuck", "read",
    ];
    let mut kids: Vec<_> = roles.iter().map(|r| consumer(r, &prefix)).collect();
    for (_, out) in kids.iter_mut() {
        wait_line(out, "OPEN");
    }
    let mut got = Vec::with_capacity(n as usize);
    let mut rates = Vec::new();
    let mut killed = None;
    while got.last().map(|m: &StrippedRate| m.seq + 1).unwrap_or(0) < n
        && started.elapsed() < Duration::from_secs(60)
    {
        rate.wait(Duration::from_millis(20)).expect("wait");
        while let Some(m) = rate.receive().expect("receive") {
            got.push(m);
        }
        while let Some(h) = health.receive().expect("health") {
            if h.published > 4000 {
                rates.push((h.t_ns, h.rate_hz));
            }
        }
        if killed.is_none() && got.len() as u64 > n / 2 {
            killed = Some(rlg_ipc::monotonic_ns());
            let victim = &mut kids[7].0 .0;
            // SAFETY: signalling our own child.
            unsafe { libc::kill(victim.id() as libc::pid_t, libc::SIGKILL) };
            let _ = victim.wait();
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    assert_eq!(got.len() as u64, n, "every sample reached this subscriber");
    for (k, m) in got.iter().enumerate() {
        assert_eq!(m.seq, k as u64, "contiguous");
    }
    // the consumers never made a worker late (a stuck one holds no worker)
    common::assert_few_stand_ins(&got, "with eight consumers");
    // every reading consumer got every sample (the stuck ones lose their
    // own oldest samples only)
    for (k, (_, out)) in kids.iter_mut().enumerate().take(5) {
        let line = wait_line(out, "");
        let v: Vec<u64> = line
            .split(' ')
            .map(|x| x.parse().expect("number"))
            .collect();
        assert_eq!(v, vec![n, 0, 0], "consumer {k}: messages gaps duplicates");
    }
    assert!(rates.len() > 20, "{} health reports", rates.len());
    let mut sorted: Vec<f64> = rates.iter().map(|r| r.1).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    eprintln!(
        "rate from rlg/health: median {median:.1}, min {:.1}, max {:.1} Hz over {} reports; run took {elapsed:.1} s",
        sorted[0],
        sorted[sorted.len() - 1],
        rates.len()
    );
    // per 100 ms period, ~200 samples: the stuck and killed consumers never
    // held fusion back. docs/faults.md states these bounds: the median
    // period within 1 % of 2000 Hz, every period within 25 % besides one
    // hiccup of the VM (consecutive periods: a delayed pass shifts one
    // period's count into the next, a stall empties several), and none of
    // those in the second after the kill
    assert!(
        (1980.0..=2020.0).contains(&median),
        "median rate {median} Hz"
    );
    let off = |r: &(u64, f64)| !(1500.0..2500.0).contains(&r.1);
    let shown: Vec<f64> = rates.iter().filter(|r| off(r)).map(|r| r.1).collect();
    assert!(
        common::stretches(rates.iter().map(off)).len() <= 1,
        "periods off 2000 Hz by more than 25 %: {shown:?}"
    );
    let kill = killed.expect("a consumer was killed");
    for &(t_ns, hz) in rates.iter().filter(|r| off(r)) {
        let after_kill = t_ns.saturating_sub(kill);
        assert!(
            t_ns < kill || after_kill > 1_000_000_000,
            "{hz} Hz in the period {:.2} s after the kill",
            after_kill as f64 / 1e9
        );
    }
    drop(daemon);
}
