//! The daemon's stages, each its own process (DESIGN.md, ICD §7):
//!
//! ```text
//!  sim | csv | candump ──▶ driver ──rlg/raw──▶ estimator x ──rlg/axis/x──▶ fusion ──rlg/rate──▶ subscribers
//!                                     ├──────▶ estimator y ──rlg/axis/y──▶   │
//!                                     └──────▶ estimator z ──rlg/axis/z──▶   │
//! ```
//!
//! Every arrow is an iceoryx2 publish-subscribe service with an event service
//! of the same name; every stage sleeps in a WaitSet until data arrives. The
//! supervisor (`rlgd run`) starts, restarts and stops them.

pub mod driver;
pub mod fusion;
pub mod supervisor;
pub mod worker;

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (absolute deadline; returns
/// at once if it already passed: a late `clock_nanosleep` still costs ~30 us
/// on this VM).
pub fn sleep_until_ns(t_ns: u64) {
    if monotonic_ns() >= t_ns {
        return;
    }
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: a valid absolute timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}
