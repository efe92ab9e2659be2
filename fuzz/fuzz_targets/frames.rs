//! The frame decoder and the counter assembler on arbitrary frame
//! sequences: `FrameLayout::decode` on any id and payload, then
//! `CounterAssembler` (any reorder window, implausibility check on or off):
//! never panics, samples come out in `seq` order with
//! `seq == prev.seq + missing + span`, `span >= 1`, and the counters agree
//! with what came out.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use rlg_source::{AssemblerConfig, CounterAssembler};
use rlg_types::SampleFlags;
use rlg_wire::{FrameKind, FrameLayout};

/// The embedded DBC, parsed once (parsing it is most of an execution).
static LAYOUT: OnceLock<FrameLayout> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let Some((head, mut rest)) = data.split_first_chunk::<4>() else {
        return;
    };
    let layout = *LAYOUT.get_or_init(FrameLayout::default_layout);
    let mut cfg = AssemblerConfig::new(u32::from(u16::from_le_bytes([head[0], head[1]])));
    cfg.reorder_window = u32::from(head[2] & 31);
    cfg.resync_threshold = u32::from(head[3]) * 64;
    cfg.flag_implausible = head[2] & 32 != 0;
    let mut sut = CounterAssembler::new(layout, cfg);
    let mut out = Vec::new();
    let mut t_s = 0.0;
    // per frame: 1 byte control (kind, id choice, length), 2 bytes seq,
    // 6 bytes counters
    while let Some((f, tail)) = rest.split_first_chunk::<9>() {
        rest = tail;
        let ctl = f[0];
        let kind = if ctl & 1 == 0 {
            FrameKind::Rlg
        } else {
            FrameKind::Vf
        };
        let seq = u32::from(u16::from_le_bytes([f[1], f[2]]));
        let c = |i: usize| u32::from(u16::from_le_bytes([f[3 + 2 * i], f[4 + 2 * i]]));
        let mut e = layout.encode(kind, seq, [c(0), c(1), c(2)]);
        if ctl & 2 != 0 {
            e.id = u32::from(ctl) << 3; // mostly unknown ids
        }
        if ctl & 4 != 0 {
            e.len = usize::from(ctl >> 3) % 9; // wrong lengths
        }
        // decode on its own: Ok(Some) only for a layout id of the right length
        if let Ok(Some(d)) = layout.decode(e.id, e.data()) {
            assert!(d.seq < 1 << d.seq_bits);
        }
        t_s += f64::from(ctl >> 6) * 1e-4;
        sut.push_can(t_s, e.id, e.data());
        while let Some(s) = sut.pop() {
            out.push(s);
        }
    }
    sut.finish();
    while let Some(s) = sut.pop() {
        out.push(s);
    }
    for w in out.windows(2) {
        assert_eq!(
            w[1].seq,
            w[0].seq + u64::from(w[1].missing) + u64::from(w[1].span),
            "{:?} after {:?}",
            w[1],
            w[0]
        );
    }
    assert!(out.iter().all(|s| s.span >= 1));
    let st = sut.stats();
    assert_eq!(st.samples, out.len() as u64);
    let flagged = |f: u16| out.iter().filter(|s| s.flags & f != 0).count() as u64;
    assert_eq!(st.ambiguous, flagged(SampleFlags::COUNTER_AMBIGUITY));
    assert!(st.implausible <= st.ambiguous);
    assert_eq!(st.spans, out.iter().filter(|s| s.span > 1).count() as u64);
    assert_eq!(st.gaps, flagged(SampleFlags::GAP));
});
