//! Real shared memory, one process: a "daemon" thread creates `rlg/rate` the
//! way rlgd does (`rlg_ipc::Outbox`), RateClients open it and receive. All in
//! one test function, under a prefix of its own (given to both sides, the
//! daemon's `IpcContext` and the clients' builder; no environment variable),
//! so nothing else on the machine is touched and
//! the steps cannot race each other. A watchdog aborts after 60 s.

use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use rlg_client::{
    ClientError, RateClient, RateFlags, SeqEvent, SeqTracker, StrippedRate, VALID_ALL,
};
use rlg_ipc::{IpcContext, Outbox, RATE};

const WAIT: Duration = Duration::from_secs(5);

fn watchdog() {
    thread::spawn(|| {
        thread::sleep(Duration::from_secs(60));
        eprintln!("roundtrip: watchdog: still running after 60 s, aborting the test process");
        std::process::abort();
    });
}

/// Message `seq`: dyadic increments, so sums are exact in f64.
fn message(seq: u64) -> StrippedRate {
    let d = [seq as f64 / 1024.0, -(seq as f64) / 4096.0, 0.125];
    StrippedRate {
        seq,
        t_ns: seq * 500_000,
        dtheta_rad: d,
        rate_rad_s: d.map(|x| x * 2000.0),
        span: 1,
        valid: VALID_ALL,
        flags: if seq == 1 {
            RateFlags::RESTARTED.bits()
        } else {
            0
        },
    }
}

enum Cmd {
    /// Publish seqs `from..from + n`, sleeping `pace` after each; then ack.
    Send {
        from: u64,
        n: u64,
        pace: Duration,
    },
    Quit,
}

/// The daemon side, on its own thread (iceoryx2 ipc ports are `!Send`).
fn daemon(
    prefix: &str,
) -> (
    mpsc::Sender<Cmd>,
    mpsc::Receiver<()>,
    thread::JoinHandle<()>,
) {
    let (cmd_tx, cmd_rx) = mpsc::channel::<Cmd>();
    let (ack_tx, ack_rx) = mpsc::channel::<()>();
    let ctx = IpcContext::with_prefix(prefix).expect("prefix");
    let h = thread::spawn(move || {
        let node = ctx.node("rlgt-daemon").expect("daemon node");
        let out = Outbox::open(&node, &RATE).expect("create rlg/rate");
        ack_tx.send(()).unwrap();
        while let Ok(Cmd::Send { from, n, pace }) = cmd_rx.recv() {
            for seq in from..from + n {
                out.send(message(seq)).expect("send");
                if !pace.is_zero() {
                    thread::sleep(pace);
                }
            }
            ack_tx.send(()).unwrap();
        }
    });
    ack_rx
        .recv_timeout(WAIT)
        .expect("daemon thread did not create rlg/rate");
    (cmd_tx, ack_rx, h)
}

fn recv(c: &mut RateClient, seq: u64) -> StrippedRate {
    match c.recv_timeout(WAIT) {
        Ok(Some(m)) => m,
        other => panic!("waiting for seq {seq}: {other:?}"),
    }
}

fn assert_no_daemon(r: Result<RateClient, ClientError>, detail: &str) {
    match r {
        Err(e @ ClientError::NoDaemon { .. }) => {
            let text = e.to_string();
            assert!(text.contains(detail) && text.contains("rlg/rate"), "{text}");
        }
        other => panic!("expected NoDaemon ({detail}), got {other:?}"),
    }
}

#[test]
fn roundtrip_over_shared_memory() {
    watchdog();
    let prefix = format!("rlgt{}_", std::process::id());
    let open = |name: &str| RateClient::builder(name).prefix(&prefix).open();

    // No daemon yet: a client must not create the service.
    assert_no_daemon(open("rlgt-nav0"), "does not exist");
    // ... and the failed open left nothing behind.
    assert_no_daemon(open("rlgt-nav0"), "does not exist");

    let (cmd, ack, daemon_thread) = daemon(&prefix);
    let mut client = open("rlgt-nav").expect("open with the daemon running");
    assert_eq!(client.buffer_size(), 256);
    assert_eq!(client.publisher_count(), 1);
    assert!(!client.termination_requested());

    // Nothing pending: sleeps for the timeout, returns None.
    let t0 = Instant::now();
    assert_eq!(
        client.recv_timeout(Duration::from_millis(50)).unwrap(),
        None
    );
    let slept = t0.elapsed();
    assert!(
        slept >= Duration::from_millis(50) && slept < WAIT,
        "{slept:?}"
    );
    assert_eq!(client.recv_timeout(Duration::ZERO).unwrap(), None);

    // 1000 messages in batches below the buffer size (none may be lost):
    // four sent at full speed while the client reads, the last one paced so
    // that the client sleeps on the listener for each message.
    let mut tracker = SeqTracker::new();
    let mut expect_sum = [0.0f64; 3];
    let mut seq = 1u64;
    for batch in 0..5 {
        let pace = if batch == 4 {
            Duration::from_micros(500)
        } else {
            Duration::ZERO
        };
        cmd.send(Cmd::Send {
            from: seq,
            n: 200,
            pace,
        })
        .unwrap();
        for _ in 0..200 {
            let m = recv(&mut client, seq);
            assert_eq!(m, message(seq), "out of order or corrupted");
            let ev = tracker.observe(&m);
            assert_eq!(
                ev,
                if seq == 1 {
                    SeqEvent::First
                } else {
                    SeqEvent::InOrder
                },
                "seq {seq}"
            );
            for (s, d) in expect_sum.iter_mut().zip(m.dtheta_rad) {
                *s += d;
            }
            seq += 1;
        }
        ack.recv_timeout(WAIT).unwrap();
    }
    assert_eq!(client.try_recv().unwrap(), None, "more than 1000 messages");
    assert_eq!(
        (
            tracker.messages(),
            tracker.gaps(),
            tracker.missing_periods()
        ),
        (1000, 0, 0)
    );
    assert_eq!(
        (tracker.resets(), tracker.periods(), tracker.last_seq()),
        (0, 1000, Some(1000))
    );
    assert_eq!(tracker.flags_seen(), RateFlags::RESTARTED);
    // sum 1..=1000 = 500500: exact with dyadic increments.
    assert_eq!(
        tracker.angle_rad(),
        [500500.0 / 1024.0, -500500.0 / 4096.0, 125.0]
    );
    assert_eq!(tracker.angle_rad(), expect_sum);

    // A slow consumer with a 16-sample buffer: 40 messages while it does not
    // read; it keeps the newest 16 and the tracker reports the 24 lost.
    let mut slow = RateClient::builder("rlgt-slow")
        .prefix(&prefix)
        .buffer(16)
        .open()
        .unwrap();
    assert_eq!(slow.buffer_size(), 16);
    let mut slow_tracker = SeqTracker::new();
    cmd.send(Cmd::Send {
        from: 1001,
        n: 1,
        pace: Duration::ZERO,
    })
    .unwrap();
    ack.recv_timeout(WAIT).unwrap();
    assert_eq!(
        slow_tracker.observe(&recv(&mut slow, 1001)),
        SeqEvent::First
    );
    cmd.send(Cmd::Send {
        from: 1002,
        n: 40,
        pace: Duration::ZERO,
    })
    .unwrap();
    ack.recv_timeout(WAIT).unwrap();
    let first = recv(&mut slow, 1026);
    assert_eq!(first.seq, 1026, "safe overflow keeps the newest 16");
    assert_eq!(slow_tracker.observe(&first), SeqEvent::Gap { missing: 24 });
    for s in 1027..=1041 {
        let m = recv(&mut slow, s);
        assert_eq!((m.seq, slow_tracker.observe(&m)), (s, SeqEvent::InOrder));
    }
    assert_eq!(slow.try_recv().unwrap(), None);
    assert_eq!(
        (
            slow_tracker.gaps(),
            slow_tracker.missing_periods(),
            slow_tracker.messages()
        ),
        (1, 24, 17)
    );
    // The other client, with the full buffer, lost nothing meanwhile.
    for s in 1001..=1041 {
        let m = recv(&mut client, s);
        assert_eq!((m.seq, tracker.observe(&m)), (s, SeqEvent::InOrder));
    }
    assert_eq!(tracker.gaps(), 0);

    // Daemon gone while clients still hold the service: a new client is told
    // so, the old one sees no publisher and times out.
    cmd.send(Cmd::Quit).unwrap();
    daemon_thread.join().unwrap();
    assert_eq!(client.publisher_count(), 0);
    assert_eq!(
        client.recv_timeout(Duration::from_millis(20)).unwrap(),
        None
    );
    assert_no_daemon(open("rlgt-nav2"), "no publisher");

    // Everyone gone: the service is removed, not left behind by the clients.
    drop(client);
    drop(slow);
    assert_no_daemon(open("rlgt-nav3"), "does not exist");

    // iceoryx2 keeps a 16-byte management segment per prefix in /dev/shm
    // for good; this prefix is ours alone and no node of it is left.
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for f in dir.flatten() {
            if f.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
}
