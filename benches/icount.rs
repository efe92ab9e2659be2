//! Instruction counts of the estimator's per-sample work under callgrind,
//! checked against a committed budget (`benches/icount-budget.toml`; see
//! `benches/README.md`). Counts, not seconds: the same binary on the same
//! inputs executes the same instructions however loaded the machine is.
//!
//! ```sh
//! benches/icount.sh            # measure, compare with the budget; exit 1 over it
//! benches/icount.sh --update   # re-baseline: write the measured counts as the budget
//! ```
//!
//! The binary runs itself once per case under `valgrind --tool=callgrind
//! --collect-atstart=no --toggle-collect=icount_<case>`: only what executes
//! inside that case's `#[no_mangle] #[inline(never)]` function (and
//! everything it calls) is counted, so the simulation and the warm-up before
//! it cost nothing. The child prints how many samples the function processed;
//! the parent divides callgrind's `totals:` by that.
//!
//! Cases (simulated `static` gyro, x axis, 2 kHz, default settings, 500-row
//! rectangular window):
//!
//! * `fit`: `SlidingFit::<4>::push` + `solve` alone (rows `[cos, sin, 1, 0]`
//!   at the nominal frequency), window already full, 2000 rows.
//! * `update`: `AxisEstimator::update`, converged on 10 s of data, the next
//!   2000 samples. 2000 rows = one refresh of the fit's sums (every 4
//!   windows), so the refresh is in each count in proportion.
//! * `span8`: the same converged estimator, then the next 2000 periods as
//!   250 latched samples of 8 periods each (7 lost frames before each,
//!   `RawSample::latch`), per latched sample (8 one-period updates + the
//!   split). Every sample latched keeps the refresh in proportion; a mix
//!   with one-period samples would put it in the count or not, depending on
//!   where the refresh falls.
//! * `warmup`: a cold estimator, samples 600..1600 (window full, still
//!   `Warming`: rows are buffered for the replay).
//! * `converge`: the one sample that declares convergence on a cold start
//!   (the warm-up replay).

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use gyro_sim::{Scenario, Simulator};
use rlg_estimator::lse::{Row, SlidingFit};
use rlg_estimator::osc::Osc;
use rlg_estimator::{
    AxisEstimator, AxisInput, AxisOutput, EstimatorConfig, EstimatorSettings, Reason, State,
};
use rlg_types::RawSample;

/// Axis of the simulated gyro (x).
const AXIS: usize = 0;
const SEED: u64 = 7;
/// Simulated time fed before the converged cases, s.
const WARM_S: f64 = 10.0;
/// Samples measured in `fit` and `update`.
const MEASURED: usize = 2000;
/// `span8`: periods of each latched sample, and how many are measured
/// (`SPAN * SPAN_COUNT` = `MEASURED` periods: the fit's sums are refreshed
/// once, as in `update`).
const SPAN: usize = 8;
const SPAN_COUNT: usize = 250;
/// `warmup`: the samples `WARMUP_FROM..WARMUP_TO` of a cold start.
const WARMUP_FROM: usize = 600;
const WARMUP_TO: usize = 1600;
/// Budget margin written by `--update` when the budget file has none, %.
const DEFAULT_MARGIN_PCT: f64 = 3.0;

/// The cases, in report order, with a one-line description.
const CASES: [(&str, &str); 5] = [
    ("fit", "SlidingFit::<4>::push + solve (500 rows)"),
    ("update", "AxisEstimator::update, converged"),
    ("span8", "update of a sample covering 8 periods"),
    ("warmup", "update while warming (window full)"),
    ("converge", "the converging sample (cold start)"),
];

// ---------------------------------------------------------------- child ---

struct Data {
    cfg: EstimatorConfig,
    raw: Vec<RawSample>,
}

/// The first `samples` samples of the simulated gyro (and a few more).
fn data(samples: usize) -> Data {
    let mut sim = Scenario::Static.config(SEED);
    sim.duration_s = (samples + 10) as f64 / sim.rate_hz;
    let a = &sim.axes[AXIS];
    let settings = EstimatorSettings::with_defaults(
        sim.rate_hz,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    );
    let cfg = EstimatorConfig::new(settings).expect("valid settings");
    let raw = Simulator::new(&sim)
        .expect("valid simulator config")
        .map(|(s, _)| s)
        .collect();
    Data { cfg, raw }
}

fn input(s: &RawSample) -> AxisInput {
    AxisInput::from_sample(s, rlg_types::Axis::ALL[AXIS])
}

/// Samples of `WARM_S` s at the simulated rate, without simulating.
fn warm_len() -> usize {
    (WARM_S * Scenario::Static.config(SEED).rate_hz).round() as usize
}

/// An estimator fed the first `WARM_S` s, asserted converged.
fn converged(d: &Data) -> AxisEstimator {
    let mut est = AxisEstimator::new(d.cfg.clone());
    for s in &d.raw[..warm_len()] {
        est.update(input(s));
    }
    assert_eq!(
        est.state(),
        State::Converged,
        "not converged after {WARM_S} s"
    );
    est
}

fn healthy(o: &AxisOutput) -> bool {
    o.state == State::Converged && o.reason == Reason::Ok
}

#[no_mangle]
#[inline(never)]
pub fn icount_fit(fit: &mut SlidingFit<4>, rows: &[Row<4>]) {
    for &r in rows {
        fit.push(black_box(r));
        let _ = black_box(fit.solve());
    }
}

#[no_mangle]
#[inline(never)]
pub fn icount_update(est: &mut AxisEstimator, inputs: &[AxisInput]) -> usize {
    let mut bad = 0;
    for &i in inputs {
        let o = est.update(black_box(i));
        bad += usize::from(!healthy(&black_box(o)));
    }
    bad
}

// The bodies of these functions must differ: LLVM merges identical
// functions, and the merged one's symbol no longer marks a call of its own
// (`measure` fails with "nothing counted" then).

#[no_mangle]
#[inline(never)]
pub fn icount_span8(est: &mut AxisEstimator, i: AxisInput) -> bool {
    let o = est.update(black_box(i));
    healthy(&o) && o.valid
}

#[no_mangle]
#[inline(never)]
pub fn icount_warmup(est: &mut AxisEstimator, inputs: &[AxisInput]) {
    for &i in inputs {
        black_box(est.update(black_box(i)));
    }
}

#[no_mangle]
#[inline(never)]
pub fn icount_converge(est: &mut AxisEstimator, i: AxisInput) -> State {
    est.update(black_box(i)).state
}

/// Rows `[cos, sin, 1, 0]` (one period each) at the nominal frequency, as
/// the estimator builds them for one-period samples.
fn rows(d: &Data) -> Vec<Row<4>> {
    let mut osc = Osc::new(d.cfg.omega0);
    d.raw
        .iter()
        .map(|s| {
            osc.step();
            let i = input(s);
            Row {
                h: [osc.re, osc.im, 1.0, 0.0],
                end: i.seq + 1,
                z: [i.vf as f64, i.rlg as f64],
            }
        })
        .collect()
}

/// Runs `case`, returns (samples counted, a note for the report).
fn child(case: &str) -> (usize, String) {
    match case {
        "fit" => {
            let d = data(warm_len() + MEASURED);
            let rows = rows(&d);
            let w = warm_len();
            let mut fit = SlidingFit::<4>::new(d.cfg.settings.window, d.cfg.n_window);
            for &r in &rows[..w] {
                fit.push(r);
            }
            assert!(fit.is_full() && fit.solve().is_ok());
            icount_fit(&mut fit, &rows[w..w + MEASURED]);
            black_box(&fit);
            (MEASURED, format!("window {} rows", d.cfg.n_window))
        }
        "update" => {
            let d = data(warm_len() + MEASURED);
            let mut est = converged(&d);
            let w = warm_len();
            let inputs: Vec<AxisInput> = d.raw[w..w + MEASURED].iter().map(input).collect();
            let bad = icount_update(&mut est, &inputs);
            black_box(&est);
            (MEASURED, format!("{bad} of {MEASURED} not Converged/Ok"))
        }
        "span8" => {
            let d = data(warm_len() + SPAN_COUNT * SPAN);
            let mut est = converged(&d);
            let w = warm_len();
            let mut bad = 0;
            for block in d.raw[w..w + SPAN_COUNT * SPAN].chunks_exact(SPAN) {
                let mut m = block[0];
                for s in &block[1..] {
                    m.latch(s);
                }
                let i = input(&m);
                assert_eq!(i.span as usize, SPAN);
                bad += usize::from(!icount_span8(&mut est, i));
            }
            black_box(&est);
            (
                SPAN_COUNT,
                format!("{bad} of {SPAN_COUNT} not Converged/Ok/valid"),
            )
        }
        "warmup" => {
            let d = data(WARMUP_TO);
            let mut est = AxisEstimator::new(d.cfg.clone());
            for s in &d.raw[..WARMUP_FROM] {
                est.update(input(s));
            }
            let inputs: Vec<AxisInput> = d.raw[WARMUP_FROM..WARMUP_TO].iter().map(input).collect();
            icount_warmup(&mut est, &inputs);
            assert_eq!(
                est.state(),
                State::Warming,
                "converged inside the warm-up case"
            );
            (
                WARMUP_TO - WARMUP_FROM,
                format!("samples {WARMUP_FROM}..{WARMUP_TO} of a cold start"),
            )
        }
        "converge" => {
            let d = data(warm_len());
            // which sample converges is known only afterwards: find it on a
            // first estimator (not a clone per sample: a clone's warm-up
            // buffer has no spare capacity, which the estimator reads as full)
            let mut probe = AxisEstimator::new(d.cfg.clone());
            let at = d
                .raw
                .iter()
                .position(|s| {
                    probe.update(input(s));
                    probe.state() != State::Warming
                })
                .expect("converged within the simulated time");
            let mut est = AxisEstimator::new(d.cfg.clone());
            for s in &d.raw[..at] {
                est.update(input(s));
            }
            assert_eq!(est.state(), State::Warming);
            icount_converge(&mut est, input(&d.raw[at]));
            assert_eq!(est.state(), State::Converged, "the same sample converges");
            (
                1,
                format!("sample {at} ({:.3} s)", at as f64 / d.cfg.settings.rate_hz),
            )
        }
        _ => panic!("unknown case {case}"),
    }
}

// --------------------------------------------------------------- parent ---

#[derive(Debug, Default, serde::Deserialize)]
struct BudgetFile {
    margin_pct: Option<f64>,
    #[serde(default)]
    cases: BTreeMap<String, BudgetCase>,
}

#[derive(Debug, serde::Deserialize)]
struct BudgetCase {
    instr_per_sample: f64,
    margin_pct: Option<f64>,
}

struct Measured {
    case: &'static str,
    what: &'static str,
    samples: usize,
    total: u64,
    note: String,
}

impl Measured {
    fn per_sample(&self) -> f64 {
        self.total as f64 / self.samples as f64
    }
}

/// `<target>` from `<target>/<profile>/deps/icount-<hash>`.
fn target_dir(exe: &Path) -> PathBuf {
    exe.ancestors()
        .nth(3)
        .map(Path::to_path_buf)
        .unwrap_or_else(std::env::temp_dir)
}

fn measure(exe: &Path, out_dir: &Path, case: &'static str, what: &'static str) -> Measured {
    let out = out_dir.join(format!("callgrind.{case}.out"));
    let run = Command::new("valgrind")
        .args([
            "--tool=callgrind",
            "-q",
            "--collect-atstart=no",
            "--dump-instr=yes",
        ])
        .arg(format!("--toggle-collect=icount_{case}"))
        .arg(format!("--callgrind-out-file={}", out.display()))
        .arg(exe)
        .args(["--child", case])
        .output()
        .expect("valgrind runs (is it installed? `apt-get install -y valgrind`)");
    let stdout = String::from_utf8_lossy(&run.stdout);
    if !run.status.success() {
        eprint!("{}", String::from_utf8_lossy(&run.stderr));
        panic!("case {case}: valgrind exited with {}", run.status);
    }
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("icount-child "))
        .unwrap_or_else(|| panic!("case {case}: no result line in {stdout:?}"));
    let (samples, note) = line.split_once(' ').unwrap_or((line, ""));
    let samples: usize = samples.parse().expect("sample count");
    let text = std::fs::read_to_string(&out).expect("callgrind output");
    let total = text
        .lines()
        .find_map(|l| {
            l.strip_prefix("totals:")
                .or_else(|| l.strip_prefix("summary:"))
        })
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("case {case}: no totals in {}", out.display()));
    assert!(
        total > 0,
        "case {case}: nothing counted (is icount_{case} still a symbol of the binary?)"
    );
    Measured {
        case,
        what,
        samples,
        total,
        note: note.to_string(),
    }
}

fn git(args: &[&str]) -> Option<String> {
    let o = Command::new("git").args(args).output().ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn rustc_version() -> String {
    Command::new(std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into()))
        .arg("--version")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

fn write_budget(path: &Path, old: &BudgetFile, m: &[Measured]) -> std::io::Result<()> {
    let margin = old.margin_pct.unwrap_or(DEFAULT_MARGIN_PCT);
    let commit = git(&["rev-parse", "--short", "HEAD"]).unwrap_or_default();
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| {
            if s.is_empty() {
                ""
            } else {
                " (+ uncommitted changes)"
            }
        })
        .unwrap_or("");
    let mut s = String::new();
    s.push_str(
        "# Instruction budget of the estimator's per-sample work (benches/icount.rs),\n\
         # checked by `.ci/run` (benches/icount.sh): a case fails when its measured\n\
         # instructions per sample exceed instr_per_sample * (1 + margin_pct / 100).\n\
         # Written by `benches/icount.sh --update` (re-baseline); margins are kept.\n",
    );
    s.push_str(&format!(
        "# Measured at {commit}{dirty}, {}.\n\n",
        rustc_version()
    ));
    s.push_str(&format!("margin_pct = {margin:?}\n"));
    for x in m {
        s.push_str(&format!(
            "\n[cases.{}] # {}; {}\ninstr_per_sample = {:.2}\n",
            x.case,
            x.what,
            x.note,
            x.per_sample()
        ));
        if let Some(mp) = old.cases.get(x.case).and_then(|c| c.margin_pct) {
            s.push_str(&format!("margin_pct = {mp:?}\n"));
        }
    }
    std::fs::write(path, s)
}

/// Instruction counts of the estimator's per-sample work under callgrind
/// against benches/icount-budget.toml (benches/icount.sh, benches/README.md).
#[derive(clap::Parser)]
#[command(name = "icount", override_usage = "benches/icount.sh [OPTIONS]")]
struct Opts {
    /// Re-baseline: write the measured counts as the budget.
    #[arg(long)]
    update: bool,
    /// The budget file (default: benches/icount-budget.toml).
    #[arg(long)]
    budget: Option<PathBuf>,
    /// Only these cases (comma-separated: fit, update, span8, warmup, converge).
    #[arg(long, value_delimiter = ',')]
    case: Vec<String>,
    /// Run one case in this process (under valgrind; the parent's call).
    #[arg(long, hide = true)]
    child: Option<String>,
    /// Given by `cargo bench` (the parent runs either way).
    #[arg(long, hide = true)]
    bench: bool,
    /// `cargo test --benches` probes with it: exit at once.
    #[arg(long, hide = true)]
    list: bool,
}

fn parent(o: &Opts) -> ExitCode {
    let update = o.update;
    let budget_path = o.budget.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/icount-budget.toml")
    });
    let only: Vec<&str> = o.case.iter().map(String::as_str).collect();

    let exe = std::env::current_exe().expect("own path");
    let out_dir = target_dir(&exe).join("icount");
    std::fs::create_dir_all(&out_dir).expect("output folder");
    let t0 = std::time::Instant::now();
    let todo: Vec<(&'static str, &'static str)> = CASES
        .iter()
        .copied()
        .filter(|(c, _)| only.is_empty() || only.contains(c))
        .collect();
    // one valgrind per core at a time (the counts do not depend on it)
    let next = std::sync::atomic::AtomicUsize::new(0);
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut measured: Vec<Measured> = std::thread::scope(|sc| {
        let workers: Vec<_> = (0..jobs.min(todo.len()))
            .map(|_| {
                sc.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(c, what)) = todo.get(k) else {
                            break done;
                        };
                        done.push((k, measure(&exe, &out_dir, c, what)));
                    }
                })
            })
            .collect();
        let mut all: Vec<(usize, Measured)> = workers
            .into_iter()
            .flat_map(|w| w.join().expect("a case failed"))
            .collect();
        all.sort_by_key(|(k, _)| *k);
        all.into_iter().map(|(_, m)| m).collect()
    });
    measured.shrink_to_fit();
    let secs = t0.elapsed().as_secs_f64();

    let old: BudgetFile = match std::fs::read_to_string(&budget_path) {
        Ok(t) => toml::from_str(&t).unwrap_or_else(|e| panic!("{}: {e}", budget_path.display())),
        Err(_) if update => BudgetFile::default(),
        Err(e) => {
            println!(
                "icount: no budget at {} ({e}); create it with `benches/icount.sh --update`",
                budget_path.display()
            );
            BudgetFile::default()
        }
    };
    let global_margin = old.margin_pct.unwrap_or(DEFAULT_MARGIN_PCT);

    println!(
        "icount: instructions per sample under callgrind ({} cases, {secs:.1} s; profiles in {})",
        measured.len(),
        out_dir.display()
    );
    println!(
        "{:<9} {:>12} {:>12} {:>8} {:>7}  verdict / note",
        "case", "measured", "budget", "ratio", "limit"
    );
    let mut over = 0;
    let mut missing = 0;
    for m in &measured {
        let v = m.per_sample();
        let b = old.cases.get(m.case);
        let (budget, ratio, limit, verdict) = match b {
            Some(b) => {
                let margin = b.margin_pct.unwrap_or(global_margin);
                let r = v / b.instr_per_sample;
                let verdict = if r > 1.0 + margin / 100.0 {
                    over += 1;
                    "OVER BUDGET"
                } else if r < 1.0 - 2.0 * margin / 100.0 {
                    "ok (well under: re-baseline?)"
                } else {
                    "ok"
                };
                (
                    format!("{:.1}", b.instr_per_sample),
                    format!("{r:.4}"),
                    format!("+{margin}%"),
                    verdict,
                )
            }
            None => {
                missing += 1;
                ("-".into(), "-".into(), "-".into(), "NO BUDGET")
            }
        };
        println!(
            "{:<9} {:>12.1} {:>12} {:>8} {:>7}  {verdict}; {}: {} over {} samples ({})",
            m.case, v, budget, ratio, limit, m.what, m.total, m.samples, m.note
        );
    }
    let get = |c: &str| {
        measured
            .iter()
            .find(|m| m.case == c)
            .map(Measured::per_sample)
    };
    if let (Some(f), Some(u)) = (get("fit"), get("update")) {
        println!(
            "update / fit: {:.2}x in instructions (issue 12 target for the time: <= 1.5x)",
            u / f
        );
    }
    if let (Some(u), Some(s)) = (get("update"), get("span8")) {
        println!(
            "span8 / update: {:.2}x ({SPAN} periods: {:.2}x per period)",
            s / u,
            s / u / SPAN as f64
        );
    }

    if update {
        // keep the budgets of cases not measured this time
        let mut all: Vec<Measured> = Vec::new();
        for &(c, what) in &CASES {
            if let Some(m) = measured.iter().find(|m| m.case == c) {
                all.push(Measured {
                    case: m.case,
                    what: m.what,
                    samples: m.samples,
                    total: m.total,
                    note: m.note.clone(),
                });
            } else if let Some(b) = old.cases.get(c) {
                all.push(Measured {
                    case: c,
                    what,
                    samples: 100,
                    total: (b.instr_per_sample * 100.0).round() as u64,
                    note: "kept".into(),
                });
            }
        }
        write_budget(&budget_path, &old, &all).expect("budget written");
        println!("icount: budget written to {}", budget_path.display());
        return ExitCode::SUCCESS;
    }
    let failed = over + missing;
    if failed > 0 {
        println!(
            "icount: FAIL ({over} over budget, {missing} without one). If the change is \
             meant to cost more, re-baseline with `benches/icount.sh --update` and commit \
             the budget with it."
        );
    }
    println!(
        "icount: {} passed, {failed} failed",
        measured.len() - failed
    );
    if failed > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn main() -> ExitCode {
    let o = <Opts as clap::Parser>::parse();
    if o.list {
        return ExitCode::SUCCESS; // `cargo test --benches` probes with --list
    }
    if let Some(case) = &o.child {
        let (samples, note) = child(case);
        println!("icount-child {samples} {note}");
        return ExitCode::SUCCESS;
    }
    parent(&o)
}
