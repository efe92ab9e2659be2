//! `rlgd strip` (ICD §5): a recording through exactly the estimator the
//! daemon runs, as fast as the machine allows.

use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use rlg_estimator::AxisOutput;
pub use rlg_report::{Method, Strippers};
use rlg_source::{open_recording, InputFormat, RecordingOptions, SampleSource, SourceStats};
use rlg_types::{RawSample, StrippedRow};
use rlg_wire::StrippedCsvWriter;

use rlg_config::Config;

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

/// How `rlgd` reads a recording configured by `cfg` (format from the
/// extension or `format`; `lenient`: count and skip malformed candump lines
/// and CSV rows).
pub fn recording_options(
    cfg: &Config,
    format: Option<InputFormat>,
    lenient: bool,
) -> RecordingOptions {
    RecordingOptions {
        format,
        layout: cfg.can.layout,
        max_counts_per_period: cfg.max_counts_per_period(),
        lenient,
    }
}

/// Opens the recording of `o`.
pub fn open_source(cfg: &Config, o: &StripOptions) -> Result<Box<dyn SampleSource + Send>> {
    Ok(open_recording(
        &o.input,
        &recording_options(cfg, o.format, o.lenient),
    )?)
}

/// State code of the diagnostics column: the wire code (0 warming,
/// 1 converged, 2 degraded).
fn state_code(o: &AxisOutput) -> f64 {
    f64::from(o.state.code())
}

/// Samples per batch between the threads.
const BATCH: usize = 4096;

enum ReadMsg {
    Batch(Vec<RawSample>),
    Error(anyhow::Error),
}

/// Runs `rlgd strip`: three threads joined by bounded crossbeam channels
/// (parse -> strip -> format/write), batches of `BATCH` (4096) samples recycled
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
