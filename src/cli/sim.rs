//! `rlgd sim`: runs a simulator preset and writes what a recording of that
//! gyro would hold (raw CSV, candump log), its truth and its rlgd config.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
pub use gyro_sim::Scenario;
use gyro_sim::{nominal_config_toml, SimConfig, Simulator};
use rlg_wire::{truth_line, CandumpWriter, FrameLayout, RawCsvWriter, TRUTH_HEADER};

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

/// Time of the candump log's first latch, s (2023-11-14 22:13:20 UTC): the
/// frames of sample `k` carry `CANDUMP_EPOCH_S + t_s(k) - T`.
///
/// A whole second, so that the log survives can-utils' `log2asc` ->
/// `asc2log` exactly: an ASC file keeps times relative to its first frame
/// and that frame's time in its `date` line, which has whole seconds only.
pub const CANDUMP_EPOCH_S: f64 = 1_700_000_000.0;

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
    // t_s of sample k is (k + 1) T: the first latch lands on the epoch
    let latch0 = CANDUMP_EPOCH_S - 1.0 / cfg.rate_hz;
    let mut n = 0u64;
    for (s, t) in sim {
        raw.write_sample(&s)?;
        truth_line(&mut buf, &rlg_types::TruthRow::from(&t));
        truth.write_all(buf.as_bytes())?;
        if let Some(w) = &mut can {
            for a in 0..3 {
                c_rlg[a] = c_rlg[a].wrapping_add(s.rlg[a] as u32);
                c_vf[a] = c_vf[a].wrapping_add(s.vf[a] as u32);
            }
            // seq wraps in the frame; counters are masked by the encoder
            w.write_sample(&layout, latch0 + s.t_s, s.seq as u32, c_rlg, c_vf)?;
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
