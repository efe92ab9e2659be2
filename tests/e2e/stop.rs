//! SIGTERM to a worker or to fusion under load: the stage exits cleanly
//! within a second wherever the signal lands (in its wait, in its step, or
//! between the two: its loop reads the stop flag before every wait).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{self, prefix, wait_exit, watchdog, Guard};
use rlg_ipc::{Inbox, IpcContext, AXIS, RATE};

/// `rlgd <args>` on prefix `p`, its log discarded.
fn stage(p: &str, args: &[&str]) -> Guard {
    Guard(
        Command::new(env!("CARGO_BIN_EXE_rlgd"))
            .args(args)
            .env("RLGD_IOX2_PREFIX", p)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("rlgd stage"),
    )
}

/// Waits until `n` messages arrived on `inbox` (false: not within 20 s).
fn flowing<T: rlg_ipc::Payload>(inbox: &Inbox<T>, n: usize) -> bool {
    let (t, mut got) = (Instant::now(), 0);
    while got < n && t.elapsed() < Duration::from_secs(20) {
        inbox.wait(Duration::from_millis(20)).expect("wait");
        while inbox.receive().expect("receive").is_some() {
            got += 1;
        }
    }
    got >= n
}

#[test]
fn a_worker_or_fusion_under_load_exits_within_a_second_of_sigterm() {
    let _s = common::turn();
    let _w = watchdog(Duration::from_secs(150));
    let p = prefix("term");
    let node = IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-term")
        .expect("node");
    let rate = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let axis_x = Inbox::open(&node, &AXIS[0], 256).expect("rlg/axis/x");
    // the simulated gyro at 2 kHz and the workers of y and z keep the
    // victims busy: fusion wakes at each of their batches
    let _driver = stage(&p, &["driver"]);
    let _workers = ["y", "z"].map(|a| stage(&p, &["estimator", "--axis", a]));
    for round in 0..4u64 {
        for victim in [&["fusion"][..], &["estimator", "--axis", "x"][..]] {
            let fusion = victim[0] == "fusion";
            while rate.receive().expect("drain").is_some() {}
            while axis_x.receive().expect("drain").is_some() {}
            let mut g = stage(&p, victim);
            let up = if fusion {
                flowing(&rate, 200)
            } else {
                flowing(&axis_x, 200)
            };
            assert!(up, "{victim:?} publishes");
            // the signal lands at another point of the loop each round
            std::thread::sleep(Duration::from_micros(1700 * round));
            let t = Instant::now();
            // SAFETY: signalling this test's child.
            unsafe { libc::kill(g.0.id() as libc::pid_t, libc::SIGTERM) };
            let status = wait_exit(&mut g.0, Duration::from_secs(3));
            let dt = t.elapsed();
            let status = status.unwrap_or_else(|| panic!("{victim:?} ignored SIGTERM"));
            assert!(status.success(), "{victim:?}: {status}");
            assert!(dt < Duration::from_secs(1), "{victim:?} took {dt:?}");
            eprintln!("round {round}: {victim:?} exited {dt:?} after SIGTERM");
        }
    }
}

/// True while `pid` runs (gone or a zombie waiting for its reaper: false).
fn alive(pid: i32) -> bool {
    procfs::process::Process::new(pid)
        .and_then(|p| p.stat())
        .is_ok_and(|s| s.state != 'Z' && s.state != 'X')
}

#[test]
fn the_stages_of_a_killed_supervisor_shut_down() {
    let _s = common::turn();
    let _w = watchdog(Duration::from_secs(60));
    let p = prefix("orphan");
    let (_d, mut g) = common::spawn_run(&p, 30.0, rlg_config::EMBEDDED_DEFAULT);
    let sup = g.0.id();
    let t = Instant::now();
    let mut stages = Vec::new();
    while stages.len() < 5 && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
        stages = common::child_pids(sup, &[]);
    }
    assert_eq!(stages.len(), 5, "five stages: {stages:?}");
    // SAFETY: signalling this test's own child.
    unsafe { libc::kill(sup as i32, libc::SIGKILL) };
    let _ = g.0.wait();
    // each stage's parent-death signal is SIGTERM: it stops on its own
    let t = Instant::now();
    while stages.iter().any(|&s| alive(s)) && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let left: Vec<_> = stages.iter().filter(|&&s| alive(s)).collect();
    eprintln!(
        "stages {stages:?} after the supervisor's kill -9: {} left after {:.2} s",
        left.len(),
        t.elapsed().as_secs_f64()
    );
    for &&s in &left {
        // SAFETY: an orphan of this test's pipeline (a failing run).
        unsafe { libc::kill(s, libc::SIGKILL) };
    }
    assert!(left.is_empty(), "orphaned stages still running: {left:?}");
}

#[test]
fn a_stage_whose_supervisor_is_already_gone_does_not_start() {
    // RLGD_SUPERVISOR_PID names a process that is not the parent: the
    // supervisor died between the fork and the stage's prctl
    let o = Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(["fusion"])
        .env("RLGD_SUPERVISOR_PID", "1")
        .env("RLGD_IOX2_PREFIX", prefix("gone"))
        .output()
        .expect("rlgd fusion");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("the supervisor (pid 1) is gone"), "{err}");
}
