//! Bad input end to end (issue 6): a simulated recording, corrupted the
//! ways real INS logs are, through `rlgd strip` and through the daemon
//! (`rlgd run --input`, real processes, a subscriber on `rlg/rate` and
//! `rlg/health` in this test process).
//!
//! * `corrupted_candump_log_*`: the candump log re-encoded with the
//!   rlg-wire encoder, then a frame with a wrong DLC, unknown ids and a
//!   remote frame, duplicated frames (at once and one pair late), two
//!   reordered pairs, a `seq` jump (5 samples lost), a gap too long to
//!   unwrap (40 lost), a counter jump beyond `[can] max_rate_dps`, a frame
//!   missing from its pair and a truncated line. Each is counted exactly
//!   in the strip summary and in `rlg/health`'s source counters; a lost
//!   frame is a sample with `span > 1` (ICD §6), a gap too long or a jump
//!   an `AMBIGUOUS` sample with no valid bit; the daemon's every message is
//!   `rlgd strip`'s row bit for bit.
//! * `truncated_candump_line_*`: without `--lenient`, strip and run stop
//!   with one line naming the file and line; the daemon does not restart
//!   the driver (that would replay the recording from its start).
//! * `raw_csv_with_garbage_*`: garbage rows and missing rows mid-file:
//!   strict, one line naming file and line; lenient, counted, and the next
//!   row a `GAP` (ICD §3: those pulses are not in the recording).
//!
//! No run may panic: exit statuses are asserted and no stderr says
//! "panicked".

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use common::{collect_with, prefix, watchdog, Guard};
use rlg_ipc::{HealthMsg, Inbox, RateFlags, StrippedRate, HEALTH, RATE};
use rlg_types::SourceStats;
use rlg_wire::{CandumpReader, CandumpWriter, EncodedFrame, FrameKind, FrameLayout};

const BIN: &str = env!("CARGO_BIN_EXE_rlgd");
/// Recording length, s, at 2 kHz.
const SECS: f64 = 8.0;
/// First faulted sample: 4 s in, the estimator converged.
const B: u32 = 8000;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_no_panic(what: &str, err: &str) {
    assert!(!err.contains("panicked"), "{what} panicked: {err}");
}

/// `rlgd sim` of the maneuver preset into `dir/rec`, with its config.
fn simulate(dir: &Path) -> PathBuf {
    let rec = dir.join("rec");
    let o = Command::new(BIN)
        .args(["sim", "--scenario", "maneuver", "--seed", "2", "-q"])
        .args(["--duration", &SECS.to_string(), "--out"])
        .arg(&rec)
        .output()
        .expect("rlgd sim");
    assert!(o.status.success(), "{}", stderr(&o));
    rec
}

/// One parsed frame of the recording.
#[derive(Clone, Copy)]
struct Frame {
    t_s: f64,
    kind: FrameKind,
    seq: u32,
    counters: [u32; 3],
}

/// The frames of a candump log, in order.
fn read_frames(log: &Path, layout: &FrameLayout) -> Vec<Frame> {
    let f = std::fs::File::open(log).expect("raw.log");
    CandumpReader::new(f)
        .map(|r| {
            let r = r.expect("a well-formed simulated log");
            let d = layout
                .decode(r.id, r.data())
                .expect("layout length")
                .expect("a counter frame");
            Frame {
                t_s: r.t_s,
                kind: d.kind,
                seq: d.seq,
                counters: d.counters,
            }
        })
        .collect()
}

/// A candump log written line by line, counting what the source will see.
struct Log {
    out: Vec<u8>,
    lines: u64,
    /// Lines that parse as a record (data, remote).
    frames: u64,
}

impl Log {
    fn frame(&mut self, t_s: f64, f: &EncodedFrame) {
        CandumpWriter::new(&mut self.out, "can0")
            .expect("iface")
            .write_frame(t_s, f)
            .expect("write");
        self.lines += 1;
        self.frames += 1;
    }

    /// A raw line; `record`: it parses as a frame.
    fn text(&mut self, line: &str, record: bool) {
        self.out.extend_from_slice(line.as_bytes());
        self.out.push(b'\n');
        self.lines += 1;
        self.frames += u64::from(record);
    }
}

/// What the corrupted log should do.
struct Corrupted {
    path: PathBuf,
    /// Source counters with `--lenient`.
    want: SourceStats,
    /// Sample seq -> span, for every sample with `span > 1`.
    spans: BTreeMap<u64, u32>,
    /// Samples flagged as a counter ambiguity.
    ambiguous: Vec<u64>,
    /// 1-based line of the truncated record.
    truncated_line: u64,
}

/// Re-encodes the recording's frames with every candump fault (samples
/// `B + 100 ..= B + 900`, seq 0 of the log being sample 0).
fn corrupt_candump(rec: &Path) -> Corrupted {
    let layout = FrameLayout::default_layout();
    let frames = read_frames(&rec.join("raw.log"), &layout);
    assert_eq!(
        frames.len(),
        2 * (SECS * 2000.0) as usize,
        "two frames a sample"
    );
    let pairs = frames.len() as u64 / 2;
    let mut log = Log {
        out: Vec::new(),
        lines: 0,
        frames: 0,
    };
    let enc = |f: &Frame| layout.encode(f.kind, f.seq, f.counters);
    let mut truncated_line = 0;
    let mut k = 0usize;
    while k < frames.len() / 2 {
        let (r, v) = (frames[2 * k], frames[2 * k + 1]);
        assert_eq!((r.kind, v.kind), (FrameKind::Rlg, FrameKind::Vf));
        let s = k as u32;
        // a counter jump beyond the physical maximum: RLG x jumps by 20000
        // counts at B + 700 and stays offset: the assembler holds B + 700
        // for a returning counter, latches it onto B + 701 and, still
        // implausible, flags that one (span 2, axis x implausible)
        let r = if s >= B + 700 {
            let mut r = r;
            r.counters[0] = (r.counters[0] + 20_000) & 0xFFFF;
            r
        } else {
            r
        };
        match s {
            // wrong DLC on the RLG frame: its VF partner is lost too
            _ if s == B + 100 => {
                let mut e = enc(&r);
                e.len = 6;
                log.frame(r.t_s, &e);
                log.frame(v.t_s, &enc(&v));
            }
            // unknown ids (standard, short, extended) and a remote frame
            _ if s == B + 200 => {
                log.frame(r.t_s, &enc(&r));
                log.frame(v.t_s, &enc(&v));
                for (id, len) in [
                    (0x200, 8),
                    (0x7FF, 2),
                    (0x18FF_0001 | rlg_wire::CAN_EFF_FLAG, 8),
                ] {
                    let mut e = enc(&r);
                    e.id = id;
                    e.len = len;
                    log.frame(v.t_s, &e);
                }
                log.text(&format!("({:.6}) can0 100#R", v.t_s), true);
            }
            // the RLG frame twice at once
            _ if s == B + 300 => {
                log.frame(r.t_s, &enc(&r));
                log.frame(r.t_s, &enc(&r));
                log.frame(v.t_s, &enc(&v));
            }
            // the VF frame again, one pair late
            _ if s == B + 311 => {
                log.frame(r.t_s, &enc(&r));
                log.frame(v.t_s, &enc(&v));
                log.frame(v.t_s, &enc(&frames[2 * k - 1]));
            }
            // two pairs swapped
            _ if s == B + 400 => {
                let (r1, v1) = (frames[2 * k + 2], frames[2 * k + 3]);
                log.frame(r1.t_s, &enc(&r1));
                log.frame(v1.t_s, &enc(&v1));
                log.frame(r.t_s, &enc(&r));
                log.frame(v.t_s, &enc(&v));
                k += 1;
            }
            // a seq jump: 5 samples lost (span 6), then 40 (span 41: a
            // 16-bit counter cannot be unwrapped across that at max rate)
            _ if (B + 500..B + 505).contains(&s) || (B + 600..B + 640).contains(&s) => {}
            // the VF frame missing from its pair
            _ if s == B + 800 => log.frame(r.t_s, &enc(&r)),
            // a truncated line (the RLG frame's)
            _ if s == B + 900 => {
                let mut line = Vec::new();
                CandumpWriter::new(&mut line, "can0")
                    .expect("iface")
                    .write_frame(r.t_s, &enc(&r))
                    .expect("write");
                let text = String::from_utf8(line).expect("ascii");
                let cut = text.find('#').expect("#") + 6;
                log.text(&text[..cut], false);
                truncated_line = log.lines;
                log.frame(v.t_s, &enc(&v));
            }
            _ => {
                log.frame(r.t_s, &enc(&r));
                log.frame(v.t_s, &enc(&v));
            }
        }
        k += 1;
    }
    let path = rec.join("bad.log");
    std::fs::write(&path, &log.out).expect("bad.log");
    let b = u64::from(B);
    let spans = BTreeMap::from([
        (b + 101, 2),
        (b + 505, 6),
        (b + 640, 41),
        (b + 701, 2),
        (b + 801, 2),
        (b + 901, 2),
    ]);
    // complete samples: all but the 1 + 5 + 40 + 1 + 1 that lost frames
    // and the one held and latched onto its successor, the first one only
    // setting the counter baseline
    let lost_samples = 1 + 5 + 40 + 1 + 1 + 1;
    let want = SourceStats {
        samples: pairs - 1 - lost_samples,
        spans: spans.len() as u64,
        frames: log.frames,
        lost_frames: 3,
        unknown_ids: 3,
        bad_dlc: 1,
        other_frames: 1,
        duplicates: 2,
        reordered: 2,
        ambiguous: 2,
        implausible: 1,
        malformed_lines: 1,
        ..Default::default()
    };
    Corrupted {
        path,
        want,
        spans,
        ambiguous: vec![b + 640, b + 701],
        truncated_line,
    }
}

/// One test's start: a turn, a watchdog, a folder with a fresh
/// simulated recording (`rec`) and its config.
struct Start {
    _turn: common::Turn,
    _watchdog: common::Watchdog,
    dir: tempfile::TempDir,
    rec: PathBuf,
    cfg: PathBuf,
}

fn start() -> Start {
    let turn = common::turn();
    let watchdog = watchdog(Duration::from_secs(150));
    let dir = tempfile::tempdir().expect("tmp");
    let rec = simulate(dir.path());
    let cfg = rec.join("config.toml");
    Start {
        _turn: turn,
        _watchdog: watchdog,
        dir,
        rec,
        cfg,
    }
}

/// `rlgd strip` of `input` (`--lenient` if asked) into `out`.
fn strip(cfg: &Path, input: &Path, out: &Path, lenient: bool) -> Output {
    let mut c = Command::new(BIN);
    c.arg("strip")
        .arg("--config")
        .arg(cfg)
        .arg("--input")
        .arg(input)
        .arg("--output")
        .arg(out);
    if lenient {
        c.arg("--lenient");
    }
    let o = c.output().expect("rlgd strip");
    assert_no_panic("rlgd strip", &stderr(&o));
    o
}

/// Rows of a stripped CSV: (seq, [dtheta bits; 3], valid).
fn read_rows(p: &Path) -> Vec<(u64, [u64; 3], u16)> {
    std::fs::read_to_string(p)
        .expect("stripped csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let d = |i: usize| f[i].parse::<f64>().expect("dtheta").to_bits();
            (
                f[0].parse().expect("seq"),
                [d(2), d(3), d(4)],
                f[5].parse().expect("valid"),
            )
        })
        .collect()
}

/// What a daemon run gave.
struct Daemon {
    out: Output,
    msgs: Vec<StrippedRate>,
    /// The newest `rlg/health` message.
    health: Option<HealthMsg>,
}

/// `rlgd run --config cfg --input input [--lenient]`, at the recorded pace,
/// with this process subscribed to `rlg/rate` and `rlg/health`.
fn run_daemon(tag: &str, cfg: &Path, input: &Path, lenient: bool, expect: usize) -> Daemon {
    let p = prefix(tag);
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node(&format!("test-bad-{tag}"))
        .expect("node");
    let inbox = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let health = Inbox::open(&node, &HEALTH, 64).expect("rlg/health");
    let mut c = Command::new(BIN);
    c.args(["run", "--quiet", "--config"])
        .arg(cfg)
        .arg("--input")
        .arg(input)
        .env("RLGD_IOX2_PREFIX", &p)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if lenient {
        c.arg("--lenient");
    }
    let mut g = Guard(c.spawn().expect("rlgd run"));
    // stderr read on a thread: a full pipe must not block the stages
    let mut pipe = g.0.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut err = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut err);
        err
    });
    let mut newest = None;
    let msgs = collect_with(
        &inbox,
        &mut g.0,
        expect + 1,
        Duration::from_secs(60),
        || {
            while let Some(h) = health.receive().expect("health") {
                newest = Some(h);
            }
        },
    );
    // the pipeline stops by itself once the recording is read
    let status = g.0.wait().expect("rlgd run exits");
    let err = reader.join().expect("stderr reader");
    assert_no_panic("rlgd run", &err);
    Daemon {
        out: Output {
            status,
            stdout: Vec::new(),
            stderr: err.into_bytes(),
        },
        msgs,
        health: newest,
    }
}

/// The daemon's messages are `rlgd strip`'s rows, bit for bit, but for the
/// few samples fusion stood in for (`common::assert_few_stand_ins`), which
/// are valid only where strip's row is.
fn assert_daemon_is_strip(msgs: &[StrippedRate], rows: &[(u64, [u64; 3], u16)]) {
    assert_eq!(msgs.len(), rows.len(), "one message per stripped row");
    common::assert_few_stand_ins(msgs, "daemon");
    for (m, r) in msgs.iter().zip(rows) {
        assert_eq!(m.seq, r.0);
        if common::stood_in(m) {
            assert_eq!(m.valid & !r.2, 0, "seq {}: valid", m.seq);
            continue;
        }
        assert_eq!(
            m.dtheta_rad.map(f64::to_bits),
            r.1,
            "seq {}: bit for bit",
            m.seq
        );
        assert_eq!(m.valid, r.2, "seq {}: valid", m.seq);
    }
}

#[test]
fn corrupted_candump_log_is_counted_exactly_by_strip_and_the_daemon() {
    let st = start();
    let (d, cfg) = (&st.dir, &st.cfg);
    let bad = corrupt_candump(&st.rec);
    let out = d.path().join("s.csv");
    let o = strip(cfg, &bad.path, &out, true);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = stderr(&o);
    assert!(
        summary.contains(&format!("source: {}\n", bad.want)),
        "strip summary: {summary}\nwanted: {}",
        bad.want
    );
    let rows = read_rows(&out);
    assert_eq!(rows.len() as u64, bad.want.samples);
    // every row is valid before the faults and again at the end, none on an
    // ambiguous sample
    let b = u64::from(B);
    for r in rows.iter().filter(|r| (b - 1000..b + 100).contains(&r.0)) {
        assert_eq!(r.2, 0b111, "seq {}: valid before the faults", r.0);
    }
    assert_eq!(rows.last().expect("rows").2, 0b111, "valid at the end");
    for r in rows.iter().filter(|r| bad.ambiguous.contains(&r.0)) {
        assert_eq!(r.2, 0, "seq {}: ambiguous, not valid", r.0);
    }

    let run = run_daemon("c", cfg, &bad.path, true, rows.len());
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    let msgs = &run.msgs;
    assert_daemon_is_strip(msgs, &rows);
    // no pulse lost: each message's span covers the seq step since the last
    for w in msgs.windows(2) {
        assert_eq!(
            w[1].seq - w[0].seq,
            u64::from(w[1].span),
            "seq {}",
            w[1].seq
        );
    }
    let spans: BTreeMap<u64, u32> = msgs
        .iter()
        .filter(|m| m.span > 1)
        .map(|m| (m.seq, m.span))
        .collect();
    assert_eq!(spans, bad.spans, "span > 1 exactly where frames were lost");
    let ambiguous: Vec<u64> = msgs
        .iter()
        .filter(|m| m.rate_flags().contains(RateFlags::AMBIGUOUS))
        .map(|m| m.seq)
        .collect();
    assert_eq!(ambiguous, bad.ambiguous);
    assert!(
        msgs.iter()
            .all(|m| !m.rate_flags().contains(RateFlags::GAP)),
        "latched counters: no pulse is missing"
    );
    let h = run.health.expect("rlg/health");
    assert_eq!(h.source.stats, bad.want, "rlg/health source counters");
    assert_eq!(h.published, msgs.len() as u64);
}

#[test]
fn truncated_candump_line_without_lenient_stops_strip_and_run_naming_file_and_line() {
    let st = start();
    let (d, cfg) = (&st.dir, &st.cfg);
    let bad = corrupt_candump(&st.rec);
    let line = format!("line {}", bad.truncated_line);
    let o = strip(cfg, &bad.path, &d.path().join("s.csv"), false);
    assert!(!o.status.success(), "strip must fail");
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(e.contains("bad.log") && e.contains(&line), "{e}");

    let run = run_daemon("t", cfg, &bad.path, false, 2 * B as usize);
    assert!(!run.out.status.success(), "run must fail");
    let e = stderr(&run.out);
    assert!(e.contains("bad.log") && e.contains(&line), "{e}");
    // what was published before the error, once: the driver was not
    // restarted (a restart would replay the recording from seq 0)
    let msgs = &run.msgs;
    assert!(
        msgs.len() > B as usize,
        "samples before the error: {}",
        msgs.len()
    );
    for w in msgs.windows(2) {
        assert!(w[1].seq > w[0].seq, "seq {} after {}", w[1].seq, w[0].seq);
    }
    assert!(msgs.last().expect("msgs").seq < u64::from(B + 900));
    let stripped = d.path().join("lenient.csv");
    assert!(strip(cfg, &bad.path, &stripped, true).status.success());
    let rows = read_rows(&stripped);
    assert_daemon_is_strip(msgs, &rows[..msgs.len()]);
    // the failed strip wrote every row before the error, in order, as the
    // lenient run (which goes on past it) has them
    let strict = read_rows(&d.path().join("s.csv"));
    assert!(
        strict.len() > B as usize,
        "rows before the error: {}",
        strict.len()
    );
    assert_eq!(
        strict[..],
        rows[..strict.len()],
        "the rows before the error"
    );
    println!(
        "strict strip: {} rows before the error, the daemon published {}",
        strict.len(),
        msgs.len()
    );
}

/// `rec/bad.csv`: `rec/raw.csv` with garbage mid-file (the first bad line
/// is line B + 3), and the number of data rows of `raw.csv`.
fn garbage_csv(rec: &Path) -> (PathBuf, u64) {
    let text = std::fs::read_to_string(rec.join("raw.csv")).expect("raw.csv");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let n = lines.len() as u64 - 1;
    let b = B as usize;
    // line 1 is the header, row i (seq i) is line i + 2, index i + 1:
    // row B+1 garbage, rows B+501..=B+510 missing (a seq jump), and a bad
    // row inserted before row B+299
    lines[b + 2] = "\u{7f}garbage; not a row at all".into();
    lines.drain(b + 502..b + 512);
    lines.insert(b + 300, "12,0.5,1,2,x,4,5,6".into());
    let bad = rec.join("bad.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").expect("bad.csv");
    (bad, n)
}

#[test]
fn raw_csv_with_garbage_mid_file_is_counted_by_strip_and_the_daemon() {
    let st = start();
    let (d, cfg) = (&st.dir, &st.cfg);
    let (bad, n) = garbage_csv(&st.rec);
    let b = B as usize;

    let o = strip(cfg, &bad, &d.path().join("strict.csv"), false);
    assert!(!o.status.success(), "strict strip must fail");
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(
        e.contains("bad.csv") && e.contains(&format!("line {}", b + 3)),
        "{e}"
    );

    let out = d.path().join("s.csv");
    let o = strip(cfg, &bad, &out, true);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = SourceStats {
        samples: n - 1 - 10,
        gaps: 2,
        missing: 11,
        malformed_lines: 2,
        ..Default::default()
    };
    assert!(
        stderr(&o).contains(&format!("source: {want}\n")),
        "{}",
        stderr(&o)
    );
    let rows = read_rows(&out);
    assert_eq!(rows.len() as u64, want.samples);

    let run = run_daemon("v", cfg, &bad, true, rows.len());
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    assert_daemon_is_strip(&run.msgs, &rows);
    let gaps: Vec<u64> = run
        .msgs
        .iter()
        .filter(|m| m.rate_flags().contains(RateFlags::GAP))
        .map(|m| m.seq)
        .collect();
    assert_eq!(
        gaps,
        [u64::from(B) + 2, u64::from(B) + 511],
        "a gap after each hole"
    );
    assert!(run.msgs.iter().all(|m| m.span == 1));
    let h = run.health.expect("rlg/health");
    assert_eq!(h.source.stats, want, "rlg/health source counters");
}

/// Every strict failure of this file (the truncated candump line, the
/// garbage CSV row) and a missing recording, through `rlgd strip`: the
/// `error:` line names the file (and the line where there is one), and no
/// `: `-separated segment of it appears twice (a context does not repeat
/// its source's text; issue 13).
#[test]
fn every_bad_input_error_says_each_fact_once() {
    let st = start();
    let d = st.dir.path();
    let log = corrupt_candump(&st.rec);
    let (csv, _) = garbage_csv(&st.rec);
    let cases = [
        (log.path, Some(format!("line {}", log.truncated_line))),
        (csv, Some(format!("line {}", B + 3))),
        (d.join("missing.csv"), None),
    ];
    for (input, line) in cases {
        let o = strip(&st.cfg, &input, &d.join("s.csv"), false);
        assert!(!o.status.success(), "{}: strip must fail", input.display());
        let e = stderr(&o);
        let msg = e
            .lines()
            .find_map(|l| l.strip_prefix("error: "))
            .unwrap_or_else(|| panic!("no `error:` line: {e}"));
        let segments: Vec<&str> = msg.split(": ").collect();
        for (i, seg) in segments.iter().enumerate() {
            assert!(!segments[..i].contains(seg), "`{seg}` said twice: {msg}");
        }
        let file = input.file_name().and_then(|f| f.to_str()).expect("name");
        assert!(msg.contains(file), "names {file}: {msg}");
        if let Some(line) = line {
            assert!(msg.contains(&line), "names {line}: {msg}");
        }
    }
}
