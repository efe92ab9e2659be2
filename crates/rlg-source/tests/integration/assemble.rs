//! Round trips: latched counters → frames → candump text → parse → assemble.

use proptest::prelude::*;
use rlg_source::{
    AssemblerConfig, CandumpSource, CounterAssembler, CsvSource, SampleSource, SourceError,
};
use rlg_types::{RawSample, SampleFlags};
use rlg_wire::{CandumpWriter, FrameKind, FrameLayout};

const DT: f64 = 0.0005;

/// Per-period increments, deterministic but varied (incl. large ones).
fn increments(n: usize) -> Vec<([i32; 3], [i32; 3])> {
    (0..n)
        .map(|k| {
            let k = k as i32;
            let a = [
                (k * 7919) % 3001 - 1500,
                -(k % 97),
                15_000 - (k % 3) * 10_000,
            ];
            let b = [a[0] + 1, a[1] - 2, (k * 31) % 5000];
            (a, b)
        })
        .collect()
}

/// Latched counters at seq 0..=n from increments, starting at `start`.
fn latch(start: u32, inc: &[([i32; 3], [i32; 3])]) -> Vec<([u32; 3], [u32; 3])> {
    let mut c = ([start; 3], [start.wrapping_mul(3); 3]);
    let mut v = vec![c];
    for (a, b) in inc {
        for k in 0..3 {
            c.0[k] = c.0[k].wrapping_add(a[k] as u32);
            c.1[k] = c.1[k].wrapping_add(b[k] as u32);
        }
        v.push(c);
    }
    v
}

fn run(text: &str, cfg: AssemblerConfig) -> (Vec<RawSample>, rlg_source::SourceStats) {
    let mut src = CandumpSource::new(
        text.as_bytes(),
        "t.log",
        FrameLayout::default_layout(),
        cfg,
        false,
    );
    let mut out = Vec::new();
    while let Some(s) = src.next_sample() {
        out.push(s.unwrap());
    }
    (out, *src.stats())
}

/// Frames as (t, kind, seq, counters) lines, written through CandumpWriter.
fn write_frames(frames: &[(f64, FrameKind, u32, [u32; 3])]) -> String {
    let layout = FrameLayout::default_layout();
    let mut w = CandumpWriter::new(Vec::new(), "can0").unwrap();
    for &(t, kind, seq, c) in frames {
        w.write_frame(t, &layout.encode(kind, seq, c)).unwrap();
    }
    String::from_utf8(w.into_inner()).unwrap()
}

fn frames_of(seq0: u32, lat: &[([u32; 3], [u32; 3])]) -> Vec<(f64, FrameKind, u32, [u32; 3])> {
    let mut f = Vec::new();
    for (k, (r, v)) in lat.iter().enumerate() {
        let t = 100.0 + k as f64 * DT;
        let seq = seq0.wrapping_add(k as u32);
        f.push((t, FrameKind::Rlg, seq, *r));
        f.push((t + 0.00002, FrameKind::Vf, seq, *v));
    }
    f
}

#[test]
fn round_trip_with_counter_and_seq_wrap() {
    let inc = increments(300);
    let lat = latch(0xFF00, &inc);
    let text = write_frames(&frames_of(65_400, &lat));
    let (out, st) = run(&text, AssemblerConfig::new(1000));
    assert_eq!(out.len(), 300);
    for (k, s) in out.iter().enumerate() {
        assert_eq!(s.seq, 65_400 + k as u64 + 1);
        assert_eq!(
            (s.span, s.missing, s.flags),
            (1, 0, SampleFlags::empty()),
            "{s:?}"
        );
        assert_eq!((s.rlg, s.vf), inc[k]);
        let t = 100.0 + (k + 1) as f64 * DT + 0.00002;
        assert!((s.t_s - t).abs() < 1e-6, "later frame's time");
    }
    assert_eq!(st.samples, 300);
    assert_eq!(st.frames, 602);
    assert_eq!(
        st.lost_frames + st.duplicates + st.reordered + st.unknown_ids,
        0
    );
}

#[test]
fn lost_frame_gives_span_two_with_summed_pulses() {
    let inc = increments(20);
    let lat = latch(5, &inc);
    let mut f = frames_of(0, &lat);
    f.remove(2 * 7 + 1); // VF of seq 7
    let (out, st) = run(&write_frames(&f), AssemblerConfig::new(1000));
    assert_eq!(out.len(), 19);
    let s = out.iter().find(|s| s.seq == 8).unwrap();
    assert_eq!(s.span, 2);
    assert_eq!(s.flags, SampleFlags::SPAN);
    for k in 0..3 {
        assert_eq!(s.rlg[k], inc[6].0[k] + inc[7].0[k]);
        assert_eq!(s.vf[k], inc[6].1[k] + inc[7].1[k]);
    }
    assert!(out.iter().all(|s| s.seq != 7));
    assert_eq!(st.lost_frames, 1);
    assert_eq!(st.spans, 1);
    // Sum of all increments is preserved.
    let total: i64 = out.iter().map(|s| i64::from(s.rlg[0])).sum();
    assert_eq!(total, inc.iter().map(|i| i64::from(i.0[0])).sum::<i64>());
}

#[test]
fn both_frames_lost_without_waiting_window() {
    let inc = increments(10);
    let lat = latch(0, &inc);
    let mut f = frames_of(0, &lat);
    f.drain(6..8); // seq 3 entirely
    let mut cfg = AssemblerConfig::new(1000);
    cfg.reorder_window = 0;
    let (out, st) = run(&write_frames(&f), cfg);
    assert_eq!(
        out.iter().map(|s| s.span).collect::<Vec<_>>(),
        [1, 1, 2, 1, 1, 1, 1, 1, 1]
    );
    assert_eq!(st.lost_frames, 0);
}

#[test]
fn duplicated_and_reordered_frames() {
    let inc = increments(12);
    let lat = latch(0, &inc);
    let mut f = frames_of(0, &lat);
    let dup = f[5];
    f.insert(6, dup); // duplicate VF of seq 2
    f.swap(9, 11); // VF 3 after RLG 4... (index 9 = VF 3, 11 = VF 4 after the insert)
    f.swap(10, 11);
    let (out, st) = run(&write_frames(&f), AssemblerConfig::new(1000));
    assert_eq!(out.len(), 12);
    for (k, s) in out.iter().enumerate() {
        assert_eq!((s.rlg, s.vf, s.span), (inc[k].0, inc[k].1, 1));
    }
    assert_eq!(st.duplicates, 1);
    assert!(st.reordered >= 1, "{st:?}");
    assert_eq!(st.lost_frames, 0);
}

#[test]
fn wrong_dlc_unknown_id_and_other_frames_are_counted() {
    let inc = increments(4);
    let lat = latch(0, &inc);
    let mut text = write_frames(&frames_of(0, &lat));
    text.push_str(
        "(200.000000) can0 100#0100\n(200.000001) can0 7FF#00\n(200.000002) can0 100#R\n",
    );
    text.push_str("(200.000003) can0 00000100#0000000000000000\n");
    let (out, st) = run(&text, AssemblerConfig::new(1000));
    assert_eq!(out.len(), 4);
    assert_eq!((st.bad_dlc, st.unknown_ids, st.other_frames), (1, 2, 1));
}

#[test]
fn truncated_line_is_an_error_naming_the_line_unless_lenient() {
    let inc = increments(4);
    let lat = latch(0, &inc);
    let mut text = write_frames(&frames_of(0, &lat));
    text.insert_str(
        text.find("\n(100.001000)").unwrap() + 1,
        "(100.000900) can0 100#01007\n",
    );
    let mut src = CandumpSource::new(
        text.as_bytes(),
        "t.log",
        FrameLayout::default_layout(),
        AssemblerConfig::new(10),
        false,
    );
    let err = loop {
        match src.next_sample() {
            Some(Ok(_)) => {}
            Some(Err(e)) => break e,
            None => panic!("no error"),
        }
    };
    assert!(
        matches!(&err, SourceError::Candump { source, .. } if source.line() == 5),
        "{err}"
    );
    let chain = chain(&err);
    assert!(chain.starts_with("t.log: line 5: "), "{chain}");
    assert!(src.next_sample().is_none());

    let mut src = CandumpSource::new(
        text.as_bytes(),
        "t.log",
        FrameLayout::default_layout(),
        AssemblerConfig::new(10),
        true,
    );
    let n = std::iter::from_fn(|| src.next_sample())
        .map(Result::unwrap)
        .count();
    assert_eq!(n, 4);
    assert_eq!(src.stats().malformed_lines, 1);
}

#[test]
fn ambiguity_and_resync() {
    let inc = vec![([10, 10, 10], [10, 10, 10]); 40];
    let lat = latch(0, &inc);
    let mut f = frames_of(0, &lat);
    f.drain(2 * 5..2 * 9); // seq 5..8 lost: span 5
                           // Restart: sender resets seq to 0 and counters to 1000 after seq 20.
    let mut f2: Vec<_> = f.into_iter().filter(|x| x.2 <= 20).collect();
    for k in 0..5u32 {
        let t = 200.0 + f64::from(k) * DT;
        f2.push((t, FrameKind::Rlg, k, [1000 + 7 * k; 3]));
        f2.push((t, FrameKind::Vf, k, [1000 + 7 * k; 3]));
    }
    let mut cfg = AssemblerConfig::new(8000);
    cfg.resync_threshold = 10;
    let (out, st) = run(&write_frames(&f2), cfg);
    let s = out.iter().find(|s| s.span == 5).unwrap();
    assert_eq!(s.flags, SampleFlags::SPAN | SampleFlags::COUNTER_AMBIGUITY);
    assert_eq!(s.rlg, [50; 3]);
    assert_eq!(st.resyncs, 1);
    let r = out
        .iter()
        .find(|s| s.flags.intersects(SampleFlags::RESYNC))
        .unwrap();
    assert_eq!(r.flags, SampleFlags::RESYNC | SampleFlags::GAP);
    assert_eq!(r.rlg, [7; 3]);
    // Invariant seq == prev.seq + missing + span holds across everything.
    for w in out.windows(2) {
        assert_eq!(
            w[1].seq,
            w[0].seq + u64::from(w[1].missing) + u64::from(w[1].span),
            "{:?}",
            w[1]
        );
    }
    assert_eq!(out.last().unwrap().seq, 20 + 1 + 4);
}

#[test]
fn csv_source_counts_gaps_and_names_file() {
    let text = "seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n0,0,1,2,3,4,5,6\n3,0.1,1,2,3,4,5,6\n4,x,1,2,3,4,5,6\n";
    let mut src = CsvSource::new(text.as_bytes(), "r.csv", false).unwrap();
    assert_eq!(src.next_sample().unwrap().unwrap().missing, 0);
    assert_eq!(src.next_sample().unwrap().unwrap().missing, 2);
    let e = src.next_sample().unwrap().unwrap_err();
    assert_eq!(chain(&e), "r.csv: line 4, column `t_s`: not a number: `x`");
    assert!(src.next_sample().is_none());
    assert_eq!(
        (src.stats().samples, src.stats().gaps, src.stats().missing),
        (2, 1, 2)
    );
    assert!(CsvSource::new("a,b\n".as_bytes(), "h.csv", false).is_err());
}

#[test]
fn lenient_csv_source_counts_and_skips_malformed_rows() {
    let text = "seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n0,0,1,2,3,4,5,6\n1,x,1,2,3,4,5,6\n\
                garbage\n3,0.1,1,2,3,4,5,6\n4,0.2,1,2,3,4,5,6\n";
    let mut src = CsvSource::new(text.as_bytes(), "r.csv", true).unwrap();
    let v: Vec<_> = std::iter::from_fn(|| src.next_sample())
        .collect::<Result<_, _>>()
        .unwrap();
    let seqs: Vec<(u64, u32)> = v.iter().map(|s| (s.seq, s.missing)).collect();
    assert_eq!(seqs, [(0, 0), (3, 2), (4, 0)]);
    assert_eq!(v[1].flags, rlg_types::SampleFlags::GAP);
    let st = src.stats();
    assert_eq!(
        (st.samples, st.malformed_lines, st.gaps, st.missing),
        (3, 2, 1, 2)
    );
    // strict: the same text ends at the first bad row
    let mut src = CsvSource::new(text.as_bytes(), "r.csv", false).unwrap();
    assert!(src.next_sample().unwrap().is_ok());
    assert!(src.next_sample().unwrap().is_err());
    assert!(src.next_sample().is_none());
}

fn arb_frame() -> impl Strategy<Value = (bool, u32, [u32; 3], u8)> {
    (any::<bool>(), 0u32..70_000, any::<[u32; 3]>(), 6u8..10)
}

proptest! {
    /// Any frame sequence: no panic, invariants hold.
    #[test]
    fn assembler_never_panics(frames in proptest::collection::vec(arb_frame(), 0..300), window in 0u32..20) {
        let layout = FrameLayout::default_layout();
        let mut cfg = AssemblerConfig::new(300);
        cfg.reorder_window = window;
        let mut a = CounterAssembler::new(layout, cfg);
        let mut out = Vec::new();
        for (i, (rlg, seq, c, len)) in frames.iter().enumerate() {
            let kind = if *rlg { FrameKind::Rlg } else { FrameKind::Vf };
            let e = layout.encode(kind, *seq, *c);
            let n = usize::from(*len).min(8);
            a.push_can(i as f64, e.id, &e.data()[..n]);
            while let Some(s) = a.pop() { out.push(s); }
        }
        a.finish();
        while let Some(s) = a.pop() { out.push(s); }
        for w in out.windows(2) {
            prop_assert_eq!(w[1].seq, w[0].seq + u64::from(w[1].missing) + u64::from(w[1].span));
        }
        prop_assert!(out.iter().all(|s| s.span >= 1));
    }

    /// Random losses: total pulses over emitted samples equal the latched
    /// difference between the first and last complete samples.
    #[test]
    fn losses_never_lose_pulses(drop in proptest::collection::vec(0u8..10, 200)) {
        let inc = increments(200);
        let lat = latch(77, &inc);
        let f: Vec<_> = frames_of(65_500, &lat).into_iter().enumerate()
            .filter(|(i, _)| *i < 2 || drop[(i / 2) % 200] != 0 || i % 2 == 0).map(|x| x.1).collect();
        let (out, _) = run(&write_frames(&f), AssemblerConfig::new(10));
        if let (Some(first), Some(last)) = (out.first(), out.last()) {
            let from = (first.seq - u64::from(first.span) - 65_500) as usize;
            let to = (last.seq - 65_500) as usize;
            let want: i64 = inc[from..to].iter().map(|i| i64::from(i.0[0])).sum();
            let got: i64 = out.iter().map(|s| i64::from(s.rlg[0])).sum();
            prop_assert_eq!(got, want);
        }
    }
}

/// An error and its sources as rlgd prints them (`: `-joined): each text
/// once, the wrapped error's not repeated by its wrapper.
fn chain(e: &SourceError) -> String {
    let texts: Vec<String> =
        std::iter::successors(Some(e as &dyn std::error::Error), |e| e.source())
            .map(ToString::to_string)
            .collect();
    texts.join(": ")
}
