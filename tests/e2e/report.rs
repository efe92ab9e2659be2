//! `rlgd report` as a user runs it: real processes on a 30 s simulated
//! recording.
//!
//! * `numbers_*`: the table's numbers against errors recomputed here from
//!   `rlgd strip`'s CSV of each method and the truth CSV;
//! * `figures_*`: every PNG exists, decodes, has its size and real content;
//! * `scenario_*`: `--scenario` in memory gives the recording's numbers;
//! * `without_truth_*`, `bad_*`: the reference without truth, bad input.

use crate::common;
use rlg_types::Axis;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const WARMUP_S: f64 = 5.0;
const SEED: &str = "3";

fn rlgd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(args)
        .output()
        .expect("rlgd runs")
}

fn ok(args: &[&str]) -> Output {
    let o = rlgd(args);
    assert!(
        o.status.success(),
        "rlgd {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `rlgd sim --scenario maneuver --duration 30` into `dir/rec`.
fn simulate(dir: &Path) -> PathBuf {
    let rec = dir.join("rec");
    ok(&[
        "sim",
        "--scenario",
        "maneuver",
        "--duration",
        "30",
        "--seed",
        SEED,
        "--out",
        s(&rec),
        "-q",
    ]);
    rec
}

/// `rlgd CMD --config rec/config.toml --input rec/INPUT` and `more`.
fn on_recording(cmd: &str, rec: &Path, input: &str, more: &[&str]) -> Vec<String> {
    let mut v = vec![
        cmd.to_string(),
        "--config".into(),
        s(&rec.join("config.toml")).into(),
        "--input".into(),
        s(&rec.join(input)).into(),
    ];
    v.extend(more.iter().map(|x| x.to_string()));
    v
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// `rlgd report` on the recording (with its truth unless `truth` is false).
fn report(rec: &Path, input: &str, truth: bool, out: &Path) {
    let t = rec.join("truth.csv");
    let mut more = vec!["--out", s(out), "-q"];
    if truth {
        more.extend(["--truth", s(&t)]);
    }
    let o = ok(&strs(&on_recording("report", rec, input, &more)));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        out.join("report.md").display().to_string(),
        "the binary prints the report's path"
    );
}

/// Rows of a numeric CSV by header name.
fn read_csv(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).expect("read csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// `metrics.csv`: (method, axis) -> column -> value (empty cells absent).
fn metrics(p: &Path) -> HashMap<(String, String), HashMap<String, f64>> {
    let text = std::fs::read_to_string(p).expect("read metrics");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let mut m = HashMap::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let mut v = HashMap::new();
        for (h, x) in header.iter().zip(&f).skip(3) {
            if let Ok(x) = x.parse::<f64>() {
                v.insert(h.to_string(), x);
            }
        }
        m.insert((f[1].to_string(), f[2].to_string()), v);
    }
    m
}

/// Errors recomputed from a stripped CSV and the truth CSV, per axis:
/// (max, rms, drift slope pulses/s, residual dither counts, samples).
struct Recomputed {
    max: [f64; 3],
    rms: [f64; 3],
    slope: [f64; 3],
    residual: [f64; 3],
    n: usize,
}

/// The test's own implementation of the report's definitions: error in
/// pulses after the warm-up, `offset` removed; the least-squares slope by
/// the textbook two-pass formula; the residual as `|2/n sum x e^{-jwk}|`
/// over 1 s blocks at the block's mean true dither frequency.
fn recompute(stripped: &Path, truth: &Path, arcsec: [f64; 3], offset: [f64; 3]) -> Recomputed {
    let (sh, srows) = read_csv(stripped);
    let (th, trows) = read_csv(truth);
    assert_eq!(srows.len(), trows.len(), "one stripped row per truth row");
    let w: [f64; 3] = arcsec.map(|a| a * std::f64::consts::PI / 648_000.0);
    let mut sum = [0.0f64; 3];
    let mut errs: [Vec<(f64, f64)>; 3] = Default::default();
    let mut block: [Vec<f64>; 3] = Default::default();
    let mut wsum = [0.0f64; 3];
    let mut amp = [0.0f64; 3];
    let mut blocks = 0usize;
    for (sr, tr) in srows.iter().zip(&trows) {
        assert_eq!(sr[col(&sh, "seq")], tr[col(&th, "seq")]);
        let t = sr[col(&sh, "t_s")];
        for a in 0..3 {
            let ax = Axis::ALL[a];
            let d = sr[col(&sh, &format!("dtheta_{ax}"))];
            sum[a] += d;
            if t >= WARMUP_S {
                let e = (sum[a] - tr[col(&th, &format!("theta_{ax}"))]) / w[a] - offset[a];
                errs[a].push((t, e));
                block[a].push(d / w[a]);
                wsum[a] +=
                    std::f64::consts::TAU * tr[col(&th, &format!("dither_hz_{ax}"))] / 2000.0;
            }
        }
        if block[0].len() == 2000 {
            blocks += 1;
            for a in 0..3 {
                let wa = wsum[a] / 2000.0;
                let (mut re, mut im) = (0.0, 0.0);
                for (k, v) in block[a].iter().enumerate() {
                    re += v * (wa * k as f64).cos();
                    im -= v * (wa * k as f64).sin();
                }
                amp[a] += 2.0 * (re * re + im * im).sqrt() / 2000.0;
                block[a].clear();
                wsum[a] = 0.0;
            }
        }
    }
    let mut out = Recomputed {
        max: [0.0; 3],
        rms: [0.0; 3],
        slope: [0.0; 3],
        residual: amp.map(|x| x / blocks as f64),
        n: errs[0].len(),
    };
    for a in 0..3 {
        let e = &errs[a];
        let n = e.len() as f64;
        out.max[a] = e.iter().map(|x| x.1.abs()).fold(0.0, f64::max);
        out.rms[a] = (e.iter().map(|x| x.1 * x.1).sum::<f64>() / n).sqrt();
        let mt = e.iter().map(|x| x.0).sum::<f64>() / n;
        let me = e.iter().map(|x| x.1).sum::<f64>() / n;
        let num: f64 = e.iter().map(|x| (x.0 - mt) * (x.1 - me)).sum();
        let den: f64 = e.iter().map(|x| (x.0 - mt) * (x.0 - mt)).sum();
        out.slope[a] = num / den;
    }
    out
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want.abs().max(1e-9),
        "{what}: report {got}, recomputed {want}"
    );
}

fn rlg_arcsec(rec: &Path) -> [f64; 3] {
    let text = std::fs::read_to_string(rec.join("config.toml")).expect("config");
    let v: Vec<f64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("rlg_pulse_arcsec = "))
        .map(|x| x.parse().expect("number"))
        .collect();
    [v[0], v[1], v[2]]
}

#[test]
fn numbers_match_errors_recomputed_from_each_methods_strip_output() {
    let _turn = common::turn();
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = simulate(dir.path());
    let out = dir.path().join("report");
    report(&rec, "raw.csv", true, &out);
    let m = metrics(&out.join("metrics.csv"));
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    let arcsec = rlg_arcsec(&rec);
    let get = |method: &str, a: usize, c: &str| -> f64 {
        m[&(method.to_string(), Axis::ALL[a].to_string())][c]
    };
    for method in [
        "estimator",
        "paper",
        "std-ratio",
        "differentiation",
        "trapping",
    ] {
        let csv = dir.path().join(format!("{method}.csv"));
        let more = ["--output", s(&csv), "--method", method, "-q"];
        ok(&strs(&on_recording("strip", &rec, "raw.csv", &more)));
        // trapping's start constant (its RLG sum carries the dither angle at
        // t = 0) is the report's: checked for plausibility, then used
        let offset: [f64; 3] = std::array::from_fn(|a| {
            if method == "trapping" {
                let c = get("trapping", a, "offset_pulses");
                assert!(
                    c.abs() < 150.0,
                    "start constant {c} beyond a dither amplitude"
                );
                c
            } else {
                assert_eq!(
                    get(method, a, "offset_pulses"),
                    0.0,
                    "{method}: no constant vs truth"
                );
                0.0
            }
        });
        let r = recompute(&csv, &rec.join("truth.csv"), arcsec, offset);
        for a in 0..3 {
            let what = |c: &str| format!("{method} axis {a} {c}");
            assert_eq!(get(method, a, "n") as usize, r.n, "{}", what("n"));
            // deg/h = pulses/s x arcsec per pulse
            for (c, want, rel) in [
                ("max_pulses", r.max[a], 1e-9),
                ("rms_pulses", r.rms[a], 1e-9),
                ("max_arcsec", r.max[a] * arcsec[a], 1e-9),
                ("rms_arcsec", r.rms[a] * arcsec[a], 1e-9),
                ("drift_deg_h", r.slope[a] * arcsec[a], 1e-6),
                ("residual_counts", r.residual[a], 1e-9),
            ] {
                close(get(method, a, c), want, rel, &what(c));
            }
        }
        let rate = get(method, 0, "output_rate_hz");
        if method == "trapping" {
            // one output per dither cycle: the axes' true frequencies
            for (a, f) in [413.5, 521.7, 618.7].iter().enumerate() {
                let got = get(method, a, "output_rate_hz");
                assert!((got - f).abs() < 2.0, "trapping axis {a}: {got} Hz");
            }
        } else {
            assert_eq!(rate, 2000.0, "{method}: every sample");
        }
        // the markdown row shows the same maxima
        let label = match method {
            "estimator" => "rlgd estimator",
            "paper" => "paper's batch LSE (fixed f)",
            "std-ratio" => "STD ratio (eq. 1)",
            "differentiation" => "differentiation [8]",
            _ => "trapping, held at INS rate",
        };
        let cells = r.max.map(rlg_report::fmt_num).join(" / ");
        assert!(
            md.contains(&format!("| {label} | {cells} |")),
            "report.md has no row `| {label} | {cells} |`"
        );
    }
    // every method's row, the oracle's and trapping at its cycle ends
    for label in [
        "| rlgd estimator |",
        "| oracle (true K, bias, phase) |",
        "| paper's batch LSE (fixed f) |",
        "| STD ratio (eq. 1) |",
        "| differentiation [8] |",
        "| trapping, held at INS rate |",
        "| trapping, at cycle ends |",
    ] {
        assert_eq!(md.matches(label).count(), 1, "{label}");
    }
    assert!(md.contains("## Definitions"));
    // the estimator is at the oracle's floor; trapping lags a cycle at INS
    // rate but is exact at its own instants
    for a in 0..3 {
        assert!(get("estimator", a, "max_pulses") < 3.0);
        assert!(get("oracle", a, "max_pulses") < 3.0);
        assert!(get("trapping", a, "max_pulses") > 100.0);
        assert!(get("trapping-cycles", a, "max_pulses") < 3.0);
        let lag = get("trapping", a, "lag_fit_ms");
        let half_cycle = get("trapping", a, "lag_design_ms");
        assert!(
            (lag - half_cycle).abs() < 0.1 * half_cycle,
            "axis {a}: lag fit {lag} ms vs {half_cycle}"
        );
        assert!(
            get("estimator", a, "lag_fit_ms").abs() < 0.01,
            "the estimator has no lag"
        );
    }
}

/// Width, height, distinct colours and the fraction of non-white pixels.
fn png_stats(p: &Path) -> (u32, u32, usize, f64) {
    let file = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut dec = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("PNG header");
    let mut buf = vec![0u8; dec.output_buffer_size().expect("buffer size")];
    let info = dec.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let px = &buf[..info.buffer_size()];
    let mut colors = std::collections::HashSet::new();
    let mut ink = 0usize;
    for c in px.chunks_exact(3) {
        colors.insert((c[0], c[1], c[2]));
        if c != [255, 255, 255] {
            ink += 1;
        }
    }
    (
        info.width,
        info.height,
        colors.len(),
        ink as f64 / (px.len() / 3) as f64,
    )
}

#[test]
fn figures_are_nontrivial_pngs_of_their_size() {
    let _turn = common::turn();
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = simulate(dir.path());
    let out = dir.path().join("report");
    report(&rec, "raw.csv", true, &out);
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for (name, size) in [
        ("angle", (1200, 700)),
        ("start-end", (1200, 800)),
        ("rapid", (1200, 650)),
        ("estimates", (1200, 900)),
        ("spectrum", (1200, 420)),
    ] {
        let file = format!("raw-{name}.png");
        let (w, h, colors, ink) = png_stats(&out.join(&file));
        assert_eq!((w, h), size, "{file}");
        // curves in several colours, anti-aliased text and grid
        assert!(colors > 200, "{file}: only {colors} colours");
        assert!(
            ink > 0.05 && ink < 0.9,
            "{file}: {:.1} % drawn",
            100.0 * ink
        );
        assert!(
            md.contains(&format!("![{file}]({file})")),
            "report.md links {file}"
        );
    }
}

#[test]
fn scenario_in_memory_gives_the_numbers_of_its_recording() {
    let _turn = common::turn();
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = simulate(dir.path());
    let from_files = dir.path().join("files");
    report(&rec, "raw.csv", true, &from_files);
    let in_memory = dir.path().join("memory");
    ok(&[
        "report",
        "--scenario",
        "maneuver",
        "--duration",
        "30",
        "--seed",
        SEED,
        "--out",
        s(&in_memory),
        "-q",
    ]);
    let a = metrics(&from_files.join("metrics.csv"));
    let b = metrics(&in_memory.join("metrics.csv"));
    assert_eq!(a.len(), b.len());
    for ((method, axis), va) in &a {
        let vb = &b[&(method.clone(), axis.clone())];
        // the oracle and the residual use the truth's parameters, written
        // to 10 digits in truth.csv; the angles are exact
        for c in ["max_pulses", "rms_pulses", "drift_deg_h", "output_rate_hz"] {
            if method == "oracle" && c != "output_rate_hz" {
                continue;
            }
            if let (Some(x), Some(y)) = (va.get(c), vb.get(c)) {
                close(*x, *y, 1e-12, &format!("{method} {axis} {c}"));
            }
        }
    }
    assert!(in_memory.join("maneuver-rapid.png").exists());
}

#[test]
fn without_truth_errors_are_against_trapping_and_the_oracle_is_left_out() {
    let _turn = common::turn();
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = simulate(dir.path());
    let out = dir.path().join("report");
    // candump input: the first CAN pair only sets the counter baseline
    report(&rec, "raw.log", false, &out);
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(md.contains("no truth: errors are measured against trapping at whole dither cycles"));
    assert!(!md.contains("| oracle"));
    assert!(!md.contains("| trapping, at cycle ends"));
    assert!(md.contains("| trapping, held at INS rate | reference |"));
    let m = metrics(&out.join("metrics.csv"));
    assert!(m.keys().all(|(method, _)| method != "oracle"));
    for a in Axis::ALL {
        let e = &m[&("estimator".to_string(), a.to_string())];
        // trapping's own error at its cycle ends is part of this
        assert!(e["max_pulses"] < 4.0, "axis {a}: {}", e["max_pulses"]);
        assert!(!e.contains_key("lag_fit_ms"), "no lag fit without truth");
    }
    for name in ["angle", "start-end", "rapid", "estimates", "spectrum"] {
        assert!(out.join(format!("raw-{name}.png")).exists(), "{name}");
    }
}

#[test]
fn bad_truth_names_the_file_and_fails() {
    let _turn = common::turn();
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = simulate(dir.path());
    // drop truth rows 1000.. : the recording outruns its truth
    let truth = std::fs::read_to_string(rec.join("truth.csv")).expect("truth");
    let short: String = truth.lines().take(1000).map(|l| format!("{l}\n")).collect();
    let bad = dir.path().join("short_truth.csv");
    std::fs::write(&bad, short).expect("write");
    let out = dir.path().join("report");
    let more = ["--truth", s(&bad), "--out", s(&out), "-q"];
    let o = rlgd(&strs(&on_recording("report", &rec, "raw.csv", &more)));
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("short_truth.csv") && err.contains("ends before seq 999"),
        "{err}"
    );
    // a scenario and a recording at once
    let o = rlgd(&[
        "report",
        "--scenario",
        "paper",
        "--input",
        "x.csv",
        "--out",
        "y",
    ]);
    assert!(!o.status.success());
}
