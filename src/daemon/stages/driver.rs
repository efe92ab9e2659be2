//! `rlgd driver`: samples the counters and publishes every raw sample on
//! `rlg/raw` (notifying its event service).
//!
//! One loop over a [`SampleSource`] and a [`Pacing`]: the source is the
//! built-in simulated gyro ([`SimSource`]), a live SocketCAN bus (frames
//! received on a thread, handed over a crossbeam channel to the sample
//! assembler) or a recording (raw CSV or candump); the pacing chooses each
//! sample's latch time `t_ns` and waits for it: the simulated gyro's
//! absolute CLOCK_MONOTONIC deadlines `t0 + (k+1) T`, the bus's arrival
//! (now), a recording's recorded pace, or as fast as the pipeline takes it.
//! As fast as possible never drops: the driver keeps at most
//! [`MAX_IN_FLIGHT`] samples ahead of what fusion has published on
//! `rlg/rate` (credit-based flow control). Each sample is converted once,
//! to the [`RawMsg`] it is published as; [`SourceStats`] go out on
//! `rlg/source` every [`STATS_MS`] and at the end.

mod pacing;

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::{Context, Result};
use gyro_sim::{Scenario, Simulator};
use iceoryx2::prelude::{ipc, Node};
use rlg_ipc::{Inbox, IpcContext, Outbox, RawMsg, SourceHealth, RATE, RAW, SOURCE};
use rlg_source::{SampleSource, SimSource, SimTimebase, SourceStats};

use crate::daemon::realtime::monotonic_ns;
use rlg_config::Config;
use rlg_source::InputFormat;

pub use pacing::{Pacing, MAX_IN_FLIGHT, NOTIFY_BATCH};

/// Where the samples come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// The built-in simulated gyro (`demo` preset at the config's rate).
    Sim {
        /// Seed.
        seed: u64,
        /// Stop after this long, s.
        duration_s: Option<f64>,
    },
    /// A live CAN bus (SocketCAN), latched counters per ICD §6.
    Can {
        /// Interface, e.g. `can0`.
        iface: String,
    },
    /// A recording.
    Replay {
        /// The file.
        input: PathBuf,
        /// Format (`None`: from the extension).
        format: Option<InputFormat>,
        /// As fast as the pipeline takes it instead of at the recorded pace.
        fast: bool,
        /// Count and skip malformed lines (candump) and rows (CSV) instead
        /// of stopping.
        lenient: bool,
    },
}

/// Exit status of `rlgd driver` when its recording cannot be read on (a
/// malformed line without `--lenient`, a missing file): replaying it again
/// would fail the same way, so the supervisor stops the pipeline instead of
/// restarting the driver.
pub const EXIT_INPUT: u8 = 3;

/// The recording could not be read on (see [`EXIT_INPUT`]).
#[derive(Debug, thiserror::Error)]
#[error("{0:#}")]
pub struct InputError(pub anyhow::Error);

fn sim_samples(cfg: &Config, seed: u64, duration_s: Option<f64>) -> Result<Simulator> {
    let mut s = Scenario::Demo.config(seed);
    let full = s.duration_s;
    s.rate_hz = cfg.rate_hz;
    if let Some(d) = duration_s {
        s.duration_s = d;
        s.drift_horizon_s = Some(full);
    }
    Simulator::new(&s).context("simulated gyro")
}

/// Publishes the source counters every [`STATS_MS`] (checked per sample
/// against its latch time: no clock read).
struct StatsOut {
    out: Outbox<SourceHealth>,
    next_ns: u64,
}

/// Period of `rlg/source`, ms.
pub const STATS_MS: u64 = 100;

impl StatsOut {
    fn maybe(&mut self, st: &SourceStats, now_ns: u64) -> Result<()> {
        if now_ns >= self.next_ns {
            self.next_ns = now_ns.saturating_add(STATS_MS * 1_000_000);
            self.out.send(SourceHealth {
                t_ns: now_ns,
                stats: *st,
            })?;
        }
        Ok(())
    }

    /// The final counters, at once.
    fn finish(&mut self, st: &SourceStats) -> Result<()> {
        self.next_ns = 0;
        self.maybe(st, monotonic_ns())
    }
}

/// Where a restarted driver continues: after the last sample its
/// predecessor published (the supervisor knows it from `rlg/raw`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resume {
    /// Last published sample index.
    pub seq: u64,
    /// The simulated gyro's time origin (sample `k` latches at `t0 + (k+1) T`).
    pub t0_ns: u64,
}

/// An opened source and how its samples are paced.
struct Opened {
    src: Box<dyn SampleSource>,
    pacing: Pacing,
    /// A replay's resume: the samples up to this `seq` are the
    /// predecessor's, already published.
    published_through: Option<u64>,
    /// A read error is the recording's ([`InputError`]).
    recording: bool,
}

/// Opens `source` (logging what runs) and chooses its pacing.
fn open(
    node: &Node<ipc::Service>,
    cfg: &Config,
    source: &Source,
    resume: Option<Resume>,
    spin: bool,
) -> Result<Opened> {
    Ok(match source {
        Source::Sim { seed, duration_s } => {
            let sim = sim_samples(cfg, *seed, *duration_s)?;
            let now = monotonic_ns();
            let tb = SimTimebase::new(resume.map_or(now, |r| r.t0_ns), cfg.rate_hz);
            let src = match resume {
                Some(r) => {
                    let src = SimSource::resume(sim, r.seq, tb, now);
                    match src.merged() {
                        Some(m) => tracing::info!(
                            stage = "driver",
                            after = r.seq,
                            seq = m.seq,
                            span = m.span,
                            "resumed: the periods since the predecessor's last sample in one sample"
                        ),
                        None => tracing::info!(
                            stage = "driver",
                            after = r.seq,
                            "resumed: no period latched since the predecessor's last sample"
                        ),
                    }
                    src
                }
                None => SimSource::new(sim),
            };
            tracing::info!(
                stage = "driver",
                source = "sim",
                rate_hz = cfg.rate_hz,
                "running"
            );
            Opened {
                src: Box::new(src),
                pacing: Pacing::Deadline { tb, spin },
                published_through: None,
                recording: false,
            }
        }
        Source::Can { iface } => {
            let ac = rlg_source::checked_assembler(cfg.max_counts_per_period());
            if let Some(r) = resume {
                tracing::warn!(
                    stage = "driver",
                    after = r.seq,
                    "a live bus cannot resume: the counters start anew (the gap is flagged)"
                );
            }
            let src = rlg_source::SocketCanSource::open(iface, cfg.can.layout, ac)?;
            tracing::info!(stage = "driver", source = %iface, kernel_timestamps = src.kernel_timestamps(), "running");
            Opened {
                src: Box::new(src),
                pacing: Pacing::Now,
                published_through: None,
                recording: false,
            }
        }
        Source::Replay {
            input,
            format,
            fast,
            lenient,
        } => {
            let o = crate::cli::strip::recording_options(cfg, *format, *lenient);
            let src = rlg_source::open_recording(input, &o).map_err(|e| InputError(e.into()))?;
            let pacing = if *fast {
                Pacing::credit(Inbox::open(node, &RATE, 256)?)
            } else {
                Pacing::Recorded { origin: None, spin }
            };
            tracing::info!(stage = "driver", source = %input.display(), fast, "running");
            Opened {
                src,
                pacing,
                published_through: resume.map(|r| r.seq),
                recording: true,
            }
        }
    })
}

/// Runs the driver until the source ends or a signal arrives.
///
/// With `resume`, the simulated gyro continues on its predecessor's time
/// base: the samples latched while no driver ran go out as one sample
/// covering their periods (`span`, [`SimSource::resume`]), then pacing goes
/// on; a replay skips the samples already published; a live bus cannot
/// resume (its counters restart; the gap is flagged downstream).
///
/// A recording that cannot be read on ends the run with an [`InputError`]
/// (after what was read is out and the final counters are published).
pub fn run(ipc: &IpcContext, cfg: &Config, source: &Source, resume: Option<Resume>) -> Result<()> {
    let stop = crate::daemon::realtime::stop_flag()?;
    let rt = &cfg.realtime[rlg_config::StageKind::Driver as usize];
    crate::daemon::realtime::apply_realtime("driver", rt);
    let node = ipc.node("rlgd-driver")?;
    let out = Outbox::open(&node, &RAW)?;
    let mut stats = StatsOut {
        out: Outbox::open(&node, &SOURCE)?,
        next_ns: 0,
    };
    let Opened {
        mut src,
        mut pacing,
        published_through,
        recording,
    } = open(&node, cfg, source, resume, rt.spin)?;
    let mut n = 0u64;
    while let Some(s) = src.next_sample() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let s = match s {
            Ok(s) => s,
            Err(e) => {
                // what was read is out; the counters say how far
                out.notify()?;
                stats.finish(src.stats())?;
                return Err(if recording {
                    InputError(e.into()).into()
                } else {
                    e.into()
                });
            }
        };
        if published_through.is_some_and(|seq| s.seq <= seq) {
            continue; // published by the predecessor
        }
        let t_ns = pacing.pace(&s, &out, &stop)?;
        out.publish(RawMsg::from_sample(&s, t_ns))?;
        n += 1;
        stats.maybe(src.stats(), t_ns)?;
        if pacing.notify_now() {
            out.notify()?;
        }
    }
    out.notify()?;
    stats.finish(src.stats())?;
    tracing::info!(stage = "driver", samples = n, "source ended");
    Ok(())
}
