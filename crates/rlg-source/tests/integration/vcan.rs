//! Live SocketCAN tests. The bus test needs a `vcan0` interface:
//!
//! ```text
//! sudo modprobe vcan
//! sudo ip link add dev vcan0 type vcan
//! sudo ip link set up vcan0
//! ```
//!
//! The bus test is ignored by a plain `cargo test` (no `vcan` module on
//! the CI machine): `cargo test --release -p rlg-source --test integration
//! -- --ignored vcan::` runs it, and fails if `vcan0` is missing. The
//! error-path test always runs.

use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rlg_source::{AssemblerConfig, SampleSource, SocketCanSource, SourceError, SourceStats};
use rlg_types::{RawSample, SampleFlags};
use rlg_wire::{FrameKind, FrameLayout, CAN_EFF_FLAG};
use socketcan::{CanDataFrame, CanSocket, EmbeddedFrame, ExtendedId, Socket, StandardId};

const IFACE: &str = "vcan0";

fn send(sock: &CanSocket, layout: &FrameLayout, kind: FrameKind, seq: u32, counters: [u32; 3]) {
    let enc = layout.encode(kind, seq, counters);
    let frame = if enc.is_extended() {
        CanDataFrame::new(ExtendedId::new(enc.id & !CAN_EFF_FLAG).unwrap(), enc.data())
    } else {
        CanDataFrame::new(StandardId::new(enc.id as u16).unwrap(), enc.data())
    }
    .expect("classic frame");
    sock.write_frame_insist(&frame).expect("send on vcan0");
}

/// Latched counters at `seq`: x +3000 per period (wrapping past 2^16),
/// y -7 per period (wrapping below 0), z constant; V/F x +1000.
fn rlg_counters(seq: u32) -> [u32; 3] {
    [
        (60_000 + 3000 * seq) & 0xFFFF,
        (20u32.wrapping_sub(7 * seq)) & 0xFFFF,
        0x1234,
    ]
}

fn vf_counters(seq: u32) -> [u32; 3] {
    [(1000 * seq) & 0xFFFF, 5, 65_535]
}

#[test]
#[ignore = "needs a vcan0 interface (modprobe vcan; ip link add dev vcan0 type vcan; ip link set up vcan0): run with --ignored"]
fn live_vcan0_assembles_samples() {
    assert!(
        Path::new("/sys/class/net").join(IFACE).exists(),
        "no {IFACE} interface: modprobe vcan; ip link add dev {IFACE} type vcan; ip link set up {IFACE}"
    );
    let layout = FrameLayout::default_layout();
    let cfg = AssemblerConfig::new(400);
    let mut src = SocketCanSource::open(IFACE, layout, cfg).expect("open vcan0");
    let tx = CanSocket::open(IFACE).expect("open sender on vcan0");

    // Consume in a thread so a missing sample fails the test instead of
    // hanging it.
    const EXPECTED: usize = 11; // seq 1..=4 and 6..=12 (0 is the baseline)
    let (done_tx, done_rx) = mpsc::channel::<(Vec<RawSample>, SourceStats)>();
    let consumer = std::thread::spawn(move || {
        let mut got = Vec::new();
        while got.len() < EXPECTED {
            match src.next_sample() {
                Some(Ok(s)) => got.push(s),
                Some(Err(e)) => panic!("source error: {e}"),
                None => break,
            }
        }
        let stats = *src.stats();
        drop(src); // stops and joins the receive thread
        let _ = done_tx.send((got, stats));
    });

    let t0 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    for seq in 0..=12u32 {
        send(&tx, &layout, FrameKind::Rlg, seq, rlg_counters(seq));
        if seq != 5 {
            // The V/F frame of seq 5 is lost on the bus.
            send(&tx, &layout, FrameKind::Vf, seq, vf_counters(seq));
        }
        std::thread::sleep(Duration::from_millis(2));
    }

    let (got, stats) = done_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("samples within 10 s");
    consumer.join().expect("consumer thread");
    let t1 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();

    let seqs: Vec<u64> = got.iter().map(|s| s.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 12]);
    for s in &got {
        let span = if s.seq == 6 { 2 } else { 1 };
        assert_eq!(s.span, span, "seq {}", s.seq);
        let expect_flags = if span > 1 {
            SampleFlags::SPAN
        } else {
            SampleFlags::empty()
        };
        assert_eq!(s.flags, expect_flags, "seq {}", s.seq);
        assert_eq!(s.missing, 0);
        let k = span as i32;
        assert_eq!(s.rlg, [3000 * k, -7 * k, 0], "seq {}", s.seq);
        assert_eq!(s.vf, [1000 * k, 0, 0], "seq {}", s.seq);
        // Receive timestamps: UNIX epoch seconds, within the test's run.
        assert!(
            s.t_s >= t0 - 1.0 && s.t_s <= t1 + 1.0,
            "t_s {} outside [{t0}, {t1}]",
            s.t_s
        );
    }
    assert!(got.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    assert_eq!(stats.samples, EXPECTED as u64);
    assert_eq!(stats.spans, 1);
    assert_eq!(stats.lost_frames, 1);
    assert_eq!(stats.dropped_frames, 0);
    assert!(stats.frames >= 25, "frames {}", stats.frames);
}

#[test]
fn opening_missing_interface_names_it() {
    let iface = "rlgnoif0";
    assert!(!Path::new("/sys/class/net").join(iface).exists());
    let err = SocketCanSource::open(
        iface,
        FrameLayout::default_layout(),
        AssemblerConfig::new(400),
    )
    .expect_err("no such interface");
    match &err {
        SourceError::Can {
            iface: name,
            reason,
        } => {
            assert_eq!(name, iface);
            assert!(!reason.is_empty());
        }
        other => panic!("expected SourceError::Can, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains(iface), "{msg}");
}
