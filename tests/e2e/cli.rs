//! `rlgd` as a user runs it: real processes, real files.
//!
//! * `sim_then_strip_*`: a simulated recording stripped from CSV and from
//!   candump, the integrated angle checked against the simulator's truth;
//! * `bad_*`: malformed input and configs give one line naming file, line
//!   and key, and a non-zero exit;
//! * `run_refuses_*`: `rlgd run` (and `check-config`) refuse every invalid
//!   config the same way, and no stage ever starts (watched on iceoryx2).

use crate::common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use rlg_ipc::{Inbox, IpcContext, StrippedRate, RATE};

fn rlgd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(args)
        .output()
        .expect("rlgd runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

const CONFIG: &str = "[sampling]\nrate_hz = 2000.0\n\n[axis.x]\ndither_hz = 412.0\nrlg_pulse_arcsec = 1.5\nvf_pulse_arcsec = 1.2\n\n[axis.y]\ndither_hz = 523.0\nrlg_pulse_arcsec = 1.5\nvf_pulse_arcsec = 1.2\n\n[axis.z]\ndither_hz = 617.0\nrlg_pulse_arcsec = 1.2\nvf_pulse_arcsec = 1.0\n";

const RAW: &str = "seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n0,0.0005,118,-37,12,117,-36,12\n1,0.001,10,20,30,11,21,31\n";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

/// Reads a CSV of numbers into rows (header skipped).
fn read_rows(p: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(p)
        .expect("read")
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().expect("number"))
                .collect()
        })
        .collect()
}

/// Max |integrated stripped angle - truth| after `warmup_s`, in RLG pulses.
fn max_error_pulses(
    stripped: &Path,
    truth: &Path,
    pulses_arcsec: [f64; 3],
    warmup_s: f64,
) -> [f64; 3] {
    let s = read_rows(stripped);
    let t = read_rows(truth);
    let first = s[0][0] as usize; // candump: first sample only sets the baseline
    let mut sum = [0.0f64; 3];
    let mut worst = [0.0f64; 3];
    for row in &s {
        let k = row[0] as usize;
        let tr = &t[k];
        for a in 0..3 {
            sum[a] += row[2 + a];
            if tr[1] > warmup_s {
                // truth is from t = 0; a candump start misses sample 0's angle
                let base = if first > 0 { t[first - 1][2 + a] } else { 0.0 };
                let e = (sum[a] - (tr[2 + a] - base))
                    / (pulses_arcsec[a] * std::f64::consts::PI / 648_000.0);
                worst[a] = worst[a].max(e.abs());
            }
        }
    }
    worst
}

#[test]
fn sim_then_strip_csv_and_candump_match_truth() {
    let _turn = common::turn();
    let d = tmp();
    let out = d.path().join("rec");
    let o = rlgd(&[
        "sim",
        "--scenario",
        "maneuver",
        "--seed",
        "3",
        "--duration",
        "20",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (input, name) in [("raw.csv", "s_csv.csv"), ("raw.log", "s_can.csv")] {
        let o = rlgd(&[
            "strip",
            "--config",
            out.join("config.toml").to_str().unwrap(),
            "--input",
            out.join(input).to_str().unwrap(),
            "--output",
            out.join(name).to_str().unwrap(),
            "-q",
        ]);
        assert!(o.status.success(), "{input}: {}", stderr(&o));
        let e = max_error_pulses(
            &out.join(name),
            &out.join("truth.csv"),
            [1.5, 1.5, 1.2],
            5.0,
        );
        for a in 0..3 {
            assert!(e[a] < 3.0, "{input}: axis {a}: {} pulses", e[a]);
        }
    }
    // one row per sample (candump: after the first)
    let n_csv = read_rows(&out.join("s_csv.csv")).len();
    let n_can = read_rows(&out.join("s_can.csv")).len();
    assert_eq!(n_csv, 40_000);
    assert_eq!(n_can, n_csv - 1);
}

#[test]
fn strip_writes_shortest_round_trip_floats_and_diagnostics() {
    let _turn = common::turn();
    let d = tmp();
    let cfg = write(d.path(), "c.toml", CONFIG);
    let raw = write(d.path(), "r.csv", RAW);
    let out = d.path().join("o.csv");
    let o = rlgd(&[
        "strip",
        "--config",
        cfg.to_str().unwrap(),
        "--input",
        raw.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--diagnostics",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("seq,t_s,dtheta_x,dtheta_y,dtheta_z,valid,k_x,"));
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(row[1], "0.0005");
    for v in &row[2..5] {
        let x: f64 = v.parse().unwrap();
        assert_eq!(format!("{x}"), *v, "shortest round-trip form");
    }
}

fn assert_fails_naming(o: &Output, parts: &[&str]) {
    assert!(!o.status.success(), "must fail");
    let e = stderr(o);
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line: {e}");
    for p in parts {
        assert!(e.contains(p), "`{p}` missing in: {e}");
    }
}

/// `rlgd strip` on a config and an input file written from text.
fn strip_file(cfg_text: &str, input_name: &str, input_text: &str) -> (tempfile::TempDir, Output) {
    let d = tmp();
    let cfg = write(d.path(), "c.toml", cfg_text);
    let raw = write(d.path(), input_name, input_text);
    let out = d.path().join("o.csv");
    let o = rlgd(&[
        "strip",
        "--config",
        cfg.to_str().unwrap(),
        "--input",
        raw.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "-q",
    ]);
    (d, o)
}

fn strip_with(cfg_text: &str, raw_text: &str) -> (tempfile::TempDir, Output) {
    strip_file(cfg_text, "r.csv", raw_text)
}

#[test]
fn bad_csv_number_names_file_line_and_column() {
    let _turn = common::turn();
    let (_d, o) = strip_with(CONFIG, &RAW.replace("10,20,30", "10,2x0,30"));
    assert_fails_naming(&o, &["r.csv", "line 3", "rlg_y"]);
}

#[test]
fn bad_csv_column_count_names_the_line() {
    let _turn = common::turn();
    let (_d, o) = strip_with(CONFIG, &RAW.replace("10,20,30,11,21,31", "10,20,30,11,21"));
    assert_fails_naming(&o, &["r.csv", "line 3"]);
}

#[test]
fn bad_csv_without_header_fails() {
    let _turn = common::turn();
    let (_d, o) = strip_with(CONFIG, "0,0.0005,118,-37,12,117,-36,12\n");
    assert_fails_naming(&o, &["r.csv", "line 1"]);
}

#[test]
fn bad_csv_nan_time_fails() {
    let _turn = common::turn();
    let (_d, o) = strip_with(CONFIG, &RAW.replace("1,0.001,", "1,NaN,"));
    assert_fails_naming(&o, &["r.csv", "line 3", "t_s"]);
}

#[test]
fn bad_config_unknown_key_names_it_and_its_line() {
    let _turn = common::turn();
    let (_d, o) = strip_with(
        &CONFIG.replace("rate_hz = 2000.0", "rate_hz = 2000.0\nrate_hx = 1"),
        RAW,
    );
    assert_fails_naming(&o, &["c.toml:3", "rate_hx"]);
}

#[test]
fn bad_config_dither_at_or_above_nyquist() {
    let _turn = common::turn();
    for f in ["1000.0", "1200.0"] {
        let (_d, o) = strip_with(
            &CONFIG.replace("dither_hz = 617.0", &format!("dither_hz = {f}")),
            RAW,
        );
        assert_fails_naming(&o, &["c.toml:15", "axis.z.dither_hz", "rate_hz/2"]);
    }
}

#[test]
fn bad_config_window_shorter_than_two_cycles() {
    let _turn = common::turn();
    let cfg = format!("{CONFIG}\n[estimator]\nwindow_s = 0.003\n");
    let (_d, o) = strip_with(&cfg, RAW);
    assert_fails_naming(&o, &["c.toml:20", "estimator.window_s", "2 dither cycles"]);
}

#[test]
fn bad_config_nan_anywhere() {
    let _turn = common::turn();
    for (from, to, key, line) in [
        (
            "rate_hz = 2000.0",
            "rate_hz = nan",
            "sampling.rate_hz",
            "c.toml:2",
        ),
        (
            "vf_pulse_arcsec = 1.0",
            "vf_pulse_arcsec = nan",
            "axis.z.vf_pulse_arcsec",
            "c.toml:17",
        ),
    ] {
        let (_d, o) = strip_with(&CONFIG.replace(from, to), RAW);
        assert_fails_naming(&o, &[line, key]);
    }
    let (_d, o) = strip_with(&format!("{CONFIG}\n[estimator]\ngain_tau_s = nan\n"), RAW);
    assert_fails_naming(&o, &["c.toml:20", "estimator.gain_tau_s", "NaN"]);
}

#[test]
fn bad_config_wrong_type_and_missing_axis() {
    let _turn = common::turn();
    let (_d, o) = strip_with(
        &CONFIG.replace("dither_hz = 412.0", "dither_hz = \"412\""),
        RAW,
    );
    assert_fails_naming(&o, &["c.toml:5", "axis.x.dither_hz"]);
    let cut = CONFIG.split("[axis.z]").next().unwrap();
    let (_d, o) = strip_with(cut, RAW);
    assert_fails_naming(&o, &["c.toml:4", "axis.z"]);
}

#[test]
fn bad_config_realtime_priority_out_of_range() {
    let _turn = common::turn();
    let cfg = format!("{CONFIG}\n[realtime.driver]\npriority = 0\n");
    let (_d, o) = strip_with(&cfg, RAW);
    assert_fails_naming(&o, &["c.toml:20", "realtime.driver.priority"]);
    let cfg = format!("{CONFIG}\n[realtime.fusion]\nmlockal = true\n");
    let (_d, o) = strip_with(&cfg, RAW);
    assert_fails_naming(&o, &["c.toml:20", "mlockal"]);
}

#[test]
fn bad_config_equal_dither_frequencies() {
    let _turn = common::turn();
    let (_d, o) = strip_with(
        &CONFIG.replace("dither_hz = 523.0", "dither_hz = 414.0"),
        RAW,
    );
    assert_fails_naming(&o, &["c.toml:10", "axis.y.dither_hz"]);
}

#[test]
fn unknown_input_extension_is_refused() {
    let _turn = common::turn();
    let (_d, o) = strip_file(CONFIG, "r.dat", RAW);
    assert_fails_naming(&o, &["r.dat", "--format"]);
}

#[test]
fn truncated_candump_line_names_the_line() {
    let _turn = common::turn();
    let log = "(1700000000.000500) can0 100#0000760012000C00\n(1700000000.000500) can0 101#0000760012000C00\n(1700000000.001000) can0 100#01007\n";
    let (_d, o) = strip_file(CONFIG, "r.log", log);
    assert_fails_naming(&o, &["r.log", "line 3"]);
}

#[test]
fn check_config_prints_effective_settings() {
    let _turn = common::turn();
    let o = rlgd(&["check-config"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("window = \"rectangular\"") && out.contains("window_s = 0.25"),
        "{out}"
    );
}

#[test]
fn check_config_fills_in_every_default_of_a_file() {
    let _turn = common::turn();
    let d = tmp();
    let f = write(
        d.path(),
        "c.toml",
        &format!("{CONFIG}\n[log]\nlevel = \"info\"\n"),
    );
    let o = rlgd(&["check-config", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for line in [
        "rate_hz = 2000.0",
        "dither_hz = 617.0",
        "window_s = 0.25",
        "gain_tau_s = 2.0",
        "max_freq_offset_hz = 5.0",
        "[realtime.fusion]",
        "mlockall = false",
        "# late_ms: default min(100 ms, 200 periods) = 100 ms",
        "level = \"info\"",
        "max_rate_dps = 1000.0",
    ] {
        assert!(
            out.lines().any(|l| l.trim() == line),
            "`{line}` not in:\n{out}"
        );
    }
    // without [log]: the default level
    let f = write(d.path(), "d.toml", CONFIG);
    let o = rlgd(&["check-config", f.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("level = \"warn\""));
}

#[test]
fn bad_log_level_names_file_line_and_key() {
    let _turn = common::turn();
    let d = tmp();
    let f = write(
        d.path(),
        "c.toml",
        &format!("{CONFIG}\n[log]\nlevel = \"inof\"\n"),
    );
    let o = rlgd(&["check-config", f.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("c.toml:20: log.level: `inof` is not a level"),
        "{e}"
    );
}

#[test]
fn help_teaches() {
    let _turn = common::turn();
    let o = rlgd(&["strip", "--help"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("--method") && out.contains("Example"), "{out}");
}

/// Runs `rlgd args` on iceoryx2 prefix `p`, lists every `rlgd-` node alive
/// at any poll while it runs (polled every few ms until it exits) and counts
/// what arrives on `rate` meanwhile (samples of a stopped publisher are gone).
fn run_watched(p: &str, args: &[&str], rate: &Inbox<StrippedRate>) -> (Output, Vec<String>, usize) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(args)
        .env("RLGD_IOX2_PREFIX", p)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rlgd runs");
    let mut pipe = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut err = Vec::new();
        let _ = std::io::Read::read_to_end(&mut pipe, &mut err);
        err
    });
    let ctx = IpcContext::with_prefix(p).expect("prefix");
    let mut seen: Vec<String> = Vec::new();
    let mut published = 0;
    let t = std::time::Instant::now();
    let status = loop {
        while rate.receive().expect("receive").is_some() {
            published += 1;
        }
        for name in ctx.alive_node_names() {
            if name.starts_with("rlgd-") && !seen.contains(&name) {
                seen.push(name);
            }
        }
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if t.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("rlgd {args:?} did not exit within 60 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stderr = reader.join().expect("stderr reader");
    (
        Output {
            status,
            stdout: Vec::new(),
            stderr,
        },
        seen,
        published,
    )
}

#[test]
fn run_refuses_every_invalid_config_without_starting_a_stage() {
    let _turn = common::turn();
    let p = common::prefix("cli");
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-cli-watch")
        .expect("node");
    let rate = Inbox::open(&node, &RATE, 256).expect("rlg/rate");
    let cut = CONFIG.split("[axis.z]").next().unwrap();
    let cases: [(&str, String, &[&str]); 8] = [
        (
            "unknown key",
            CONFIG.replace("rate_hz = 2000.0", "rate_hz = 2000.0\nrate_hx = 1"),
            &["c.toml:3", "rate_hx"],
        ),
        (
            "wrong type",
            CONFIG.replace("dither_hz = 412.0", "dither_hz = \"412\""),
            &["c.toml:5", "axis.x.dither_hz"],
        ),
        (
            "out of range",
            CONFIG.replace("rate_hz = 2000.0", "rate_hz = 50.0"),
            &["c.toml:2", "sampling.rate_hz", "100..=100000"],
        ),
        (
            "out of range (optional section)",
            format!("{CONFIG}\n[fusion]\nlate_ms = 5\n"),
            &["c.toml:20", "fusion.late_ms"],
        ),
        (
            "missing axis",
            cut.to_string(),
            &["c.toml:4", "axis.z", "missing"],
        ),
        (
            "NaN",
            CONFIG.replace("vf_pulse_arcsec = 1.0", "vf_pulse_arcsec = nan"),
            &["c.toml:17", "axis.z.vf_pulse_arcsec"],
        ),
        (
            "NaN (optional section)",
            format!("{CONFIG}\n[can]\nmax_rate_dps = nan\n"),
            &["c.toml:20", "can.max_rate_dps"],
        ),
        (
            "missing DBC",
            format!("{CONFIG}\n[can]\ndbc = \"missing.dbc\"\n"),
            &["c.toml:20", "can.dbc", "missing.dbc"],
        ),
    ];
    for (what, text, parts) in cases {
        let d = tmp();
        let cfg = write(d.path(), "c.toml", &text);
        let cfg = cfg.to_str().unwrap();
        let o = rlgd(&["check-config", cfg]);
        assert_fails_naming(&o, parts);
        let (o, seen, published) = run_watched(
            &p,
            &["run", "--config", cfg, "--duration", "3", "--quiet"],
            &rate,
        );
        assert_fails_naming(&o, parts);
        assert!(seen.is_empty(), "{what}: stages started: {seen:?}");
        assert_eq!(published, 0, "{what}: nothing published");
    }
    // a recording that cannot be opened: refused before any stage as well
    let d = tmp();
    let cfg = write(d.path(), "c.toml", CONFIG);
    let run_good_config = |extra: &[&str]| {
        let mut args = vec!["run", "--quiet", "--config", cfg.to_str().unwrap()];
        args.extend_from_slice(extra);
        run_watched(&p, &args, &rate)
    };
    let missing = d.path().join("missing.csv");
    let (o, seen, published) = run_good_config(&["--input", missing.to_str().unwrap()]);
    assert_fails_naming(&o, &["missing.csv", "cannot open"]);
    assert!(seen.is_empty(), "missing input: stages started: {seen:?}");
    assert_eq!(published, 0, "missing input: nothing published");
    // the watch does see a pipeline that starts (so the checks above can fail)
    let (o, seen, published) = run_good_config(&["--duration", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for stage in ["rlgd-supervisor", "rlgd-fusion", "rlgd-driver"] {
        assert!(
            seen.iter().any(|s| s == stage),
            "{stage} not seen: {seen:?}"
        );
    }
    assert!(published > 0, "the good run published");
}
