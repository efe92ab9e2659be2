//! The daemon's clocks and real-time plumbing, shared by every stage:
//! CLOCK_MONOTONIC (the clock of every `t_ns` on the wire), absolute-deadline
//! sleeps and spins, the SIGINT/SIGTERM stop flag, the WaitSet loop, and the
//! `[realtime.<stage>]` settings (SCHED_FIFO, CPU pinning, mlockall).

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

/// A flag set by SIGINT or SIGTERM (for loops that do not sleep in a WaitSet).
pub fn stop_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&stop))
            .map_err(|e| anyhow::anyhow!("signal handler: {e}"))?;
    }
    Ok(stop)
}

/// Runs `waitset` until `stop` is set (SIGINT/SIGTERM, see [`stop_flag`]) or
/// the callback asks to stop. The WaitSet must be built with signal
/// handling disabled: an interrupted wait (a signal, or a `SIGSTOP`/`SIGCONT`
/// pair, which makes `epoll_wait` fail with EINTR) is resumed unless `stop`
/// is set, so a stalled and continued stage carries on.
pub fn run_waitset<F>(
    waitset: &iceoryx2::prelude::WaitSet<iceoryx2::prelude::ipc::Service>,
    stop: &std::sync::atomic::AtomicBool,
    mut callback: F,
) -> anyhow::Result<iceoryx2::waitset::WaitSetRunResult>
where
    F: FnMut(
        iceoryx2::prelude::WaitSetAttachmentId<iceoryx2::prelude::ipc::Service>,
    ) -> iceoryx2::prelude::CallbackProgression,
{
    use iceoryx2::waitset::WaitSetRunResult;
    loop {
        let r = waitset
            .wait_and_process(&mut callback)
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        let stopping = stop.load(std::sync::atomic::Ordering::Relaxed);
        match r {
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest if !stopping => {
                continue
            }
            other => return Ok(other),
        }
    }
}

/// A WaitSet for [`run_waitset`] (iceoryx2's signal handling disabled).
pub fn waitset() -> anyhow::Result<iceoryx2::prelude::WaitSet<iceoryx2::prelude::ipc::Service>> {
    use iceoryx2::prelude::*;
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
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
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: plain syscall on the calling process with a valid sched_param.
        // Kept `unsafe`: neither nix (0.31) nor rustix (1.1, `not_implemented`)
        // wraps sched_setscheduler.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            applied.push("sched_fifo");
        } else {
            tracing::warn!(stage, priority = p, error = %std::io::Error::last_os_error(), "SCHED_FIFO not permitted; continuing with the default scheduler");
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
