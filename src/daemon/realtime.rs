//! The daemon's clocks and real-time plumbing, shared by every stage:
//! CLOCK_MONOTONIC (the clock of every `t_ns` on the wire), absolute-deadline
//! sleeps and spins, the SIGINT/SIGTERM stop flag, and the
//! `[realtime.<stage>]` settings (SCHED_FIFO, CPU pinning, mlockall). The
//! loop of the consuming stages is [`event_loop`](super::stages::event_loop).

/// CLOCK_MONOTONIC now, ns (the clock of every `t_ns` on the wire; it lives
/// in `rlg-ipc` so that monitors read the same clock).
pub use rlg_ipc::monotonic_ns;

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (absolute deadline; returns
/// at once if it already passed: a late `clock_nanosleep` still costs ~30 us
/// on this VM).
pub fn sleep_until_ns(t_ns: u64) {
    if monotonic_ns() >= t_ns {
        return;
    }
    use nix::time::{clock_nanosleep, ClockId, ClockNanosleepFlags};
    let ts = nix::sys::time::TimeSpec::from_duration(std::time::Duration::from_nanos(t_ns));
    while let Err(nix::errno::Errno::EINTR) = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &ts,
    ) {}
}

/// Waits until CLOCK_MONOTONIC reaches `t_ns`: sleeping (absolute
/// deadline), or with `spin` polling the clock, yielding the CPU between
/// polls (no timer wake-up latency; for isolated cores).
pub fn wait_until_ns(t_ns: u64, spin: bool) {
    if !spin {
        return sleep_until_ns(t_ns);
    }
    while monotonic_ns() < t_ns {
        std::thread::yield_now();
    }
}

/// A flag set by SIGINT or SIGTERM (its handler does nothing else). A
/// loop reads it before every wait: a signal that arrives while it is not
/// blocked ends no wait.
pub fn stop_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&stop))
            .map_err(|e| anyhow::anyhow!("signal handler: {e}"))?;
    }
    Ok(stop)
}

/// The idle step of a busy-polling loop: yield the CPU (returns at once when
/// nothing else is runnable on it).
#[inline]
pub fn spin_idle() {
    std::thread::yield_now();
}

/// Applies a stage's real-time settings (`[realtime.<stage>]`): SCHED_FIFO
/// priority, CPU affinity, mlockall. Each one that the system refuses (no
/// CAP_SYS_NICE, RLIMIT_MEMLOCK, ...) is logged as a warning and the stage
/// goes on without it; returns what was applied.
pub fn apply_realtime(stage: &str, rt: &rlg_config::Realtime) -> Vec<&'static str> {
    let mut applied = Vec::new();
    if !rt.cpus.is_empty() {
        let mut set = nix::sched::CpuSet::new();
        for &c in &rt.cpus {
            // indices >= CPU_SETSIZE are skipped: an empty set is the kernel's to refuse
            let _ = set.set(c);
        }
        match nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set) {
            Ok(()) => applied.push("affinity"),
            Err(error) => {
                tracing::warn!(stage, cpus = ?rt.cpus, %error, "CPU affinity not applied; continuing")
            }
        }
    }
    if let Some(p) = rt.priority {
        // the calling thread (a stage is one thread; threads it starts
        // later inherit the policy): sched_setscheduler(0, SCHED_FIFO, p)
        use thread_priority::{
            set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
            ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        };
        // the config keeps p in 1..=99 (rlg-config)
        let r = u8::try_from(p)
            .map_err(|_| thread_priority::Error::Priority("outside 1..=99"))
            .and_then(|p| {
                ThreadPriorityValue::try_from(p)
                    .map_err(|_| thread_priority::Error::Priority("outside 1..=99"))
            })
            .and_then(|v| {
                set_thread_priority_and_policy(
                    thread_native_id(),
                    ThreadPriority::Crossplatform(v),
                    ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
                )
            });
        match r {
            Ok(()) => applied.push("sched_fifo"),
            Err(error) => tracing::warn!(
                stage,
                priority = p,
                ?error,
                "SCHED_FIFO not permitted; continuing with the default scheduler"
            ),
        }
    }
    if rt.mlockall {
        use nix::sys::mman::{mlockall, MlockAllFlags};
        match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            Ok(()) => applied.push("mlockall"),
            Err(error) => {
                tracing::warn!(stage, %error, "mlockall not permitted; continuing unlocked")
            }
        }
    }
    if !applied.is_empty() {
        tracing::info!(stage, ?applied, "real-time settings applied");
    }
    applied
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affinity_is_applied_and_refusals_do_not_fail() {
        let rt = rlg_config::Realtime {
            priority: None,
            cpus: vec![0],
            ..Default::default()
        };
        assert_eq!(apply_realtime("test", &rt), vec!["affinity"]);
        // an impossible CPU set is refused by the kernel: warning, no panic
        let rt = rlg_config::Realtime {
            priority: None,
            cpus: vec![1000],
            ..Default::default()
        };
        assert!(apply_realtime("test", &rt).is_empty());
    }

    #[test]
    fn deadline_sleep_returns_at_once_when_late() {
        let t = monotonic_ns();
        sleep_until_ns(t.saturating_sub(1_000_000));
        sleep_until_ns(monotonic_ns() + 2_000_000);
        assert!(monotonic_ns() >= t + 2_000_000);
    }
}
