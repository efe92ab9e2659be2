//! `rlgd report`: the paper's validation (Kim & Shim 2014, Figs. 2-4) for
//! any recording or simulation, with every method compared on the same
//! samples.
//!
//! * [`analysis`]: one pass, every method, the errors and the figures' data
//!   ([`Analyzer`] -> [`RunResult`]); pure.
//! * [`metrics`]: the accumulators behind each number (equations on each).
//! * [`plots`]: the PNGs.
//!
//! * [`Strippers`] ([`Method`]): the three axes' strippers of one method
//!   (an [`AxisStrip`] each), the same per-sample step as `rlgd strip` and
//!   the daemon.
//!
//! [`run`] feeds a run (a simulator preset in memory, or a recording with
//! an optional truth CSV) through an [`Analyzer`] on a second thread, draws
//! the figures and writes `report.md` and `metrics.csv` into the output
//! folder.

// Textbook index loops over the three axes read closer to the equations.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod metrics;
pub mod plots;
mod strippers;

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use gyro_sim::{nominal_config_toml, Scenario, SimError, Simulator};
use rlg_config::{Config, ConfigError};
use rlg_source::{InputFormat, OpenError, RecordingOptions, SourceError};
use rlg_types::{Axis, RawSample, TruthRow};
use rlg_wire::{TruthError, TruthReader};

pub use analysis::{Analyzer, ErrorSummary, MethodId, MethodRow, RunResult};
pub use plots::PlotError;
pub use strippers::{AxisStep, AxisStrip, Method, Strippers};

/// Why `rlgd report` failed; each message names the file or the run.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// `--warmup` is not a finite number >= 0.
    #[error("--warmup: must be a finite number >= 0, got {0}")]
    Warmup(f64),
    /// The output folder could not be created.
    #[error("{}: cannot create folder", .path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An output file could not be written.
    #[error("{}: cannot write", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A preset's simulator refused its configuration.
    #[error("scenario {scenario}")]
    Sim {
        /// The preset.
        scenario: String,
        /// Why.
        source: SimError,
    },
    /// A preset's nominal configuration did not parse (a bug of the preset).
    #[error("scenario {scenario}: nominal configuration")]
    NominalConfig {
        /// The preset.
        scenario: String,
        /// The configuration error.
        source: ConfigError,
    },
    /// The recording's configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The recording could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The recording is malformed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The truth CSV is malformed.
    #[error(transparent)]
    Truth(#[from] TruthError),
    /// The truth CSV ends before the recording.
    #[error("{file}: ends before seq {seq}")]
    TruthEnds {
        /// The truth CSV.
        file: String,
        /// The recording's sample without a truth row.
        seq: u64,
    },
    /// The truth CSV has no row for a sample of the recording.
    #[error("{file}: no row for seq {seq} of the recording (next is {next})")]
    TruthMissing {
        /// The truth CSV.
        file: String,
        /// The recording's sample.
        seq: u64,
        /// The truth's next row.
        next: u64,
    },
    /// The reader thread panicked (a bug).
    #[error("reader thread panicked")]
    ReaderPanicked,
    /// The recording holds no sample.
    #[error("the recording holds no sample")]
    Empty,
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Default warm-up excluded from the errors, s (the estimator tests' value).
pub const DEFAULT_WARMUP_S: f64 = 5.0;

/// What to report on.
#[derive(Debug, Clone)]
pub enum ReportInput {
    /// Simulate in memory (truth known). `paper` runs the paper's two tests:
    /// the 2000 s static run and the maneuver run.
    Scenario {
        /// The preset.
        scenario: Scenario,
        /// Seed.
        seed: u64,
        /// Duration override of every run, s.
        duration_s: Option<f64>,
    },
    /// A recording.
    Recording {
        /// Its configuration (ICD §2).
        config: PathBuf,
        /// Raw CSV or candump log.
        input: PathBuf,
        /// Its format (`None`: from the extension).
        format: Option<InputFormat>,
        /// The truth CSV `rlgd sim` writes, if any.
        truth: Option<PathBuf>,
    },
}

/// Options of `rlgd report`.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// What to report on.
    pub input: ReportInput,
    /// Output folder (created).
    pub out: PathBuf,
    /// Warm-up excluded from the errors, s.
    pub warmup_s: f64,
    /// Progress on stderr (only if it is a terminal).
    pub progress: bool,
    /// The command line, quoted in the report.
    pub command: String,
}

/// One run of a report.
#[derive(Debug, Clone)]
pub struct ReportRun {
    /// File prefix of its figures.
    pub name: String,
    /// Heading.
    pub title: String,
    /// What the data is.
    pub description: String,
    /// The measurements.
    pub result: RunResult,
    /// Its figures (file names in the output folder).
    pub figures: Vec<String>,
    /// Wall time of the analysis, s.
    pub seconds: f64,
}

/// What [`run`] wrote.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// `report.md`.
    pub report_md: PathBuf,
    /// `metrics.csv`.
    pub metrics_csv: PathBuf,
    /// The runs.
    pub runs: Vec<ReportRun>,
    /// Wall time, s.
    pub seconds: f64,
}

/// The runs behind a preset name: `paper` is the paper's two tests.
pub fn scenario_runs(s: Scenario) -> Vec<Scenario> {
    match s {
        Scenario::Paper => vec![Scenario::Paper, Scenario::Maneuver],
        other => vec![other],
    }
}

fn scenario_description(s: Scenario) -> &'static str {
    match s {
        Scenario::Paper => {
            "The paper's long-run test (its Figs. 3-4): the gyro at rest (earth rate and \
             micro-motion) for 2000 s; V/F gain 7-9 % off and drifting, V/F bias warming up \
             with a random walk, pickoff lag 0.7-1.8 deg, dither 1.2-1.7 Hz off nominal."
        }
        Scenario::Maneuver => {
            "The paper's dynamic test (its Fig. 2): 90 deg turns in 0.8 s on each axis in \
             turn plus 6-9 Hz vibration of 2-3 deg, the same gyro."
        }
        Scenario::Vibration => "5-10 Hz vibration of 2-4 deg.",
        Scenario::Static => "The gyro at rest.",
        Scenario::Demo => "Moderate motion (turns every 10 s, 0.5 deg vibration).",
        Scenario::Random => "A gyro drawn from the seed within the ICD ranges, combined motion.",
        Scenario::Realistic => {
            "The paper gyro at rest with a real gyro's behaviour: pulsed drive, phase noise, \
             V/F pickoff noise and nonlinearity, latch jitter and skew, cross-axis coupling."
        }
        Scenario::RealisticManeuver => {
            "The realistic gyro under turns and 6-9 Hz vibration (combined motion)."
        }
    }
}

type Item = Result<(RawSample, Option<TruthRow>)>;

/// A recording's samples joined with their truth rows (by `seq`), the
/// truth's case angle counted from the start of the first sample's interval.
struct Joined {
    src: Box<dyn rlg_source::SampleSource + Send>,
    truth: Option<(TruthReader<std::io::BufReader<std::fs::File>>, String)>,
    prev: Option<TruthRow>,
    pending: Option<TruthRow>,
    base: Option<[f64; 3]>,
}

impl Joined {
    fn next_item(&mut self) -> Option<Item> {
        let s = match self.src.next_sample()? {
            Ok(s) => s,
            Err(e) => return Some(Err(e.into())),
        };
        let Some((tr, file)) = &mut self.truth else {
            return Some(Ok((s, None)));
        };
        loop {
            let row = match self.pending.take() {
                Some(r) => r,
                None => match tr.read_row() {
                    Ok(Some(r)) => r,
                    Ok(None) => {
                        return Some(Err(ReportError::TruthEnds {
                            file: file.clone(),
                            seq: s.seq,
                        }));
                    }
                    Err(e) => return Some(Err(e.into())),
                },
            };
            if row.seq < s.seq {
                self.prev = Some(row);
                continue;
            }
            if row.seq > s.seq {
                return Some(Err(ReportError::TruthMissing {
                    file: file.clone(),
                    seq: s.seq,
                    next: row.seq,
                }));
            }
            // a candump recording starts one sample late: its first sample's
            // interval starts at the previous truth row
            let prev = self.prev.map_or([0.0; 3], |p| p.theta_rad);
            let base = *self.base.get_or_insert(prev);
            let mut r = row;
            for a in 0..3 {
                r.theta_rad[a] -= base[a];
            }
            self.prev = Some(row);
            return Some(Ok((s, Some(r))));
        }
    }
}

const BATCH: usize = 4096;

/// Feeds `produce` (on a second thread) through an [`Analyzer`].
fn analyze(
    cfg: &Config,
    has_truth: bool,
    warmup_s: f64,
    produce: impl FnMut() -> Option<Item> + Send,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<RunResult> {
    let mut produce = produce;
    let mut an = Analyzer::new(cfg, has_truth, warmup_s);
    let (tx, rx) = crossbeam_channel::bounded::<Vec<Item>>(8);
    std::thread::scope(|scope| -> Result<()> {
        let reader = scope.spawn(move || loop {
            let mut batch = Vec::with_capacity(BATCH);
            let mut end = false;
            while batch.len() < BATCH {
                match produce() {
                    Some(Ok(x)) => batch.push(Ok(x)),
                    Some(Err(e)) => {
                        batch.push(Err(e));
                        end = true;
                        break;
                    }
                    None => {
                        end = true;
                        break;
                    }
                }
            }
            if tx.send(batch).is_err() || end {
                return;
            }
        });
        let mut failure = None;
        'outer: for batch in rx {
            let n = batch.len() as u64;
            for item in batch {
                match item {
                    Ok((s, t)) => an.push(&s, t.as_ref()),
                    Err(e) => {
                        failure = Some(e);
                        break 'outer;
                    }
                }
            }
            if let Some(b) = bar {
                b.inc(n);
            }
        }
        reader.join().map_err(|_| ReportError::ReaderPanicked)?;
        failure.map_or(Ok(()), Err)
    })?;
    if an.samples() == 0 {
        return Err(ReportError::Empty);
    }
    Ok(an.finish())
}

fn progress_bar(enabled: bool, len: Option<u64>) -> Option<indicatif::ProgressBar> {
    (enabled && std::io::stderr().is_terminal()).then(|| {
        let (b, tpl) = match len {
            Some(n) => (
                indicatif::ProgressBar::new(n),
                "{bar:40} {pos}/{len} samples {elapsed}/{duration} {msg}",
            ),
            None => (
                indicatif::ProgressBar::new_spinner(),
                "{spinner} {elapsed} {pos} samples ({per_sec}) {msg}",
            ),
        };
        b.set_style(
            indicatif::ProgressStyle::with_template(tpl)
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    })
}

/// Runs `rlgd report`.
pub fn run(o: &ReportOptions) -> Result<ReportSummary> {
    let t0 = Instant::now();
    if !(o.warmup_s.is_finite() && o.warmup_s >= 0.0) {
        return Err(ReportError::Warmup(o.warmup_s));
    }
    std::fs::create_dir_all(&o.out).map_err(|source| ReportError::CreateDir {
        path: o.out.clone(),
        source,
    })?;
    let mut runs = Vec::new();
    match &o.input {
        ReportInput::Scenario {
            scenario,
            seed,
            duration_s,
        } => {
            let list = scenario_runs(*scenario);
            let mut cfgs = Vec::new();
            for s in &list {
                let mut sc = s.config(*seed);
                if let Some(d) = duration_s {
                    sc.duration_s = *d;
                }
                let sim = Simulator::new(&sc).map_err(|source| ReportError::Sim {
                    scenario: s.to_string(),
                    source,
                })?;
                cfgs.push((*s, sc, sim.len()));
            }
            let total = cfgs.iter().map(|c| c.2).sum();
            let bar = progress_bar(o.progress, Some(total));
            for (s, sc, _) in cfgs {
                let cfg = Config::parse(&nominal_config_toml(&sc), &format!("<scenario {s}>"))
                    .map_err(|source| ReportError::NominalConfig {
                        scenario: s.to_string(),
                        source,
                    })?;
                if let Some(b) = &bar {
                    b.set_message(s.name());
                }
                let t1 = Instant::now();
                let mut sim = Simulator::new(&sc).map_err(|source| ReportError::Sim {
                    scenario: s.to_string(),
                    source,
                })?;
                let produce = move || sim.next().map(|(x, t)| Ok((x, Some(TruthRow::from(&t)))));
                let result = analyze(&cfg, true, o.warmup_s, produce, bar.as_ref())?;
                runs.push(ReportRun {
                    name: s.name().to_string(),
                    title: format!("{s}: {:.0} s, seed {seed}", sc.duration_s),
                    description: format!(
                        "{} Simulated in memory; reference: the simulator's truth.",
                        scenario_description(s)
                    ),
                    result,
                    figures: Vec::new(),
                    seconds: t1.elapsed().as_secs_f64(),
                });
            }
            if let Some(b) = bar {
                b.finish_and_clear();
            }
        }
        ReportInput::Recording {
            config,
            input,
            format,
            truth,
        } => {
            let cfg = Config::load(config)?;
            let src = rlg_source::open_recording(
                input,
                &RecordingOptions {
                    format: *format,
                    layout: cfg.can.layout,
                    max_counts_per_period: cfg.max_counts_per_period(),
                    lenient: false,
                },
            )?;
            let truth_reader = match truth {
                Some(p) => Some((TruthReader::open(p)?, p.display().to_string())),
                None => None,
            };
            let has_truth = truth_reader.is_some();
            let mut joined = Joined {
                src,
                truth: truth_reader,
                prev: None,
                pending: None,
                base: None,
            };
            let bar = progress_bar(o.progress, None);
            let t1 = Instant::now();
            let result = analyze(
                &cfg,
                has_truth,
                o.warmup_s,
                move || joined.next_item(),
                bar.as_ref(),
            )?;
            if let Some(b) = bar {
                b.finish_and_clear();
            }
            let name = input
                .file_stem()
                .and_then(|s| s.to_str())
                .filter(|s| !s.is_empty())
                .unwrap_or("recording")
                .to_string();
            runs.push(ReportRun {
                title: format!("{}: {:.0} s", input.display(), result.duration_s),
                description: match truth {
                    Some(t) => format!(
                        "Recording `{}` with config `{}`; reference: the truth in `{}`.",
                        input.display(),
                        config.display(),
                        t.display()
                    ),
                    None => format!(
                        "Recording `{}` with config `{}`; no truth: errors are measured \
                         against trapping at whole dither cycles (each method interpolated to \
                         the cycle end, its constant offset from trapping over the second \
                         after the warm-up removed), so they include trapping's own error and \
                         cannot show a constant offset.",
                        input.display(),
                        config.display()
                    ),
                },
                name,
                result,
                figures: Vec::new(),
                seconds: t1.elapsed().as_secs_f64(),
            });
        }
    }
    for r in &mut runs {
        r.figures = plots::draw_all(&r.result, &o.out, &r.name, &r.title)?;
    }
    let report_md = o.out.join("report.md");
    std::fs::write(&report_md, markdown(o, &runs)).map_err(|source| ReportError::Write {
        path: report_md.clone(),
        source,
    })?;
    let metrics_csv = o.out.join("metrics.csv");
    std::fs::write(&metrics_csv, metrics_csv_text(&runs)).map_err(|source| ReportError::Write {
        path: metrics_csv.clone(),
        source,
    })?;
    tracing::info!(
        runs = runs.len(),
        seconds = t0.elapsed().as_secs_f64(),
        "report written"
    );
    Ok(ReportSummary {
        report_md,
        metrics_csv,
        runs,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// A number in a table cell: 3-4 significant digits, no exponent below 1e6.
pub fn fmt_num(x: f64) -> String {
    let a = x.abs();
    if !x.is_finite() {
        "-".into()
    } else if a == 0.0 {
        "0".into()
    } else if a >= 1e6 {
        format!("{x:.3e}")
    } else if a >= 1000.0 {
        format!("{x:.0}")
    } else if a >= 100.0 {
        format!("{x:.1}")
    } else if a >= 10.0 {
        format!("{x:.2}")
    } else if a >= 0.01 {
        format!("{x:.3}")
    } else {
        format!("{x:.2e}")
    }
}

/// The three axes' values of one column: `x / y / z`, or one value if all
/// three print the same.
fn cell(v: [Option<f64>; 3], f: impl Fn(f64) -> String) -> String {
    let s: Vec<String> = v
        .iter()
        .map(|x| x.map_or_else(|| "-".to_string(), &f))
        .collect();
    if s[0] == s[1] && s[1] == s[2] {
        s[0].clone()
    } else {
        s.join(" / ")
    }
}

/// The table of one run (markdown), one row per method, `x / y / z` per cell.
pub fn table(r: &RunResult) -> String {
    let mut t = String::from(
        "| method | max error (pulses) | max error (arcsec) | RMS error (pulses) | RMS error (arcsec) \
         | drift (deg/h) | residual dither (counts) | output rate (Hz) | lag (ms) | lag fit (ms) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in MethodId::ALL {
        let rows: Vec<&MethodRow> = Axis::ALL.into_iter().filter_map(|a| r.row(m, a)).collect();
        if rows.len() != 3 {
            continue;
        }
        let e = |f: &dyn Fn(&ErrorSummary) -> Option<f64>| -> [Option<f64>; 3] {
            std::array::from_fn(|a| rows[a].errors.as_ref().and_then(f))
        };
        let col = |f: &dyn Fn(&MethodRow) -> Option<f64>| -> [Option<f64>; 3] {
            std::array::from_fn(|a| f(rows[a]))
        };
        let reference = !r.has_truth && m == MethodId::Trapping;
        let err_cells = if reference {
            vec!["reference".to_string(); 5]
        } else {
            vec![
                cell(e(&|x| Some(x.max_pulses)), fmt_num),
                cell(e(&|x| Some(x.max_arcsec)), fmt_num),
                cell(e(&|x| Some(x.rms_pulses)), fmt_num),
                cell(e(&|x| Some(x.rms_arcsec)), fmt_num),
                cell(e(&|x| x.drift_deg_h), fmt_num),
            ]
        };
        let lag_how = if matches!(m, MethodId::Trapping | MethodId::TrappingCycles) {
            " (half cycle)"
        } else {
            " (causal)"
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {}{} | {} |",
            m.label(),
            err_cells.join(" | "),
            cell(col(&|x| x.residual_counts), fmt_num),
            cell(col(&|x| Some(x.output_rate_hz)), |v| format!("{v:.0}")),
            cell(col(&|x| Some(x.lag_design_ms)), fmt_num),
            lag_how,
            cell(col(&|x| x.lag_fit_ms), fmt_num),
        );
    }
    t
}

fn figure_text(r: &ReportRun, file: &str) -> String {
    let res = &r.result;
    let reference = if res.has_truth {
        "the truth"
    } else {
        "trapping at cycle ends"
    };
    let reference_angle = if res.has_truth {
        "truth"
    } else {
        "stripped angle"
    };
    let stem = file
        .strip_prefix(&format!("{}-", r.name))
        .and_then(|f| f.strip_suffix(".png"))
        .unwrap_or(file);
    match stem {
        "angle" => format!(
            "Integrated angle per axis over the whole run (top, deg): rlgd's stripped output{}; \
             below, \
             the error against {reference} in RLG pulses after the {:.0} s warm-up: light \
             bands are min/max per pixel column (quantisation), lines the mean per column \
             (offsets and drift).",
            if res.has_truth {
                ", trapping held at INS rate (shifted by its start constant) and the truth"
            } else {
                " and trapping held at INS rate (shifted onto rlgd's angle)"
            },
            res.warmup_s
        ),
        "start-end" => format!(
            "The paper's Figs. 3-4: integrated angle at INS rate in RLG pulses, over the first \
             {} s after the warm-up (left) and the last {} s of the run (right), \
             counted from the window's first value; where the {reference_angle} moves more \
             than {:.0} pulses in a window, minus the {reference_angle} (the motion would \
             hide pulse-level differences), with trapping at its cycle ends only (dots: \
             held, it lags by hundreds of pulses, see the rapid-change figure).",
            analysis::ZOOM_S,
            analysis::ZOOM_S,
            plots::ZOOM_MOTION_PULSES
        ),
        "rapid" => {
            let mut s = format!(
                "The paper's Fig. 2: the {:.0} ms around each axis' largest |rate| ({:.0} ms \
                 differences of the {}), stripped vs trapped at INS rate; below, {} in arcsec. \
                 Windows:",
                2e3 * analysis::RAPID_HALF_S,
                1e3 * if res.has_truth {
                    analysis::RATE_SPAN_TRUTH_S
                } else {
                    analysis::RATE_SPAN_TRAPPED_S
                },
                if res.has_truth {
                    "true angle"
                } else {
                    "trapped angle"
                },
                if res.has_truth {
                    "the error against the truth"
                } else {
                    "trapped minus stripped"
                }
            );
            for (a, w) in res.figures.rapid.iter().enumerate() {
                let t = w.frames.get(w.peak).map_or(f64::NAN, |f| f.t);
                let _ = write!(
                    s,
                    " {} at t = {:.3} s ({} deg/s){}",
                    Axis::ALL[a],
                    t,
                    fmt_num(w.rate_dps),
                    if a < 2 { ";" } else { "." }
                );
            }
            s
        }
        "estimates" => format!(
            "rlgd's estimates after the warm-up{}: V/F bias (deg/s of V/F-equivalent rate: \
             counts per sample x V/F pulse x rate), gain K (RLG counts per V/F count), \
             dither frequency minus nominal (Hz), V/F phase lag (deg).",
            if res.has_truth {
                ", truth in black"
            } else {
                ""
            }
        ),
        _ => format!(
            "Amplitude spectrum of the stripped increments (RLG counts per sample) around each \
             axis' {} dither frequency, Hann-windowed 1 s blocks averaged over {} blocks \
             spread over the run after the warm-up{}.",
            if res.has_truth { "true" } else { "tracked" },
            res.figures.spectrum.blocks,
            if res.has_truth {
                "; the oracle is the floor set by quantisation"
            } else {
                ""
            }
        ),
    }
}

/// `report.md`.
pub fn markdown(o: &ReportOptions, runs: &[ReportRun]) -> String {
    let mut s = String::from("# rlgd report\n\n");
    let _ = writeln!(
        s,
        "Produced by `{}` (rlgd {}).\n",
        o.command,
        env!("CARGO_PKG_VERSION")
    );
    for r in runs {
        let res = &r.result;
        let _ = writeln!(s, "## {}\n\n{}\n", r.title, r.description);
        let _ = writeln!(
            s,
            "{} samples at {} Hz ({:.1} s, analysed in {:.1} s); nominal dither {} Hz; RLG pulse \
             {} arcsec (x / y / z); errors after a {} s warm-up.\n",
            res.samples,
            res.rate_hz,
            res.duration_s,
            r.seconds,
            res.nominal_hz.map(|v| format!("{v}")).join(" / "),
            res.rlg_pulse_arcsec.map(|v| format!("{v}")).join(" / "),
            res.warmup_s
        );
        if res.duration_s <= res.warmup_s {
            tracing::warn!(run = %r.name, "the run is not longer than the warm-up: no errors");
            let _ = writeln!(
                s,
                "**The run ({:.1} s) is not longer than the warm-up ({} s): nothing is compared \
                 (use --warmup).**\n",
                res.duration_s, res.warmup_s
            );
        }
        s.push_str(&table(res));
        let invalid: Vec<String> = res
            .rows
            .iter()
            .filter(|x| x.invalid > 0 && x.method != MethodId::TrappingCycles)
            .map(|x| format!("{} {}: {}", x.method.label(), x.axis, x.invalid))
            .collect();
        if !invalid.is_empty() {
            let _ = writeln!(
                s,
                "\nSamples after the warm-up flagged invalid by the method: {}.",
                invalid.join("; ")
            );
        }
        if let Some(off) = trapping_offsets(res) {
            let _ = writeln!(s, "\n{off}");
        }
        s.push('\n');
        for f in &r.figures {
            let _ = writeln!(s, "![{f}]({f})\n\n{}\n", figure_text(r, f));
        }
    }
    s.push_str(DEFINITIONS);
    s
}

fn trapping_offsets(res: &RunResult) -> Option<String> {
    let m = if res.has_truth {
        MethodId::TrappingCycles
    } else {
        MethodId::Estimator
    };
    let v: Vec<String> = Axis::ALL
        .into_iter()
        .filter_map(|a| res.row(m, a)?.errors.map(|e| fmt_num(e.offset_pulses)))
        .collect();
    (v.len() == 3).then(|| {
        if res.has_truth {
            format!(
                "Trapping's start constant removed (its RLG sum carries the dither angle at the \
                 first sample): {} pulses (x / y / z).",
                v.join(" / ")
            )
        } else {
            format!(
                "rlgd's constant offset from trapping removed: {} pulses (x / y / z).",
                v.join(" / ")
            )
        }
    })
}

/// The definitions under every report's tables.
pub const DEFINITIONS: &str = "## Definitions

* **Methods.** *rlgd estimator*: the daemon's per-sample estimator (`rlgd strip`). *oracle*: \
the same reconstruction fed with the true K, V/F bias, phase lag and dither frequency (truth \
only): the floor any estimator can reach on the data. *paper's batch LSE*: eq. 9-12 as \
published, fixed nominal frequency, `[cos, sin, 1]` over one window, per-sample \
`K = A_rlg / A_vf`, `rlg - K (vf - x3)` per sample. *STD ratio*: eq. (1), \
`K = STD(rlg) / STD(vf)` over the first 30 s, no bias compensation. *differentiation*: \
reference [8], differenced V/F with the 90 deg shift undone at the nominal frequency, STD-ratio \
gain. *trapping*: RLG summed between upward zero crossings of the V/F dither angle \
(interpolated in the sample), emitted once per cycle; *held at INS rate* is the last trapped \
value as an INS sampling at the sample rate sees it, *at cycle ends* compares it at its own \
output instants.
* **Error** `e_k` in RLG pulses: integrated output minus reference, `e_k = (sum_{i<=k} \
dtheta_i - theta_k) / w_rlg`, over the samples after the warm-up. With truth, `theta_k` is \
the true case angle at the sample's latch (at a cycle end: interpolated in the sample). \
Without truth, the reference is trapping at each cycle end and a stripper's angle is \
interpolated there, `S_{k-1} + a dtheta_k` with `a` the crossing's place in the sample; each \
method's constant offset from trapping (mean over the first second after the warm-up) is \
removed. Trapping's RLG sum since the start carries `-theta_d(0)`, the dither angle at the \
first sample, which no method can know: it is removed the same way (mean error at its cycle \
ends over that second), for both trapping rows.
* **max / RMS**: `max_k |e_k|` and `sqrt(mean_k e_k^2)`; **arcsec** = pulses x \
`rlg_pulse_arcsec` of the axis.
* **drift (deg/h)**: the least-squares slope of `e_k` over time, in pulses/s, times the pulse \
weight in arcsec (1 arcsec/s = 1 deg/h).
* **residual dither (counts)**: the dither left in the stripped increments: in each 1 s \
block after the warm-up, `A = |2/n sum_k x_k e^{-j w k}|` with `x_k` the increments in RLG \
counts and `w` the block's mean true (without truth: rlgd's tracked) dither frequency in \
rad/sample; the mean of `A` over the blocks (the estimator tests' definition). For trapping \
it is the dither-rate pulse train of its once-per-cycle output.
* **output rate (Hz)**: outputs that carry new information per second after the warm-up: \
every sample for the strippers; one per detected dither cycle for trapping.
* **lag (ms)**: group delay by construction. Strippers: 0, their output for sample k uses \
samples up to k and describes the interval ending at k (phase-compensated). Trapping: the \
held value is on average half a cycle old, `1/(2 f_cycles)` with `f_cycles` the output rate \
(the crossing's offset within its emitting sample, `dt/2` on average, and the held samples' \
mean age, `cycle/2 - dt/2`, add up to half a cycle).
* **lag fit (ms)**: measured, with truth and motion only (reference rate standard deviation \
>= 1 deg/s): the least-squares fit `e_k = c + d t_k - tau r_k` of the error on the true \
rate `r_k` (per sample, from the truth) beside a drift; a pure delay `tau` gives \
`e = -tau r` to first order. Noise in `e` uncorrelated with the rate gives ~0.
* **Figures.** Long series are reduced to min/max per pixel column; the trapped angle is \
drawn shifted by its start constant (without truth: onto rlgd's angle).
";

/// `metrics.csv`: every row at full precision (what the tests read).
pub fn metrics_csv_text(runs: &[ReportRun]) -> String {
    let mut s = String::from(
        "run,method,axis,n,max_pulses,rms_pulses,max_arcsec,rms_arcsec,drift_deg_h,\
         offset_pulses,residual_counts,output_rate_hz,lag_design_ms,lag_fit_ms,invalid\n",
    );
    let opt = |x: Option<f64>| x.map_or_else(String::new, |v| format!("{v:e}"));
    for r in runs {
        for row in &r.result.rows {
            let e = row.errors.as_ref();
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.name,
                row.method.key(),
                row.axis,
                e.map_or(0, |x| x.n),
                opt(e.map(|x| x.max_pulses)),
                opt(e.map(|x| x.rms_pulses)),
                opt(e.map(|x| x.max_arcsec)),
                opt(e.map(|x| x.rms_arcsec)),
                opt(e.and_then(|x| x.drift_deg_h)),
                opt(e.map(|x| x.offset_pulses)),
                opt(row.residual_counts),
                opt(Some(row.output_rate_hz)),
                opt(Some(row.lag_design_ms)),
                opt(row.lag_fit_ms),
                row.invalid
            );
        }
    }
    s
}
