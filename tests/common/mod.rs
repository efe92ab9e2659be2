//! Helpers shared by the process tests.
#![allow(dead_code)]

use std::process::Child;
use std::time::{Duration, Instant};

/// A child stopped with SIGTERM when dropped (an ordered shutdown of the
/// pipeline's stages), killed after 5 s.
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

/// Aborts the test process if it is still running after `limit`.
pub fn watchdog(limit: Duration) {
    std::thread::spawn(move || {
        std::thread::sleep(limit);
        eprintln!("watchdog: test hung for {limit:?}, aborting");
        std::process::abort();
    });
}
