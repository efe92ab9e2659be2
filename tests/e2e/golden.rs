//! Behaviour pinned to the byte: `rlgd strip` on every simulator preset
//! (raw CSV and candump, one with the diagnostic columns) and on the candump
//! and CSV fault cases (lost frames in runs, a flipped bit, a duplicated and
//! a swapped frame, a truncated and a garbage line, missing CSV rows) gives
//! the stripped CSV whose SHA-256 is in `tests/e2e/golden.sha256`.
//!
//! A change that is meant to alter the output (an estimator change) rewrites
//! the list with `RLGD_BLESS=1 cargo test --release --test e2e -- golden::`
//! and says why in its commit; a reshape of the code must leave it as it is.
//! `RLGD_GOLDEN_BIN=<path of an rlgd>` runs another build instead of this
//! one's (to bless the list from a reference commit's binary).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

/// Long enough for every axis to converge and run on (the warm-up is ~3 s).
const DURATION_S: &str = "6";

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/e2e/golden.sha256");

fn rlgd(args: &[&str]) {
    let bin =
        std::env::var_os("RLGD_GOLDEN_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_rlgd").into());
    let o = Command::new(bin).args(args).output().expect("rlgd runs");
    assert!(
        o.status.success(),
        "rlgd {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn sha256(p: &Path) -> String {
    let bytes = std::fs::read(p).expect("stripped output");
    Sha256::digest(&bytes)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// One case: strips `input` (with `extra` flags) and returns the line
/// `<sha256>  <name>`.
fn case(dir: &Path, name: &str, input: &Path, extra: &[&str]) -> String {
    let out = dir.join(format!("{name}.stripped.csv"));
    let cfg = dir.join("config.toml");
    let mut args = vec![
        "strip",
        "--quiet",
        "--config",
        cfg.to_str().expect("utf-8 path"),
        "--input",
        input.to_str().expect("utf-8 path"),
        "--output",
        out.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    rlgd(&args);
    format!("{}  {name}\n", sha256(&out))
}

/// A copy of `src` with `edit` applied to its lines (0-based index, line).
fn edited(src: &Path, name: &str, edit: impl Fn(&mut Vec<String>)) -> PathBuf {
    let text = std::fs::read_to_string(src).expect("recording");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    edit(&mut lines);
    let p = src.with_file_name(name);
    std::fs::write(&p, lines.join("\n") + "\n").expect("write edited recording");
    p
}

/// Flips bit 0 of the last hex digit of a candump line's data field
/// (`(t) can0 ID#DATA`): one corrupted counter byte.
fn flip_bit(line: &mut String) {
    if let Some(last) = line.pop() {
        let v = last.to_digit(16).expect("hex data") ^ 1;
        line.push(
            char::from_digit(v, 16)
                .expect("hex digit")
                .to_ascii_uppercase(),
        );
    }
}

fn cases(dir: &Path) -> String {
    let mut list = String::new();
    // every preset of `rlgd sim --scenario`
    for preset in gyro_sim::Scenario::names() {
        let d = dir.join(preset);
        let ds = d.to_str().expect("utf-8 path");
        rlgd(&[
            "sim",
            "--quiet",
            "--scenario",
            preset,
            "--duration",
            DURATION_S,
            "--out",
            ds,
        ]);
        list += &case(&d, &format!("{preset}.csv"), &d.join("raw.csv"), &[]);
        list += &case(&d, &format!("{preset}.log"), &d.join("raw.log"), &[]);
    }
    let d = dir.join("maneuver");
    list += &case(
        &d,
        "maneuver.csv.diagnostics",
        &d.join("raw.csv"),
        &["--diagnostics"],
    );

    // candump fault cases on the maneuver recording (two frames per
    // sample; the faults at 40-80 % of the log, well after the warm-up)
    let log = d.join("raw.log");
    type Edit = Box<dyn Fn(&mut Vec<String>)>;
    let faults: [(&str, &[&str], Edit); 7] = [
        (
            "lost-frames-run-3",
            &[],
            Box::new(|l| {
                let i = l.len() * 4 / 10;
                l.drain(i..i + 3);
            }),
        ),
        (
            "lost-frames-run-120",
            &[],
            Box::new(|l| {
                let i = l.len() * 5 / 10;
                l.drain(i..i + 120);
            }),
        ),
        (
            "flipped-bit",
            &[],
            Box::new(|l| {
                let i = l.len() * 45 / 100 + 1;
                flip_bit(&mut l[i])
            }),
        ),
        (
            "duplicated-frame",
            &[],
            Box::new(|l| {
                let i = l.len() * 55 / 100;
                let dup = l[i].clone();
                l.insert(i + 1, dup);
            }),
        ),
        (
            "swapped-frames",
            &[],
            Box::new(|l| {
                let i = l.len() * 6 / 10;
                l.swap(i, i + 1)
            }),
        ),
        (
            "truncated-line",
            &["--lenient"],
            Box::new(|l| {
                let i = l.len() * 7 / 10;
                let half = l[i].len() / 2;
                l[i].truncate(half);
            }),
        ),
        (
            "garbage-line",
            &["--lenient"],
            Box::new(|l| {
                let i = l.len() * 8 / 10;
                l.insert(i, "garbage #!".into())
            }),
        ),
    ];
    for (name, extra, edit) in faults {
        let p = edited(&log, &format!("{name}.log"), edit);
        list += &case(&d, &format!("candump.{name}"), &p, extra);
    }

    // CSV: rows missing in runs (a gap the estimator bridges), a garbage row
    let csv = d.join("raw.csv");
    let p = edited(&csv, "rows-missing.csv", |l| {
        let i = l.len() * 4 / 10;
        l.drain(i..i + 1);
        let i = l.len() * 6 / 10;
        l.drain(i..i + 60);
    });
    list += &case(&d, "csv.rows-missing", &p, &[]);
    let p = edited(&csv, "garbage-row.csv", |l| {
        let i = l.len() / 2;
        l.insert(i, "1O,garbage".into())
    });
    list += &case(&d, "csv.garbage-row", &p, &["--lenient"]);
    list
}

#[test]
fn strip_output_is_byte_identical_to_the_golden_list() {
    let dir = tempfile::tempdir().expect("temp dir");
    let got = cases(dir.path());
    if std::env::var_os("RLGD_BLESS").is_some() {
        std::fs::write(GOLDEN, &got).expect("write the golden list");
        return;
    }
    let want = std::fs::read_to_string(GOLDEN).expect("tests/e2e/golden.sha256");
    let differ: Vec<&str> = got
        .lines()
        .zip(want.lines())
        .filter(|(g, w)| g != w)
        .map(|(g, _)| g)
        .collect();
    assert!(
        differ.is_empty() && got.lines().count() == want.lines().count(),
        "rlgd strip's output changed for:\n{}\n(an intended change: RLGD_BLESS=1 cargo test --release --test e2e -- golden::)",
        differ.join("\n")
    );
}
