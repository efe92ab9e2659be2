//! Helpers of the multi-process tests: a guard that stops a child, a
//! watchdog, isolated iceoryx2 prefixes, collecting `rlg/rate`.

#![allow(dead_code)] // each test binary uses its own part

use std::process::Child;
use std::time::{Duration, Instant};

use rlg_ipc::{Inbox, StrippedRate};

/// A child process, stopped (SIGTERM, then SIGKILL after 5 s) when dropped.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Aborts the test process after `limit` (a hung run fails instead of hanging CI).
pub fn watchdog(limit: Duration) {
    std::thread::spawn(move || {
        std::thread::sleep(limit);
        eprintln!("watchdog: test hung for {limit:?}, aborting");
        std::process::abort();
    });
}

/// An iceoryx2 prefix of this test process and `tag` (`RLGD_IOX2_PREFIX`).
pub fn prefix(tag: &str) -> String {
    format!("rlgdt{}{tag}_", std::process::id())
}

/// Collects `rlg/rate` until `n` messages arrived or the child exited.
pub fn collect(
    inbox: &Inbox<StrippedRate>,
    child: &mut Child,
    n: usize,
    limit: Duration,
) -> Vec<StrippedRate> {
    collect_with(inbox, child, n, limit, || {})
}

/// [`collect`], calling `tick` at every wake-up and once more at the end
/// (to drain other subscriptions while the publishers live: what a stopped
/// publisher had sent is gone with it).
pub fn collect_with(
    inbox: &Inbox<StrippedRate>,
    child: &mut Child,
    n: usize,
    limit: Duration,
    mut tick: impl FnMut(),
) -> Vec<StrippedRate> {
    let mut out = Vec::with_capacity(n);
    let t = Instant::now();
    while out.len() < n && t.elapsed() < limit {
        inbox.wait(Duration::from_millis(20));
        while let Some(m) = inbox.receive().expect("receive") {
            out.push(m);
        }
        tick();
        if let Ok(Some(_)) = child.try_wait() {
            // drain what fusion published before stopping
            while let Some(m) = inbox.receive().expect("receive") {
                out.push(m);
            }
            break;
        }
    }
    tick();
    out
}
