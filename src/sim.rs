//! `rlgd sim`: runs a simulator preset and writes what a recording of that
//! gyro would hold (raw CSV, candump log), its truth and its rlgd config.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
pub use gyro_sim::Scenario;
use gyro_sim::{nominal_config_toml, SimConfig, Simulator, Truth};
use rlg_wire::{CandumpWriter, FrameLayout, RawCsvWriter};

/// Options of `rlgd sim`.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The preset.
    pub scenario: Scenario,
    /// Seed of every random process.
    pub seed: u64,
    /// Override of the preset's duration, s.
    pub duration_s: Option<f64>,
    /// Output folder (created).
    pub out: PathBuf,
    /// Also write the candump log (two CAN frames per sample).
    pub candump: bool,
    /// Show progress on stderr (only if it is a terminal).
    pub progress: bool,
}

/// Files written by [`run`].
#[derive(Debug, Clone)]
pub struct SimFiles {
    /// Raw sample CSV (ICD §3).
    pub raw_csv: PathBuf,
    /// candump log (ICD §6), if asked for.
    pub candump: Option<PathBuf>,
    /// Truth CSV (see [`TRUTH_HEADER`]).
    pub truth: PathBuf,
    /// rlgd config with the gyro's nominal values (ICD §2).
    pub config: PathBuf,
    /// Samples written.
    pub samples: u64,
}

/// Columns of `truth.csv`: case angle (rad, cumulative from t = 0, what the
/// summed stripped output should reproduce), true gain K (RLG counts per V/F
/// count), true V/F bias of the interval (V/F counts), true dither frequency
/// (Hz) and V/F phase lag (rad), per axis.
pub const TRUTH_HEADER: &str = "seq,t_s,theta_x,theta_y,theta_z,k_x,k_y,k_z,bias_x,bias_y,bias_z,\
dither_hz_x,dither_hz_y,dither_hz_z,lag_x,lag_y,lag_z";

/// Epoch of the candump timestamps (the log's t = 0), s.
pub const CANDUMP_EPOCH_S: f64 = 1_700_000_000.0;

fn truth_row(buf: &mut String, t: &Truth) {
    buf.clear();
    let _ = write!(buf, "{},{}", t.seq, t.t_s);
    // angles exact (shortest round trip, exponent form keeps them short);
    // the slowly varying parameters to 10 significant digits
    for v in &t.case_angle_rad {
        let _ = write!(buf, ",{v:e}");
    }
    for v in
        t.k.iter()
            .chain(&t.vf_bias_counts)
            .chain(&t.dither_hz)
            .chain(&t.phase_lag_rad)
    {
        let _ = write!(buf, ",{v:.9e}");
    }
    buf.push('\n');
}

/// The preset's simulator configuration with the options applied.
pub fn sim_config(o: &SimOptions) -> SimConfig {
    let mut cfg = o.scenario.config(o.seed);
    if let Some(d) = o.duration_s {
        cfg.duration_s = d;
    }
    cfg
}

fn create(p: &Path) -> Result<BufWriter<File>> {
    Ok(BufWriter::with_capacity(
        1 << 20,
        File::create(p).with_context(|| format!("{}: cannot create", p.display()))?,
    ))
}

/// Runs `rlgd sim`.
pub fn run(o: &SimOptions) -> Result<SimFiles> {
    let cfg = sim_config(o);
    let sim = Simulator::new(&cfg).context("simulator configuration")?;
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("{}: cannot create folder", o.out.display()))?;
    let files = SimFiles {
        raw_csv: o.out.join("raw.csv"),
        candump: o.candump.then(|| o.out.join("raw.log")),
        truth: o.out.join("truth.csv"),
        config: o.out.join("config.toml"),
        samples: 0,
    };
    std::fs::write(&files.config, nominal_config_toml(&cfg))
        .with_context(|| format!("{}: cannot write", files.config.display()))?;
    let mut raw = RawCsvWriter::new(create(&files.raw_csv)?)?;
    let mut truth = create(&files.truth)?;
    writeln!(truth, "{TRUTH_HEADER}")?;
    let layout = FrameLayout::default_layout();
    let mut can = match &files.candump {
        Some(p) => Some(CandumpWriter::new(create(p)?, "can0")?),
        None => None,
    };
    let bar = (o.progress && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(sim.len());
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} samples {elapsed}/{duration}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    // latched counters of the CAN frames: wrap modulo the counter width
    let mut c_rlg = [0u32; 3];
    let mut c_vf = [0u32; 3];
    let mut buf = String::with_capacity(512);
    let mut n = 0u64;
    for (s, t) in sim {
        raw.write_sample(&s)?;
        truth_row(&mut buf, &t);
        truth.write_all(buf.as_bytes())?;
        if let Some(w) = &mut can {
            for a in 0..3 {
                c_rlg[a] = c_rlg[a].wrapping_add(s.rlg[a] as u32);
                c_vf[a] = c_vf[a].wrapping_add(s.vf[a] as u32);
            }
            // seq wraps in the frame; counters are masked by the encoder
            w.write_sample(&layout, CANDUMP_EPOCH_S + s.t_s, s.seq as u32, c_rlg, c_vf)?;
        }
        n += 1;
        if let Some(b) = &bar {
            if n.is_multiple_of(65_536) {
                b.set_position(s.seq);
            }
        }
    }
    raw.flush()?;
    truth.flush()?;
    if let Some(w) = &mut can {
        w.flush()?;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(SimFiles {
        samples: n,
        ..files
    })
}

/// One row of `truth.csv` ([`TRUTH_HEADER`]), per axis x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthRow {
    /// Sample index.
    pub seq: u64,
    /// Latch time, s.
    pub t_s: f64,
    /// Case angle since t = 0, rad.
    pub theta_rad: [f64; 3],
    /// True gain K, RLG counts per V/F count.
    pub k: [f64; 3],
    /// True V/F bias of the interval, V/F counts.
    pub bias_counts: [f64; 3],
    /// True dither frequency, Hz.
    pub dither_hz: [f64; 3],
    /// True V/F phase lag, rad.
    pub lag_rad: [f64; 3],
}

impl From<&Truth> for TruthRow {
    fn from(t: &Truth) -> Self {
        Self {
            seq: t.seq,
            t_s: t.t_s,
            theta_rad: t.case_angle_rad,
            k: t.k,
            bias_counts: t.vf_bias_counts,
            dither_hz: t.dither_hz,
            lag_rad: t.phase_lag_rad,
        }
    }
}

/// Error reading a truth CSV: names the file and line.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// The file could not be opened.
    #[error("{file}: cannot open: {source}")]
    Open {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Malformed content.
    #[error("{file}:{line}: {message}")]
    Malformed {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// What is wrong.
        message: String,
    },
}

/// Reads `truth.csv` as written by `rlgd sim` (columns found by header name).
pub struct TruthReader<R: std::io::Read> {
    rdr: csv::Reader<R>,
    rec: csv::ByteRecord,
    cols: [usize; 17],
    file: String,
}

impl TruthReader<std::io::BufReader<File>> {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<Self, TruthError> {
        let file = path.display().to_string();
        let f = File::open(path).map_err(|source| TruthError::Open {
            file: file.clone(),
            source,
        })?;
        Self::new(std::io::BufReader::with_capacity(1 << 16, f), file)
    }
}

impl<R: std::io::Read> TruthReader<R> {
    /// Reads the header of `rdr` (`file` names it in errors).
    pub fn new(rdr: R, file: String) -> Result<Self, TruthError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .from_reader(rdr);
        let malformed = |line: u64, message: String| TruthError::Malformed {
            file: file.clone(),
            line,
            message,
        };
        let header = rdr
            .byte_headers()
            .map_err(|e| malformed(1, e.to_string()))?
            .clone();
        let mut cols = [0usize; 17];
        for (c, name) in cols.iter_mut().zip(TRUTH_HEADER.split(',')) {
            *c = header
                .iter()
                .position(|h| h == name.as_bytes())
                .ok_or_else(|| malformed(1, format!("header has no column `{name}`")))?;
        }
        Ok(Self {
            rdr,
            rec: csv::ByteRecord::new(),
            cols,
            file,
        })
    }

    /// The next row; `Ok(None)` at the end.
    pub fn read_row(&mut self) -> Result<Option<TruthRow>, TruthError> {
        let err = |line: u64, message: String| TruthError::Malformed {
            file: self.file.clone(),
            line,
            message,
        };
        match self.rdr.read_byte_record(&mut self.rec) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                return Err(err(line, e.to_string()));
            }
        }
        let line = self.rec.position().map_or(0, |p| p.line());
        let mut v = [0.0f64; 17];
        for (i, (x, &c)) in v.iter_mut().zip(&self.cols).enumerate() {
            let field = self.rec.get(c).unwrap_or_default();
            let parsed = std::str::from_utf8(field)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite());
            *x = parsed.ok_or_else(|| {
                let name = TRUTH_HEADER.split(',').nth(i).unwrap_or("?");
                err(
                    line,
                    format!(
                        "column `{name}`: not a finite number: `{}`",
                        String::from_utf8_lossy(&field[..field.len().min(40)])
                    ),
                )
            })?;
        }
        let seq = self.rec.get(self.cols[0]).unwrap_or_default();
        let seq = std::str::from_utf8(seq)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
            .ok_or_else(|| err(line, "column `seq`: not an unsigned integer".into()))?;
        let three = |i: usize| [v[i], v[i + 1], v[i + 2]];
        Ok(Some(TruthRow {
            seq,
            t_s: v[1],
            theta_rad: three(2),
            k: three(5),
            bias_counts: three(8),
            dither_hz: three(11),
            lag_rad: three(14),
        }))
    }
}
