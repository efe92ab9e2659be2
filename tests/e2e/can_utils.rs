//! The CAN tools people already use (issue 14, point 3): a candump log
//! written by `rlgd sim` goes through can-utils' `log2asc` (candump ->
//! Vector ASC) and back through `asc2log`, and `rlgd strip` makes the same
//! bytes of both.
//!
//! What `asc2log` needs for that, measured with can-utils 2020.11 (Debian
//! 12) and unchanged in can-utils' main: an ASC file keeps frame times
//! relative to its first frame and that frame's time in its `date` line,
//! in whole seconds (`rlgd sim`'s first latch is on a whole second); and
//! `asc2log` reads a `date` line without am/pm only in the locale `de_DE`
//! (`setlocale(LC_TIME, "de_DE")`), else it says "Not able to determine
//! original log file date" and takes the current time. The test builds
//! that locale into a folder of its own (`localedef`, no root) and points
//! `LOCPATH` at it: then every frame and every stripped byte survives.
//! Without it, every timestamp moves by one constant (checked too). And
//! asc2log hands `mktime` a `struct tm` whose `tm_isdst` it never set: in
//! some runs (stack contents) the date comes back an hour early, even with
//! `TZ=UTC`. Both tools run with [`TZ`], whose summer time is its standard
//! time, so that the guess cannot matter.
//!
//! Needs `log2asc`, `asc2log` and `localedef` (glibc's locales) on PATH:
//! ignored by a plain `cargo test` (the reason says so); `.ci/run`
//! installs can-utils and runs it with `--ignored`, where a missing tool
//! fails loudly.

use crate::common;
use std::path::Path;
use std::process::{Command, Stdio};

/// UTC, with a "summer time" of offset 0 all year (POSIX TZ): asc2log's
/// uninitialised `tm_isdst` then maps to the same instant either way.
const TZ: &str = "UTC0DST0,J1/0,J365/25";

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
/// (the direction field asc2log appends, ` R`, dropped). `now_based`: a log
/// asc2log wrote on the current time (no `de_DE`), where its unnormalised
/// whole second can occur (below).
fn frames(log: &Path, now_based: bool) -> Vec<(i64, String)> {
    std::fs::read_to_string(log)
        .expect("log")
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| {
            let (ts, rest) = l[1..].split_once(") ").expect("(ts) rest");
            let (s, us) = ts.split_once('.').expect("sec.usec");
            // asc2log before can-utils 9c2de07 (2021; Debian ships
            // 2020.11) carries microseconds into the second only above
            // 1 000 000, not at it: a frame whose time base (the current
            // time, without de_DE) plus offset is a whole second prints
            // `(s.1000000)`, which is still its time. On an ASC date the
            // base has no microseconds and every line has 6 decimals.
            let carried = now_based && us == "1000000";
            assert!(us.len() == 6 || carried, "6 decimals: {l}");
            let t = s.parse::<i64>().expect("sec") * 1_000_000 + us.parse::<i64>().expect("usec");
            let mut w = rest.split_whitespace();
            let frame = format!("{} {}", w.next().expect("iface"), w.next().expect("frame"));
            (t, frame)
        })
        .collect()
}

#[test]
#[ignore = "needs can-utils (apt-get install can-utils); .ci/run installs it and runs this with --ignored"]
fn candump_log_survives_log2asc_asc2log_and_strips_the_same() {
    let _turn = common::turn();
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
    // asc2log's `de_DE`, built where only this test sees it
    let locales = d.path().join("locales");
    std::fs::create_dir(&locales).expect("locales");
    run(
        tool("localedef")
            .args(["-i", "de_DE", "-f", "UTF-8"])
            .arg(locales.join("de_DE")),
        "localedef de_DE",
    );
    run(
        tool("log2asc")
            .env("TZ", TZ)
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
    // back, with the locale asc2log needs, and without it
    let asc2log = |out: &Path, locpath: &Path| {
        let warn = run(
            tool("asc2log")
                .env("TZ", TZ)
                .env("LOCPATH", locpath)
                .arg("-I")
                .arg(&asc)
                .arg("-O")
                .arg(out),
            "asc2log",
        );
        if !warn.is_empty() {
            eprintln!("asc2log said: {}", warn.trim());
        }
    };
    let back = d.path().join("back.log");
    asc2log(&back, &locales);
    let no_de = d.path().join("no-de.log");
    let empty = d.path().join("no-locales");
    std::fs::create_dir(&empty).expect("empty");
    asc2log(&no_de, &empty);

    // every frame, in order, at its time; without de_DE, at one offset
    let a = frames(&log, false);
    assert_eq!(a.len(), 16_000, "frames written by rlgd sim");
    assert_eq!(a[0].0 % 1_000_000, 0, "the first latch on a whole second");
    let offset_of = |b: &[(i64, String)]| -> i64 {
        assert_eq!(a.len(), b.len(), "frames after the round trip");
        let offset = b[0].0 - a[0].0;
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            assert_eq!(x.1, y.1, "frame {k}");
            assert_eq!(y.0 - x.0, offset, "frame {k}: one offset");
        }
        offset
    };
    assert_eq!(offset_of(&frames(&back, false)), 0, "timestamps exact");
    let off_no_de = offset_of(&frames(&no_de, true));

    // strip both: the same bytes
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
        std::fs::read(out).expect("stripped")
    };
    let sa = strip(&log, &d.path().join("a.csv"));
    let sb = strip(&back, &d.path().join("b.csv"));
    let rows = sa.iter().filter(|&&b| b == b'\n').count();
    assert_eq!(rows, 8_000, "header + one row per sample after the first");
    assert!(sa == sb, "the stripped outputs are the same bytes");
    eprintln!(
        "{} frames through log2asc -> asc2log: all equal at their times; stripped \
         {} rows, byte-identical. Without the de_DE locale: every frame at {:.6} s \
         from its time",
        a.len(),
        rows - 1,
        off_no_de as f64 * 1e-6
    );
}
