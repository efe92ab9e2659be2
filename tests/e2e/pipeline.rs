//! The daemon end to end: `rlgd run` as real processes over real iceoryx2
//! shared memory, checked by a subscriber in this test process.
//!
//! * `run_on_the_simulator_matches_truth`: one message per sample,
//!   contiguous `seq`, valid bits after convergence, integrated angle within
//!   the same bound as `rlgd strip` against the simulator's truth;
//! * `replayed_recording_matches_rlgd_strip`: a recording replayed at its
//!   recorded pace through the pipeline gives exactly what `rlgd strip`
//!   gives, bit for bit.
//!
//! Each test uses its own iceoryx2 prefix; a watchdog aborts a hung run.

use crate::common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{child_pids, collect, iox2_leftovers, prefix, spawn_run, wait_exit, watchdog, Guard};

use gyro_sim::{Scenario, Simulator};
use rlg_ipc::{Inbox, StrippedRate, HEALTH, RATE};

#[test]
fn run_on_the_simulator_matches_truth() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    let p = prefix("a");
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-subscriber")
        .expect("node");
    let inbox = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let health = Inbox::open(&node, &HEALTH, 64).expect("rlg/health");
    let secs = 12.0;
    // the shipped defaults
    let (_d, mut g) = spawn_run(&p, secs, rlg_config::EMBEDDED_DEFAULT);
    let n = (secs * 2000.0) as usize;
    let msgs = collect(&inbox, &mut g.0, n, Duration::from_secs(60));
    assert_eq!(msgs.len(), n, "one message per sample");
    common::assert_few_stand_ins(&msgs, "run on the simulator");
    for (k, m) in msgs.iter().enumerate() {
        assert_eq!(m.seq, k as u64, "contiguous seq");
        assert_eq!(m.span, 1);
    }
    // truth of the same simulated gyro (demo preset, seed 1, 2 kHz)
    let mut sc = Scenario::Demo.config(1);
    sc.drift_horizon_s = Some(sc.duration_s);
    sc.duration_s = secs;
    let w = [1.5, 1.5, 1.2].map(|a: f64| a * std::f64::consts::PI / 648_000.0);
    let mut sum = [0.0f64; 3];
    let mut worst = [0.0f64; 3];
    for ((_, t), m) in Simulator::new(&sc).expect("sim").zip(&msgs) {
        assert_eq!(t.seq, m.seq);
        for a in 0..3 {
            sum[a] += m.dtheta_rad[a];
            if t.t_s > 5.0 {
                // a stood-in axis says so (not valid); the others are valid
                assert!(
                    m.valid & (1 << a) != 0 || common::stood_in(m),
                    "axis {a} valid after convergence (t {})",
                    t.t_s
                );
                worst[a] = worst[a].max(((sum[a] - t.case_angle_rad[a]) / w[a]).abs());
            }
        }
    }
    eprintln!("integrated angle vs truth, max pulses: {worst:?}");
    // rlg/health at ~10 Hz: the buffer holds the last 64 (6.4 s)
    let mut hs = Vec::new();
    while let Some(h) = health.receive().expect("health") {
        hs.push(h);
    }
    assert!(hs.len() >= 50, "health messages: {}", hs.len());
    let last = hs
        .iter()
        .rev()
        .find(|h| h.published > 0)
        .expect("a health message with traffic");
    let truth_end = Simulator::new(&sc).expect("sim").last().expect("samples").1;
    for a in 0..3 {
        assert_eq!(last.axes[a].valid, 1, "axis {a} healthy");
        let k_err = (last.axes[a].k_gain / truth_end.k[a] - 1.0).abs();
        assert!(
            k_err < 2e-3,
            "axis {a}: K {} vs truth {}",
            last.axes[a].k_gain,
            truth_end.k[a]
        );
    }
    for a in 0..3 {
        assert!(worst[a] < 3.0, "axis {a}: {} pulses", worst[a]);
    }
}

#[test]
fn replayed_recording_matches_rlgd_strip() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    let d = tempfile::tempdir().expect("tmp");
    let rec = d.path().join("rec");
    let bin = env!("CARGO_BIN_EXE_rlgd");
    let ok = Command::new(bin)
        .args([
            "sim",
            "--scenario",
            "maneuver",
            "--duration",
            "8",
            "--seed",
            "4",
            "-q",
            "--out",
            rec.to_str().unwrap(),
        ])
        .status()
        .expect("sim");
    assert!(ok.success());
    let cfg = rec.join("config.toml");
    let raw = rec.join("raw.csv");
    let stripped = d.path().join("s.csv");
    let ok = Command::new(bin)
        .args([
            "strip",
            "-q",
            "--config",
            cfg.to_str().unwrap(),
            "--input",
            raw.to_str().unwrap(),
            "--output",
        ])
        .arg(&stripped)
        .status()
        .expect("strip");
    assert!(ok.success());
    let p = prefix("b");
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-subscriber-b")
        .expect("node");
    let inbox = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let child = Command::new(bin)
        .args([
            "run",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--input",
            raw.to_str().unwrap(),
        ])
        .env("RLGD_IOX2_PREFIX", &p)
        .stdout(Stdio::null())
        .spawn()
        .expect("rlgd run");
    let mut g = Guard(child);
    let msgs = collect(&inbox, &mut g.0, 16_000, Duration::from_secs(60));
    let text = std::fs::read_to_string(&stripped).expect("stripped csv");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(msgs.len(), rows.len(), "one message per recorded sample");
    common::assert_few_stand_ins(&msgs, "replay");
    for (m, r) in msgs.iter().zip(&rows) {
        assert_eq!(m.seq, r[0] as u64);
        if common::stood_in(m) {
            // fusion stripped an axis itself (its worker was late): valid
            // only where strip's worker was
            assert_eq!(m.valid & !(r[5] as u16), 0, "seq {}: valid", m.seq);
            continue;
        }
        for a in 0..3 {
            assert_eq!(
                m.dtheta_rad[a].to_bits(),
                r[2 + a].to_bits(),
                "seq {} axis {a}: bit for bit",
                m.seq
            );
        }
        assert_eq!(u64::from(m.valid), r[5] as u64, "seq {}: valid", m.seq);
    }
}

/// A fault done to the running pipeline at `at_s` into the run.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    /// `kill -9` of the axis-y worker.
    KillWorkerY,
    /// `kill -STOP` of the axis-z worker, `kill -CONT` this much later (s).
    StallWorkerZ(f64),
    /// `kill -9` of the driver.
    KillDriver,
    /// `kill -9` of fusion.
    KillFusion,
    /// `kill -STOP` of every stage (as a VM freeze), `kill -CONT` this much
    /// later (s).
    FreezeAll(f64),
}

impl Fault {
    /// The command-line words that find the victim among the children.
    fn victim(self) -> &'static [&'static str] {
        match self {
            Fault::KillWorkerY => &["estimator", "y"],
            Fault::StallWorkerZ(_) => &["estimator", "z"],
            Fault::KillDriver => &["driver"],
            Fault::KillFusion => &["fusion"],
            Fault::FreezeAll(_) => &[],
        }
    }

    /// Its victim's index in `rlg_ipc::STAGE_NAMES` (`usize::MAX`: every
    /// stage's, none restarted).
    fn stage(self) -> usize {
        match self {
            Fault::KillFusion => 0,
            Fault::KillWorkerY => 2,
            Fault::StallWorkerZ(_) => 3,
            Fault::KillDriver => 4,
            Fault::FreezeAll(_) => usize::MAX,
        }
    }

    /// The axis stood in for (a worker fault).
    fn axis(self) -> Option<usize> {
        match self {
            Fault::KillWorkerY => Some(1),
            Fault::StallWorkerZ(_) => Some(2),
            _ => None,
        }
    }
}

fn run_with_fault(fault: Fault, at_s: f64, tag: &str) {
    let _watchdog = watchdog(Duration::from_secs(150));
    let p = prefix(tag);
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-subscriber-f")
        .expect("node");
    let inbox = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let health = Inbox::open(&node, &HEALTH, 64).expect("rlg/health");
    let stages = Inbox::open(&node, &rlg_ipc::STAGES, 64).expect("rlg/stages");
    let secs = 16.0;
    // the default deadline (100 ms at 2 kHz: the backlog then released
    // fits this subscriber's 256-sample buffer)
    let (_d, mut g) = spawn_run(&p, secs, rlg_config::EMBEDDED_DEFAULT);
    let sup = g.0.id();
    let n = (secs * 2000.0) as u64;
    let mut msgs: Vec<StrippedRate> = Vec::with_capacity(n as usize);
    let t0 = Instant::now();
    let mut done = false;
    // the first sample period not yet published when the fault was done
    let mut faulted_at = 0u64;
    let covered = |msgs: &[StrippedRate]| msgs.last().map(|m| m.seq + 1).unwrap_or(0);
    // health and stages are read as they come: a killed fusion's buffered
    // health messages vanish with its shared memory
    let mut newest_health = None;
    let mut views = Vec::new();
    while covered(&msgs) < n && t0.elapsed() < Duration::from_secs(90) {
        inbox.wait(Duration::from_millis(20)).expect("wait");
        while let Some(m) = inbox.receive().expect("receive") {
            msgs.push(m);
        }
        while let Some(h) = health.receive().expect("health") {
            newest_health = Some(h);
        }
        while let Some(v) = stages.receive().expect("stages") {
            views.push(v);
        }
        let t_run = covered(&msgs) as f64 / 2000.0;
        if !done && t_run >= at_s {
            done = true;
            faulted_at = covered(&msgs);
            let sig = match fault {
                Fault::StallWorkerZ(_) | Fault::FreezeAll(_) => libc::SIGSTOP,
                _ => libc::SIGKILL,
            };
            // the shutdown check below sees the running pipeline's files
            assert!(iox2_leftovers(&p).len() > 20, "{:?}", iox2_leftovers(&p));
            let pids = child_pids(sup, fault.victim());
            let want = if matches!(fault, Fault::FreezeAll(_)) {
                5
            } else {
                1
            };
            assert_eq!(pids.len(), want, "processes {:?}: {pids:?}", fault.victim());
            eprintln!("{fault:?} at {t_run:.2} s of samples: pids {pids:?}");
            if fault == Fault::KillWorkerY {
                // a kill -9 alone races the deadline: the supervisor has a
                // worker back in 80-200 ms (20 ms back-off, start, warm
                // start from rlg/health), around `late_ms` (100 ms), so a
                // stand-in would happen in some runs only. The worker is
                // stopped until fusion stands in for it, then killed: the
                // stand-in, the restart and the hand-back happen every run
                // SAFETY: signalling a process of this test's pipeline.
                unsafe { libc::kill(pids[0], libc::SIGSTOP) };
                let c = Instant::now() + Duration::from_secs(5);
                while Instant::now() < c && !msgs.iter().rev().take(512).any(common::stood_in) {
                    inbox.wait(Duration::from_millis(20)).expect("wait");
                    while let Some(m) = inbox.receive().expect("receive") {
                        msgs.push(m);
                    }
                }
            }
            for &pid in &pids {
                // SAFETY: signalling a process of this test's pipeline.
                unsafe { libc::kill(pid, sig) };
            }
            if let Fault::StallWorkerZ(d) | Fault::FreezeAll(d) = fault {
                let c = Instant::now() + Duration::from_secs_f64(d);
                while Instant::now() < c {
                    inbox.wait(Duration::from_millis(20)).expect("wait");
                    while let Some(m) = inbox.receive().expect("receive") {
                        msgs.push(m);
                    }
                }
                for &pid in &pids {
                    // SAFETY: as above.
                    unsafe { libc::kill(pid, libc::SIGCONT) };
                }
            }
        }
        if let Ok(Some(_)) = g.0.try_wait() {
            while let Some(m) = inbox.receive().expect("receive") {
                msgs.push(m);
            }
            break;
        }
    }
    // every sample period covered exactly once: seq advances by span
    assert_eq!(covered(&msgs), n, "the run's last sample arrived");
    // a killed fusion's samples this subscriber had not read yet vanish with
    // its shared memory: its successor republishes the last REPUBLISH before
    // the supervisor's last one, flagged REPEAT and otherwise unchanged
    // (docs/icd.md, Extensions); this subscriber keeps those it never received
    let mut deduped: Vec<StrippedRate> = Vec::with_capacity(msgs.len());
    let mut repeats = 0;
    for m in msgs {
        if m.rate_flags().contains(rlg_ipc::RateFlags::REPEAT) {
            assert_eq!(fault, Fault::KillFusion, "repeated seq {}", m.seq);
            if repeats == 0 {
                let had = deduped.last().map(|d| d.seq);
                eprintln!("first repeat: seq {} (this subscriber had {had:?})", m.seq);
            }
            repeats += 1;
        }
        match deduped.iter().rev().find(|d| d.seq == m.seq) {
            Some(d) => {
                assert_eq!(fault, Fault::KillFusion, "repeated seq {}", m.seq);
                let unflagged = StrippedRate {
                    flags: m.flags & !rlg_ipc::RateFlags::REPEAT.bits(),
                    ..m
                };
                assert_eq!(*d, unflagged, "a repeated sample is the same sample");
            }
            None => deduped.push(m),
        }
    }
    if fault == Fault::KillFusion {
        eprintln!("{repeats} samples republished");
        assert!(
            repeats > 0,
            "the successor republished its predecessor's last samples"
        );
    }
    let msgs = deduped;
    let mut next = 0u64;
    for m in &msgs {
        assert_eq!(
            m.seq + 1,
            next + u64::from(m.span),
            "seq {} covers the periods since the last",
            m.seq
        );
        assert!(
            !m.rate_flags().contains(rlg_ipc::RateFlags::GAP),
            "seq {}: no pulses lost",
            m.seq
        );
        next = m.seq + 1;
    }
    let merged: Vec<(u64, u32)> = msgs
        .iter()
        .filter(|m| m.span > 1)
        .map(|m| (m.seq, m.span))
        .collect();
    eprintln!(
        "{} messages; samples covering several periods (seq, span): {merged:?}",
        msgs.len()
    );
    // (first, last) of the stand-ins on the faulted axis, and the samples
    // stood in for elsewhere
    let mut fault_stretch = None;
    let mut others = 0;
    match fault.axis() {
        Some(axis) => {
            assert!(merged.is_empty(), "a worker fault merges no samples");
            // (so a message's index is its seq) the fault's stretch: the
            // first that ends after the fault
            let stretches = common::StandIns::of(&msgs).stretches;
            let &(first, last) = stretches
                .iter()
                .find(|s| s.1 >= faulted_at)
                .expect("stood in after the fault");
            let (first, last) = (first as usize, last as usize);
            fault_stretch = Some((first, last));
            eprintln!(
                "stood in for {} samples, seq {first}..={last} ({:.2} s)",
                last - first + 1,
                (last - first + 1) as f64 / 2000.0
            );
            for m in &msgs[first..=last] {
                assert_eq!(m.valid & (1 << axis), 0, "stood-in axis not valid");
                assert_eq!(m.valid | (1 << axis), 0b111, "the other axes valid");
            }
            // elsewhere, what a run without a fault may have (a stall of the
            // VM on another stage is no part of the fault)
            let rest: Vec<StrippedRate> = msgs[..first]
                .iter()
                .chain(&msgs[last + 1..])
                .copied()
                .collect();
            others =
                common::assert_few_stand_ins(&rest, &format!("{fault:?}, besides its stretch"));
            // valid again within one window (0.25 s) of the worker's return
            for m in &msgs[last + 1..] {
                assert!(
                    m.valid == 0b111 || common::stood_in(m),
                    "seq {}: valid after the hand-back",
                    m.seq
                );
            }
        }
        None => {
            common::assert_few_stand_ins(&msgs, &format!("{fault:?}"));
            if let Fault::FreezeAll(d) = fault {
                // lateness counts from a raw sample's arrival at fusion
                // (docs/daemon.md): after a freeze the driver's backlog and
                // the workers' output arrive together, so none of the
                // samples of the freeze or the catch-up after it is stood in
                let catch_up = faulted_at..faulted_at + ((d + 0.5) * 2000.0) as u64;
                let stood = msgs
                    .iter()
                    .filter(|m| catch_up.contains(&m.seq) && common::stood_in(m))
                    .count();
                assert_eq!(stood, 0, "stood in for after the freeze, seq {catch_up:?}");
            }
            assert_eq!(
                msgs.last().map(|m| m.valid),
                Some(0b111),
                "valid at the end"
            );
            match fault {
                // no driver for a while: its successor's first sample covers the gap
                Fault::KillDriver => assert_eq!(merged.len(), 1, "{merged:?}"),
                // fusion's successor publishes the missed samples from the
                // history; a frozen driver publishes its backlog sample by sample
                _ => assert!(merged.is_empty(), "{merged:?}"),
            }
        }
    }
    let mut sc = Scenario::Demo.config(1);
    sc.drift_horizon_s = Some(sc.duration_s);
    sc.duration_s = secs;
    let w = [1.5, 1.5, 1.2].map(|a: f64| a * std::f64::consts::PI / 648_000.0);
    // a dead driver's gap reaches the estimator as one sample of latched
    // counters covering 0.08-0.2 s; it is split into per-period rows from
    // the model, pulses kept. How the dither moved inside the gap is not
    // observable, so while the axis is not valid after it (two windows and
    // 0.4 s, `span_heal_periods`) the error
    // moves by up to ~12 pulses and returns (crates/estimator
    // `update_split`, tests/integration/longspan.rs); outside that stretch
    // the usual bound holds, and the run ends where a run without the gap
    // would
    let heal = rlg_config::Config::embedded_default().estimators[0].span_heal_periods() as u64;
    let transient = merged.first().map(|&(seq, _)| seq..=seq + heal);
    let in_transient = |seq: u64| transient.as_ref().is_some_and(|r| r.contains(&seq));
    let mut sum = [0.0f64; 3];
    let mut worst = [0.0f64; 3];
    let mut worst_transient = [0.0f64; 3];
    let mut valid_in_transient = [0u64; 3];
    let mut last = [0.0f64; 3];
    let mut it = msgs.iter().peekable();
    for (_, t) in Simulator::new(&sc).expect("sim") {
        // the truth at the end of each message's periods
        let Some(m) = it.next_if(|m| m.seq == t.seq) else {
            continue;
        };
        for a in 0..3 {
            sum[a] += m.dtheta_rad[a];
            let e = (sum[a] - t.case_angle_rad[a]) / w[a];
            last[a] = e;
            if t.t_s > 5.0 {
                if in_transient(m.seq) {
                    worst_transient[a] = worst_transient[a].max(e.abs());
                    valid_in_transient[a] += u64::from(m.valid & (1 << a) != 0);
                } else {
                    worst[a] = worst[a].max(e.abs());
                }
            }
        }
    }
    assert!(it.next().is_none(), "every message matched the truth's seq");
    eprintln!(
        "integrated angle vs truth, max pulses: {worst:?}; while not valid after a latched gap: {worst_transient:?}; at the end: {last:?}"
    );
    for a in 0..3 {
        assert!(worst[a] < 3.0, "axis {a}: {} pulses", worst[a]);
        assert!(last[a].abs() < 3.0, "axis {a}: ends {} pulses off", last[a]);
        // the dither's motion inside a latched span is not observable:
        // until the axis is valid again the integrated error moves (by up to 12.1
        // pulses for 0.2-1 s spans in rlg-estimator's tests/integration/longspan.rs,
        // whose seeds pin it; here the restart's span and the dither's
        // wander vary from run to run: 2.4-17.4 pulses measured over 7
        // runs), and heals. What a consumer relies on is the valid bit: no
        // sample of that stretch says valid (reason gap on rlg/health)
        let long = merged
            .first()
            .is_some_and(|&(_, span)| span > rlg_estimator::SPAN_VALID_MAX);
        if long {
            assert_eq!(
                valid_in_transient[a], 0,
                "axis {a}: samples flagged valid within span_heal_periods of a latched span of more than {} periods",
                rlg_estimator::SPAN_VALID_MAX
            );
        }
    }
    while let Some(h) = health.receive().expect("health") {
        newest_health = Some(h);
    }
    let h = newest_health.expect("health");
    eprintln!(
        "health: restarts {}, stand-ins {}, stand-in samples {:?}, integrity {:?}",
        h.restarts,
        h.stand_ins,
        h.axes.map(|a| a.stand_in_samples),
        h.axes.map(|a| a.integrity_pulses)
    );
    if let (Some(axis), Some((first, last))) = (fault.axis(), fault_stretch) {
        let stood = (last - first + 1) as u64;
        match others {
            0 => assert_eq!(h.axes[axis].stand_in_samples, stood),
            _ => assert!(h.axes[axis].stand_in_samples >= stood),
        }
    }
    for a in 0..3 {
        assert!(
            h.axes[a].integrity_pulses.abs() < 3.0,
            "axis {a}: stripped-trapped {}",
            h.axes[a].integrity_pulses
        );
    }
    // rlg/stages (1 Hz): every stage up, the victim restarted once (a
    // stalled worker is not restarted)
    while let Some(v) = stages.receive().expect("stages") {
        views.push(v);
    }
    let v = views
        .iter()
        .rev()
        .find(|v| v.stages.iter().all(|s| s.up == 1))
        .expect("a stages message with every stage up");
    eprintln!(
        "stages: {:?}",
        v.stages.map(|s| (s.pid, s.restarts, s.cpu_pct, s.rss_kib))
    );
    for (k, s) in v.stages.iter().enumerate() {
        let killed = k == fault.stage() && !matches!(fault, Fault::StallWorkerZ(_));
        assert_eq!(
            s.restarts,
            u32::from(killed),
            "{}: restarts",
            rlg_ipc::STAGE_NAMES[k]
        );
        assert!(s.pid > 0 && s.rss_kib > 1000, "{:?}", s);
    }
    // shutdown: the supervisor ends the run (--duration) and stops every
    // stage; once this subscriber is gone too, nothing of the pipeline may
    // be left in shared memory or iceoryx2's root, the killed stage's
    // resources included (the supervisor removes a dead node's at restart)
    let status =
        wait_exit(&mut g.0, Duration::from_secs(15)).expect("rlgd run exits at its duration");
    assert!(status.success(), "rlgd run: {status}");
    drop((inbox, health, stages, node));
    let left = iox2_leftovers(&p);
    assert!(left.is_empty(), "left behind after shutdown: {left:#?}");
}

#[test]
fn a_killed_worker_is_stood_in_for_restarted_and_no_pulse_is_lost() {
    let _s = common::turn();
    run_with_fault(Fault::KillWorkerY, 8.0, "k");
}

#[test]
fn a_stalled_worker_is_stood_in_for_and_no_pulse_is_lost() {
    let _s = common::turn();
    run_with_fault(Fault::StallWorkerZ(1.0), 8.0, "s");
}

#[test]
fn a_pipeline_frozen_for_a_second_catches_up_without_a_stand_in_and_no_pulse_is_lost() {
    let _s = common::turn();
    run_with_fault(Fault::FreezeAll(1.0), 8.0, "z");
}

#[test]
fn a_killed_driver_resumes_and_no_pulse_is_lost() {
    let _s = common::turn();
    run_with_fault(Fault::KillDriver, 8.0, "d");
}

#[test]
fn a_killed_fusion_resumes_from_the_history_and_no_pulse_is_lost() {
    let _s = common::turn();
    run_with_fault(Fault::KillFusion, 8.0, "f");
}

#[test]
fn busy_polling_stages_deliver_every_sample() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(90));
    let p = prefix("p");
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-subscriber-p")
        .expect("node");
    let inbox = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let secs = 4.0;
    let (_d, mut g) = spawn_run(
        &p,
        secs,
        &format!(
            "{}\n[realtime.driver]\nspin = true\n[realtime.estimator]\nspin = true\n\
             [realtime.fusion]\nspin = true\n",
            rlg_config::EMBEDDED_DEFAULT
        ),
    );
    let n = (secs * 2000.0) as usize;
    let msgs = collect(&inbox, &mut g.0, n, Duration::from_secs(60));
    assert_eq!(msgs.len(), n, "one message per sample");
    for (k, m) in msgs.iter().enumerate() {
        assert_eq!(m.seq, k as u64, "contiguous seq");
    }
    common::assert_few_stand_ins(&msgs, "busy-polling");
    let last = msgs.iter().rev().find(|m| !common::stood_in(m));
    assert_eq!(last.map(|m| m.valid), Some(0b111), "converged");
}
