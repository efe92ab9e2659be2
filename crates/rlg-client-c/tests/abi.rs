//! The C ABI end to end against an in-process publisher of `rlg/rate`
//! (rlgd's own `Outbox`, real iceoryx2 shared memory): every verdict
//! (first, in order, gap, duplicate, reset), the angle, the stats, the
//! batch receive, the thread check, and that receiving allocates nothing,
//! counted by a global allocator over 4000 samples after a warm-up.

use std::ffi::{c_char, CStr};
use std::ptr::{null, null_mut};

use rlg_client_c::*;
use rlg_ipc::{IpcContext, Outbox, RateFlags, StrippedRate, RATE};

#[global_allocator]
static GLOBAL: rlg_alloc_count::Counting = rlg_alloc_count::Counting;

/// `f`'s result and the allocations this thread made while it ran.
fn armed<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let (r, n) = rlg_alloc_count::count(f);
    (r, n.allocs)
}

fn msg(seq: u64, flags: u16) -> StrippedRate {
    StrippedRate {
        seq,
        t_ns: seq * 500_000,
        dtheta_rad: [1e-6, -2e-6, 3e-6],
        rate_rad_s: [2e-3, -4e-3, 6e-3],
        span: 1,
        valid: 7,
        flags,
    }
}

/// Receives everything pending into `out` (cleared; its capacity is
/// reserved beforehand, so that only the library's allocations count).
fn drain_into(c: *mut RlgClient, out: &mut Vec<(u64, RlgSeqKind, u64)>) {
    out.clear();
    let mut m = StrippedRate::default();
    let mut v = RlgVerdict {
        kind: RlgSeqKind::First,
        reserved: 0,
        missing: 0,
        previous_seq: 0,
    };
    // SAFETY: a live client of this thread, valid out pointers.
    while unsafe { rlg_client_recv(c, 0, &mut m, &mut v) } == RlgStatus::Ok {
        out.push((m.seq, v.kind, v.missing));
    }
}

fn drain(c: *mut RlgClient) -> Vec<(u64, RlgSeqKind, u64)> {
    let mut out = Vec::with_capacity(512);
    drain_into(c, &mut out);
    out
}

#[test]
fn abi_against_a_real_publisher() {
    let prefix = format!("rlgcabi{}_", std::process::id());
    let ctx = IpcContext::with_prefix(&prefix).expect("prefix");
    let node = ctx.node("rlgc-abi-pub").expect("node");
    let rate = Outbox::open(&node, &RATE).expect("rate");

    let cprefix = std::ffi::CString::new(prefix).expect("prefix");
    let mut c: *mut RlgClient = null_mut();
    let mut err = [0 as c_char; 256];
    // SAFETY: valid strings and buffers.
    let s = unsafe {
        rlg_client_open(
            cprefix.as_ptr(),
            c"rlgc-abi-sub".as_ptr(),
            256,
            &mut c,
            err.as_mut_ptr(),
            err.len(),
        )
    };
    // SAFETY: NUL-terminated by rlg_client_open.
    let e = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy();
    assert_eq!(s, RlgStatus::Ok, "{e}");

    let publish = |from: u64, to: u64| {
        for k in from..to {
            rate.publish(msg(k, 0)).expect("publish");
        }
        rate.notify().expect("notify");
    };
    // warm-up (the first receive connects to the publisher)
    publish(0, 100);
    let got = drain(c);
    assert_eq!(got.len(), 100);
    assert_eq!(got[0].1, RlgSeqKind::First);
    assert!(got[1..].iter().all(|g| g.1 == RlgSeqKind::InOrder));

    // 4000 samples in 40 rounds: nothing allocated while receiving
    let mut total = 0;
    let mut allocs = 0;
    let mut got = Vec::with_capacity(512);
    // positive control: the counter sees an allocation
    assert!(armed(|| drop(std::hint::black_box(Box::new(7u64)))).1 >= 1);
    for r in 1..=40u64 {
        publish(r * 100, r * 100 + 100);
        let ((), n) = armed(|| drain_into(c, &mut got));
        allocs += n;
        total += got.len();
        assert!(got.iter().all(|g| g.1 == RlgSeqKind::InOrder), "round {r}");
    }
    assert_eq!(total, 4000);
    assert_eq!(allocs, 0, "allocations while receiving 4000 samples");
    eprintln!("4000 samples received through rlg_client_recv: {allocs} allocations");

    // a gap of 10, a duplicate, a reset with flag GAP
    rate.publish(msg(4110, 0)).expect("publish");
    rate.publish(msg(4110, 0)).expect("publish");
    rate.publish(msg(7, RateFlags::GAP.bits()))
        .expect("publish");
    rate.notify().expect("notify");
    let got = drain(c);
    assert_eq!(
        got,
        vec![
            (4110, RlgSeqKind::Gap, 10),
            (4110, RlgSeqKind::Duplicate, 0),
            (7, RlgSeqKind::Reset, 0)
        ]
    );

    // batch receive, allocation-free too
    publish(8, 208);
    let mut buf = vec![StrippedRate::default(); 256];
    let mut verdicts = vec![
        RlgVerdict {
            kind: RlgSeqKind::First,
            reserved: 0,
            missing: 0,
            previous_seq: 0
        };
        256
    ];
    let mut n = 0usize;
    let (s, a) = armed(|| {
        // SAFETY: 256-element buffers, a live client.
        unsafe { rlg_client_recv_batch(c, 0, buf.as_mut_ptr(), verdicts.as_mut_ptr(), 256, &mut n) }
    });
    assert_eq!((s, n, a), (RlgStatus::Ok, 200, 0));
    assert_eq!(buf[199].seq, 207);
    assert!(verdicts[..200]
        .iter()
        .all(|v| v.kind == RlgSeqKind::InOrder));
    // nothing pending: a timeout, at once for 0, after the wait for 20 ms
    // SAFETY: as above.
    let s = unsafe { rlg_client_recv_batch(c, 20_000, buf.as_mut_ptr(), null_mut(), 256, &mut n) };
    assert_eq!((s, n), (RlgStatus::Timeout, 0));

    // stats and angle: 100 + 4000 + 1 (gap) + 1 (reset) + 200 counted
    let mut st = RlgStats::default();
    let mut angle = [0.0f64; 3];
    // SAFETY: a live client, valid out pointers.
    unsafe {
        assert_eq!(rlg_client_stats(c, &mut st), RlgStatus::Ok);
        assert_eq!(rlg_client_angle(c, angle.as_mut_ptr()), RlgStatus::Ok);
    }
    assert_eq!(
        (
            st.messages,
            st.gaps,
            st.missing_periods,
            st.duplicates,
            st.resets
        ),
        (4302, 1, 10, 1, 1)
    );
    assert_eq!((st.last_seq, st.has_last_seq), (207, 1));
    assert!((angle[0] - 4302.0 * 1e-6).abs() < 1e-15, "{angle:?}");
    assert!((angle[2] - 4302.0 * 3e-6).abs() < 1e-15, "{angle:?}");
    let mut p = 0u32;
    // SAFETY: as above.
    assert_eq!(unsafe { rlg_client_publishers(c, &mut p) }, RlgStatus::Ok);
    assert_eq!(p, 1);

    // another thread may not use it (and does nothing)
    let addr = c as usize;
    let other = std::thread::spawn(move || {
        let c = addr as *mut RlgClient;
        let mut m = StrippedRate::default();
        // SAFETY: the client is live; the call must refuse before touching it.
        unsafe {
            (
                rlg_client_recv(c, 0, &mut m, null_mut()),
                rlg_client_close(c),
            )
        }
    })
    .join()
    .expect("thread");
    assert_eq!(other, (RlgStatus::WrongThread, RlgStatus::WrongThread));

    // SAFETY: closed once, on its thread.
    assert_eq!(unsafe { rlg_client_close(c) }, RlgStatus::Ok);
    // SAFETY: the message of a NULL client is static.
    let _ = unsafe { CStr::from_ptr(rlg_client_last_error(null())) };
}
