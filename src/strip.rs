//! `rlgd strip` (ICD §5): a recording through exactly the estimator the
//! daemon runs, as fast as the machine allows.

use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rlg_estimator::baselines::{AxisStripper, Differentiation, PaperLse, StdRatio, Trapping};
use rlg_estimator::{AxisEstimator, AxisInput, AxisOutput};
use rlg_source::{AssemblerConfig, CandumpSource, CsvSource, SampleSource, SourceStats};
use rlg_wire::{sample_flags, RawSample, StrippedCsvWriter, StrippedRow};

use crate::config::Config;

/// Input format of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InputFormat {
    /// Raw sample CSV (ICD §3).
    Csv,
    /// `candump -l` log of the CAN frames (ICD §6).
    Candump,
}

impl InputFormat {
    /// From the file extension: `.csv` or `.log`.
    pub fn from_path(p: &Path) -> Option<Self> {
        match p.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("csv") => Some(Self::Csv),
            Some(e) if e.eq_ignore_ascii_case("log") => Some(Self::Candump),
            _ => None,
        }
    }
}

/// Stripping method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// rlgd's estimator (the daemon's).
    Estimator,
    /// The paper as published: fixed-frequency batch LSE, per-sample K.
    Paper,
    /// Eq. (1): STD-ratio gain over the first 30 s, no bias compensation.
    StdRatio,
    /// Reference [8]: differenced V/F, STD-ratio gain.
    Differentiation,
    /// RLG summed over whole dither cycles.
    Trapping,
}

/// The three axes' strippers.
pub enum Strippers {
    /// The estimator, with its per-sample diagnostics.
    Estimator(Box<[AxisEstimator; 3]>),
    /// A baseline.
    Baseline([Box<dyn AxisStripper>; 3]),
}

impl Strippers {
    /// The method's strippers for `cfg`.
    pub fn new(cfg: &Config, method: Method) -> Self {
        let e = &cfg.estimators;
        match method {
            Method::Estimator => Strippers::Estimator(Box::new(e.clone().map(AxisEstimator::new))),
            Method::Paper => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(PaperLse::new(&c)) as Box<dyn AxisStripper>),
            ),
            Method::StdRatio => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(StdRatio::new(&c, 30.0)) as Box<dyn AxisStripper>),
            ),
            Method::Differentiation => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(Differentiation::new(&c, 30.0)) as Box<dyn AxisStripper>),
            ),
            Method::Trapping => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(Trapping::new(&c)) as Box<dyn AxisStripper>),
            ),
        }
    }

    /// Strips one sample of all axes: the same per-sample step the daemon's
    /// estimator stages run. Returns the row and (estimator only) the
    /// per-axis outputs.
    #[inline]
    pub fn step(
        &mut self,
        s: &RawSample,
        w_rlg_rad: &[f64; 3],
    ) -> (StrippedRow, Option<[AxisOutput; 3]>) {
        let mut row = StrippedRow {
            seq: s.seq,
            t_s: s.t_s,
            dtheta_rad: [0.0; 3],
            valid: 0,
        };
        let input = |a: usize| AxisInput::from_sample(s, a);
        match self {
            Strippers::Estimator(e) => {
                let o = [
                    e[0].update(input(0)),
                    e[1].update(input(1)),
                    e[2].update(input(2)),
                ];
                for a in 0..3 {
                    row.dtheta_rad[a] = o[a].dtheta_rad;
                    if o[a].valid && s.flags & sample_flags::COUNTER_AMBIGUITY == 0 {
                        row.valid |= 1 << a;
                    }
                }
                (row, Some(o))
            }
            Strippers::Baseline(b) => {
                for a in 0..3 {
                    let o = b[a].strip(input(a));
                    row.dtheta_rad[a] = o.dtheta_counts * w_rlg_rad[a];
                    if o.valid {
                        row.valid |= 1 << a;
                    }
                }
                (row, None)
            }
        }
    }
}

/// What `rlgd strip` did.
#[derive(Debug, Clone, Default)]
pub struct StripSummary {
    /// Rows written.
    pub rows: u64,
    /// Rows with each axis valid.
    pub valid: [u64; 3],
    /// Source counters (gaps, lost frames, ...).
    pub stats: SourceStats,
    /// Wall time, s.
    pub seconds: f64,
}

/// Names of the diagnostic columns added by `--diagnostics`.
pub const DIAG_COLUMNS: [&str; 15] = [
    "k_x", "k_y", "k_z", "bias_x", "bias_y", "bias_z", "freq_x", "freq_y", "freq_z", "phase_x",
    "phase_y", "phase_z", "state_x", "state_y", "state_z",
];

/// Options of one strip run.
#[derive(Debug, Clone)]
pub struct StripOptions {
    /// Input recording.
    pub input: PathBuf,
    /// Output CSV.
    pub output: PathBuf,
    /// Input format (`None`: from the extension).
    pub format: Option<InputFormat>,
    /// Method.
    pub method: Method,
    /// Add the estimator's per-axis K, bias, frequency, phase and state columns.
    pub diagnostics: bool,
    /// Accept (count and skip) malformed candump lines and CSV rows instead
    /// of failing.
    pub lenient: bool,
    /// Show progress on stderr (only if it is a terminal).
    pub progress: bool,
}

/// The frame assembler's settings for `cfg`: the physical maximum rate
/// (`[can] max_rate_dps`) bounds every counter increment, so a gap too long
/// to unwrap and a counter jump beyond that rate are both flagged as a
/// counter ambiguity.
pub fn assembler_config(cfg: &Config) -> AssemblerConfig {
    let mut ac = AssemblerConfig::new(cfg.max_counts_per_period());
    ac.flag_implausible = true;
    ac
}

/// Opens the recording of `o` (format from the extension or `o.format`).
pub fn open_source(cfg: &Config, o: &StripOptions) -> Result<Box<dyn SampleSource + Send>> {
    open_input(cfg, &o.input, o.format, o.lenient)
}

/// Opens the recording `input` (format from the extension or `format`;
/// `lenient`: count and skip malformed candump lines and CSV rows).
pub fn open_input(
    cfg: &Config,
    input: &Path,
    format: Option<InputFormat>,
    lenient: bool,
) -> Result<Box<dyn SampleSource + Send>> {
    let format = match format.or_else(|| InputFormat::from_path(input)) {
        Some(f) => f,
        None => bail!(
            "{}: cannot tell the format from the extension (use .csv or .log, or --format csv|candump)",
            input.display()
        ),
    };
    Ok(match format {
        InputFormat::Csv => Box::new(
            CsvSource::open(input, lenient)?.with_plausibility(cfg.max_counts_per_period()),
        ),
        InputFormat::Candump => Box::new(CandumpSource::open(
            input,
            cfg.can.layout,
            assembler_config(cfg),
            lenient,
        )?),
    })
}

/// State code of the diagnostics column: 0 warming, 1 converged, 2 degraded.
fn state_code(o: &AxisOutput) -> f64 {
    match o.state {
        rlg_estimator::State::Warming => 0.0,
        rlg_estimator::State::Converged => 1.0,
        rlg_estimator::State::Degraded => 2.0,
    }
}

/// Samples per batch between the threads.
const BATCH: usize = 4096;

enum ReadMsg {
    Batch(Vec<RawSample>),
    Error(anyhow::Error),
}

/// Runs `rlgd strip`: three threads joined by bounded crossbeam channels
/// (parse -> strip -> format/write), batches of [`BATCH`] samples recycled
/// through return channels. The stripping itself stays on one thread and in
/// sample order, exactly as in the daemon.
pub fn run(cfg: &Config, o: &StripOptions) -> Result<StripSummary> {
    let t0 = Instant::now();
    let mut src = open_source(cfg, o)?;
    let out = File::create(&o.output)
        .with_context(|| format!("{}: cannot create", o.output.display()))?;
    let extra: &[&str] = if o.diagnostics && o.method == Method::Estimator {
        &DIAG_COLUMNS
    } else {
        &[]
    };
    let n_extra = extra.len();
    let mut w = StrippedCsvWriter::new(BufWriter::with_capacity(1 << 20, out), extra)
        .with_context(|| format!("{}", o.output.display()))?;
    let mut strippers = Strippers::new(cfg, o.method);
    let w_rlg: [f64; 3] = std::array::from_fn(|a| cfg.estimators[a].rlg_pulse_rad);
    let bar = (o.progress && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {elapsed} {pos} samples ({per_sec}) {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        b.set_message(o.input.display().to_string());
        b
    });
    let (raw_tx, raw_rx) = crossbeam_channel::bounded::<ReadMsg>(4);
    let (raw_back_tx, raw_back_rx) = crossbeam_channel::bounded::<Vec<RawSample>>(8);
    let (row_tx, row_rx) = crossbeam_channel::bounded::<Vec<(StrippedRow, [f64; 15])>>(4);
    let (row_back_tx, row_back_rx) = crossbeam_channel::bounded::<Vec<(StrippedRow, [f64; 15])>>(8);
    let output = o.output.clone();
    let mut sum = StripSummary::default();
    let stats = std::thread::scope(|scope| -> Result<SourceStats> {
        let reader = scope.spawn(move || loop {
            let mut batch = raw_back_rx
                .try_recv()
                .unwrap_or_else(|_| Vec::with_capacity(BATCH));
            batch.clear();
            while batch.len() < BATCH {
                match src.next_sample() {
                    Some(Ok(s)) => batch.push(s),
                    Some(Err(e)) => {
                        let _ = raw_tx.send(ReadMsg::Batch(batch));
                        let _ = raw_tx.send(ReadMsg::Error(e.into()));
                        return *src.stats();
                    }
                    None => break,
                }
            }
            let done = batch.len() < BATCH;
            if raw_tx.send(ReadMsg::Batch(batch)).is_err() || done {
                return *src.stats();
            }
        });
        let writer = scope.spawn(move || -> Result<()> {
            for batch in row_rx {
                for (row, diag) in &batch {
                    w.write_row(row, &diag[..n_extra])
                        .with_context(|| format!("{}", output.display()))?;
                }
                let _ = row_back_tx.try_send(batch);
            }
            w.flush().with_context(|| format!("{}", output.display()))?;
            Ok(())
        });
        let mut failure = None;
        for msg in raw_rx {
            let batch = match msg {
                ReadMsg::Batch(b) => b,
                ReadMsg::Error(e) => {
                    failure = Some(e);
                    break;
                }
            };
            let mut rows = row_back_rx
                .try_recv()
                .unwrap_or_else(|_| Vec::with_capacity(BATCH));
            rows.clear();
            for smp in &batch {
                let (row, outs) = strippers.step(smp, &w_rlg);
                let mut diag = [0.0f64; 15];
                if let (Some(outs), true) = (outs, n_extra > 0) {
                    for a in 0..3 {
                        diag[a] = outs[a].k_gain;
                        diag[3 + a] = outs[a].bias_counts;
                        diag[6 + a] = outs[a].freq_hz;
                        diag[9 + a] = outs[a].phase_rad;
                        diag[12 + a] = state_code(&outs[a]);
                    }
                }
                sum.rows += 1;
                for a in 0..3 {
                    sum.valid[a] += u64::from(row.valid >> a & 1);
                }
                rows.push((row, diag));
            }
            let _ = raw_back_tx.try_send(batch);
            if let Some(b) = &bar {
                b.set_position(sum.rows);
            }
            if row_tx.send(rows).is_err() {
                break;
            }
        }
        drop(row_tx);
        let stats = reader
            .join()
            .map_err(|_| anyhow::anyhow!("reader thread panicked"))?;
        writer
            .join()
            .map_err(|_| anyhow::anyhow!("writer thread panicked"))??;
        if let Some(e) = failure {
            return Err(e);
        }
        Ok(stats)
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    sum.stats = stats;
    sum.seconds = t0.elapsed().as_secs_f64();
    Ok(sum)
}
