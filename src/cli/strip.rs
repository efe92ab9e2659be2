//! `rlgd strip` (ICD §5): a recording through exactly the estimator the
//! daemon runs, as fast as the machine allows.

use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use crossbeam_channel::{bounded, Receiver, Sender};
pub use rlg_report::{AxisStep, AxisStrip, Method, Strippers};
use rlg_source::{open_recording, InputFormat, RecordingOptions, SampleSource, SourceStats};
use rlg_types::{Axis, RawSample};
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

/// Samples per batch between the threads.
const BATCH: usize = 4096;

/// Batches in flight on each channel.
const IN_FLIGHT: usize = 4;

/// One axis' results for one batch of samples, in the batch's order.
struct AxisBatch {
    /// The samples (shared by the three axes).
    raw: Arc<Vec<RawSample>>,
    /// Per sample: the increment and the valid bit.
    steps: Vec<AxisStep>,
    /// Per sample (with `--diagnostics` only): K, bias, frequency, phase
    /// and state code.
    diag: Vec<[f64; 5]>,
}

/// An [`AxisBatch`]'s buffers on their way back to its axis.
type Buffers = (Vec<AxisStep>, Vec<[f64; 5]>);

/// The reader thread's end: the source's counters and the error that
/// stopped it, if any (after the batch of the samples before it).
type ReadEnd = (SourceStats, Option<anyhow::Error>);

/// Runs `rlgd strip`: a reader thread, one stripping thread per axis and
/// the writer (this thread), joined by bounded crossbeam channels, batches
/// of `BATCH` (4096) samples recycled through return channels.
///
/// The shape is the daemon's: each axis' stripper sees its own counters
/// and the sample's flags only, in sample order, so the three run side by
/// side; the writer takes one batch from each axis in turn (each channel
/// is FIFO, so the three are the same batch) and writes its rows. Nothing
/// is reordered or dropped: a read error ends the run after the rows
/// before it are written.
pub fn run(cfg: &Config, o: &StripOptions) -> Result<StripSummary> {
    let t0 = Instant::now();
    let mut src = open_source(cfg, o)?;
    let out = File::create(&o.output)
        .with_context(|| format!("{}: cannot create", o.output.display()))?;
    let diagnostics = o.diagnostics && o.method == Method::Estimator;
    let extra: &[&str] = if diagnostics { &DIAG_COLUMNS } else { &[] };
    let mut w = StrippedCsvWriter::new(BufWriter::with_capacity(1 << 20, out), extra)
        .with_context(|| format!("{}", o.output.display()))?;
    let strips = Strippers::new(cfg, o.method).into_axes();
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
    let (raw_back_tx, raw_back_rx) = bounded::<Vec<RawSample>>(2 * IN_FLIGHT);
    let mut sum = StripSummary::default();
    let stats = std::thread::scope(|scope| -> Result<SourceStats> {
        let mut raw_txs = Vec::with_capacity(3);
        let mut axis_rxs = Vec::with_capacity(3);
        let mut back_txs = Vec::with_capacity(3);
        let mut workers = Vec::with_capacity(3);
        for (a, strip) in strips.into_iter().enumerate() {
            let (raw_tx, raw_rx) = bounded::<Arc<Vec<RawSample>>>(IN_FLIGHT);
            let (axis_tx, axis_rx) = bounded::<AxisBatch>(IN_FLIGHT);
            let (back_tx, back_rx) = bounded::<Buffers>(2 * IN_FLIGHT);
            let w_rlg = cfg.estimators[a].rlg_pulse_rad;
            let axis = Axis::ALL[a];
            let worker = std::thread::Builder::new()
                .name(format!("strip-{axis}"))
                .spawn_scoped(scope, move || {
                    strip_axis(strip, axis, w_rlg, diagnostics, raw_rx, axis_tx, back_rx)
                })
                .context("cannot start a stripping thread")?;
            workers.push(worker);
            raw_txs.push(raw_tx);
            axis_rxs.push(axis_rx);
            back_txs.push(back_tx);
        }
        let reader = std::thread::Builder::new()
            .name("strip-read".into())
            .spawn_scoped(scope, move || {
                read_batches(&mut *src, &raw_txs, &raw_back_rx)
            })
            .context("cannot start the reader thread")?;
        let written = write_rows(
            &mut w,
            axis_rxs,
            &back_txs,
            &raw_back_tx,
            diagnostics,
            &mut sum,
            bar.as_ref(),
        )
        .with_context(|| format!("{}", o.output.display()));
        let (stats, failure) = reader
            .join()
            .map_err(|_| anyhow::anyhow!("reader thread panicked"))?;
        for (a, worker) in workers.into_iter().enumerate() {
            worker
                .join()
                .map_err(|_| anyhow::anyhow!("axis {} thread panicked", Axis::ALL[a]))?;
        }
        written?;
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

/// The reader thread: batches of `BATCH` samples, each shared by the three
/// axes. Ends at the source's end, after a read error (the samples before
/// it sent first) or when an axis has stopped.
fn read_batches(
    src: &mut (dyn SampleSource + Send),
    raw_txs: &[Sender<Arc<Vec<RawSample>>>],
    raw_back_rx: &Receiver<Vec<RawSample>>,
) -> ReadEnd {
    loop {
        let mut batch = raw_back_rx
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
        batch.clear();
        let mut failure = None;
        while batch.len() < BATCH {
            match src.next_sample() {
                Some(Ok(s)) => batch.push(s),
                Some(Err(e)) => {
                    failure = Some(e.into());
                    break;
                }
                None => break,
            }
        }
        let done = failure.is_some() || batch.len() < BATCH;
        let batch = Arc::new(batch);
        let sent = raw_txs.iter().all(|tx| tx.send(Arc::clone(&batch)).is_ok());
        if !sent || done {
            return (*src.stats(), failure);
        }
    }
}

/// One axis' thread: strips `axis` of every batch in order and hands the
/// batch on with its results. Ends when the reader or the writer does.
fn strip_axis(
    mut strip: AxisStrip,
    axis: Axis,
    w_rlg_rad: f64,
    diagnostics: bool,
    raw_rx: Receiver<Arc<Vec<RawSample>>>,
    axis_tx: Sender<AxisBatch>,
    back_rx: Receiver<Buffers>,
) {
    for raw in raw_rx {
        let (mut steps, mut diag) = back_rx
            .try_recv()
            .unwrap_or_else(|_| (Vec::with_capacity(BATCH), Vec::new()));
        steps.clear();
        diag.clear();
        for s in raw.iter() {
            let (step, out) = strip.step(s, axis, w_rlg_rad);
            steps.push(step);
            if let (true, Some(o)) = (diagnostics, out) {
                diag.push([
                    o.k_gain,
                    o.bias_counts,
                    o.freq_hz,
                    o.phase_rad,
                    f64::from(o.state.code()),
                ]);
            }
        }
        if axis_tx.send(AxisBatch { raw, steps, diag }).is_err() {
            return;
        }
    }
}

/// The writer: one batch from each axis in turn, its rows written in
/// order; the buffers go back to the reader and the axes. Ends when the
/// axes do (the reader's end) or on a write error.
fn write_rows<W: std::io::Write>(
    w: &mut StrippedCsvWriter<W>,
    axis_rxs: Vec<Receiver<AxisBatch>>,
    back_txs: &[Sender<Buffers>],
    raw_back_tx: &Sender<Vec<RawSample>>,
    diagnostics: bool,
    sum: &mut StripSummary,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<()> {
    let n_extra = if diagnostics { DIAG_COLUMNS.len() } else { 0 };
    loop {
        let mut got = [None, None, None];
        for (slot, rx) in got.iter_mut().zip(&axis_rxs) {
            *slot = rx.recv().ok();
        }
        let [x, y, z] = match got {
            [Some(x), Some(y), Some(z)] => [x, y, z],
            // every axis ended (the reader did): the run is complete
            [None, None, None] => break,
            _ => anyhow::bail!("an axis thread stopped before the others"),
        };
        let axes = [&x, &y, &z];
        let n = x.raw.len();
        for (a, b) in axes.iter().enumerate() {
            let diag_len = if diagnostics { n } else { 0 };
            if !Arc::ptr_eq(&b.raw, &x.raw) || b.steps.len() != n || b.diag.len() != diag_len {
                anyhow::bail!(
                    "axis {}: its results are not those of the batch",
                    Axis::ALL[a]
                );
            }
        }
        let mut extra = [0.0f64; 15];
        for (i, s) in x.raw.iter().enumerate() {
            let steps = axes.map(|b| b.steps[i]);
            for (a, b) in axes.iter().enumerate() {
                sum.valid[a] += u64::from(steps[a].valid);
                if diagnostics {
                    for (c, v) in b.diag[i].iter().enumerate() {
                        extra[3 * c + a] = *v;
                    }
                }
            }
            w.write_row(&AxisStep::row(s, steps), &extra[..n_extra])?;
        }
        sum.rows += n as u64;
        if let Some(b) = bar {
            b.set_position(sum.rows);
        }
        // each axis' buffers go back to it; of the three handles to the
        // samples two are dropped here, and the last (then the only one)
        // gives the reader its buffer back
        let mut last = None;
        for (tx, AxisBatch { raw, steps, diag }) in back_txs.iter().zip([x, y, z]) {
            let _ = tx.try_send((steps, diag));
            last = Some(raw);
        }
        if let Some(Ok(raw)) = last.map(Arc::try_unwrap) {
            let _ = raw_back_tx.try_send(raw);
        }
    }
    w.flush()?;
    Ok(())
}
