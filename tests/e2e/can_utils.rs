//! The CAN tools people already use (issue 14, point 3): a candump log
//! written by `rlgd sim` goes through can-utils' `log2asc` (candump ->
//! Vector ASC) and back through `asc2log`, and `rlgd strip` makes the same
//! stripped output of both.
//!
//! What survives, measured: every frame (order, id, data), every
//! timestamp up to one constant offset (the ASC keeps times relative to its
//! `date` line, which holds whole seconds; Debian 12's asc2log 2020.11
//! cannot even read that line back, it looks for a de_DE date, and falls
//! back to the current time). So the stripped CSVs are byte for byte the
//! same in every column but `t_s`, and `t_s` differs by that one constant,
//! exactly to the microsecond.
//!
//! Needs `log2asc` and `asc2log` on PATH: ignored by a plain `cargo test`
//! (the reason says so); `.ci/run` installs can-utils and runs it with
//! `--ignored`, where a missing tool fails loudly.

use crate::common;
use std::path::Path;
use std::process::{Command, Stdio};

fn rlgd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rlgd"))
}

fn tool(name: &str) -> Command {
    let found = Command::new(name)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok();
    assert!(
        found,
        "`{name}` not found on PATH: this test needs can-utils (Debian: apt-get install can-utils)"
    );
    Command::new(name)
}

fn run(c: &mut Command, what: &str) -> String {
    let o = c.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        o.status.success(),
        "{what} failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `(µs timestamp, "iface id#data")` of every frame line of a candump log
/// (the direction field asc2log appends, ` R`, dropped).
fn frames(log: &Path) -> Vec<(i64, String)> {
    std::fs::read_to_string(log)
        .expect("log")
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| {
            let (ts, rest) = l[1..].split_once(") ").expect("(ts) rest");
            let (s, us) = ts.split_once('.').expect("sec.usec");
            assert_eq!(us.len(), 6, "6 decimals: {l}");
            let t = s.parse::<i64>().expect("sec") * 1_000_000 + us.parse::<i64>().expect("usec");
            let mut w = rest.split_whitespace();
            let frame = format!("{} {}", w.next().expect("iface"), w.next().expect("frame"));
            (t, frame)
        })
        .collect()
}

/// t_s of a stripped CSV row in µs, exactly (from its decimal text).
fn micros(t_s: &str) -> i64 {
    let (s, frac) = t_s.split_once('.').unwrap_or((t_s, ""));
    assert!(frac.len() <= 6, "µs resolution: {t_s}");
    let frac = format!("{frac:0<6}");
    s.parse::<i64>().expect("sec") * 1_000_000 + frac.parse::<i64>().expect("frac")
}

#[test]
#[ignore = "needs can-utils (apt-get install can-utils); .ci/run installs it and runs this with --ignored"]
fn candump_log_survives_log2asc_asc2log_and_strips_the_same() {
    let _serial = common::serial();
    let d = tempfile::tempdir().expect("tmp");
    let rec = d.path().join("rec");
    // motion and dither on all axes, 4 s at 2 kHz: 16000 frames
    run(
        rlgd()
            .args([
                "sim",
                "-q",
                "--scenario",
                "maneuver",
                "--seed",
                "5",
                "--duration",
                "4",
            ])
            .arg("--out")
            .arg(&rec),
        "rlgd sim",
    );
    let log = rec.join("raw.log");
    let asc = d.path().join("raw.asc");
    let back = d.path().join("back.log");
    run(
        tool("log2asc")
            .arg("-I")
            .arg(&log)
            .arg("-O")
            .arg(&asc)
            .arg("can0"),
        "log2asc",
    );
    let asc_text = std::fs::read_to_string(&asc).expect("asc");
    assert!(
        asc_text.starts_with("date "),
        "an ASC header: {}",
        &asc_text[..80]
    );
    let warn = run(
        tool("asc2log").arg("-I").arg(&asc).arg("-O").arg(&back),
        "asc2log",
    );
    if !warn.is_empty() {
        eprintln!("asc2log said: {}", warn.trim());
    }

    // every frame, in order, with the same spacing
    let (a, b) = (frames(&log), frames(&back));
    assert_eq!(a.len(), 16_000, "frames written by rlgd sim");
    assert_eq!(a.len(), b.len(), "frames after the round trip");
    let offset = b[0].0 - a[0].0;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x.1, y.1, "frame {k}");
        assert_eq!(
            y.0 - x.0,
            offset,
            "frame {k}: timestamps shifted by one constant"
        );
    }

    // strip both
    let strip = |input: &Path, out: &Path| {
        run(
            rlgd()
                .args(["strip", "-q", "--config"])
                .arg(rec.join("config.toml"))
                .arg("--input")
                .arg(input)
                .arg("--output")
                .arg(out),
            "rlgd strip",
        );
        std::fs::read_to_string(out).expect("stripped")
    };
    let sa = strip(&log, &d.path().join("a.csv"));
    let sb = strip(&back, &d.path().join("b.csv"));
    let (la, lb): (Vec<&str>, Vec<&str>) = (sa.lines().collect(), sb.lines().collect());
    assert_eq!(la.len(), lb.len());
    assert_eq!(
        la.len(),
        8_000,
        "header + one row per sample after the first"
    );
    assert_eq!(la[0], lb[0], "header");
    for (k, (x, y)) in la.iter().zip(&lb).enumerate().skip(1) {
        let (xs, ys): (Vec<&str>, Vec<&str>) = (x.split(',').collect(), y.split(',').collect());
        assert_eq!(xs[0], ys[0], "row {k}: seq");
        assert_eq!(xs[2..], ys[2..], "row {k}: dtheta and valid, byte for byte");
        assert_eq!(
            micros(ys[1]) - micros(xs[1]),
            offset,
            "row {k}: t_s shifted by the same constant"
        );
    }
    let cut = |s: &str| -> String {
        s.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(1);
                f.join(",")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(
        cut(&sa) == cut(&sb),
        "without t_s the two outputs are the same bytes"
    );
    eprintln!(
        "{} frames through log2asc -> asc2log: all equal, timestamps offset {:.6} s; \
         stripped {} rows: seq, dtheta, valid byte-identical, t_s offset by the same constant",
        a.len(),
        offset as f64 * 1e-6,
        la.len() - 1
    );
}
