//! `rlgd driver`: samples the counters and publishes every raw sample on
//! `rlg/raw` (notifying its event service).
//!
//! Sources: the built-in simulated gyro (paced at the INS rate with absolute
//! CLOCK_MONOTONIC deadlines), a live SocketCAN bus (frames received on a
//! thread, handed over a crossbeam channel to the sample assembler), or a
//! recording (raw CSV or candump) replayed at
//! its recorded pace or as fast as the pipeline takes it. As fast as possible
//! never drops: the driver keeps at most [`MAX_IN_FLIGHT`] samples ahead of
//! what fusion has published on `rlg/rate` (credit-based flow control).

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result};
use gyro_sim::{Scenario, Simulator};
use rlg_ipc::{Inbox, IpcContext, Outbox, RawMsg, SourceHealth, RATE, RAW, SOURCE};
use rlg_source::SourceStats;
use rlg_types::RawSample;

use crate::daemon::realtime::{monotonic_ns, wait_until_ns};
use rlg_config::Config;
use rlg_source::InputFormat;

/// Samples the fast replay may run ahead of `rlg/rate`.
pub const MAX_IN_FLIGHT: u64 = 256;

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

/// Publishes the source counters every [`STATS_MS`] (checked per sample: one
/// clock read).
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

/// Runs the driver until the source ends or a signal arrives.
///
/// With `resume`, the simulated gyro continues on its predecessor's time
/// base: the samples latched while no driver ran go out as one sample
/// covering their periods (`span`), then pacing goes on; a replay skips the
/// samples already published; a live bus cannot resume (its counters
/// restart; the gap is flagged downstream).
pub fn run(ipc: &IpcContext, cfg: &Config, source: &Source, resume: Option<Resume>) -> Result<()> {
    let stop = crate::daemon::realtime::stop_flag()?;
    let rt = &cfg.realtime[rlg_config::StageKind::Driver as usize];
    crate::daemon::realtime::apply_realtime("driver", rt);
    let spin = rt.spin;
    let node = ipc.node("rlgd-driver")?;
    let out = Outbox::open(&node, &RAW)?;
    let mut stats = StatsOut {
        out: Outbox::open(&node, &SOURCE)?,
        next_ns: 0,
    };
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    let mut n = 0u64;
    match source {
        Source::Sim { seed, duration_s } => {
            let mut sim = sim_samples(cfg, *seed, *duration_s)?;
            let mut sim_stats = SourceStats::default();
            let t0 = resume.map(|r| r.t0_ns).unwrap_or_else(monotonic_ns);
            if let Some(r) = resume {
                // the periods latched while no driver ran, up to now, as one sample
                let mut merged: Option<RawSample> = None;
                for (s, _) in sim.by_ref() {
                    if s.seq <= r.seq {
                        continue;
                    }
                    match merged.as_mut() {
                        Some(m) => m.latch(&s),
                        None => merged = Some(s),
                    }
                    if t0 + (s.seq + 2) * period_ns > monotonic_ns() {
                        break;
                    }
                }
                if let Some(m) = merged {
                    tracing::info!(
                        stage = "driver",
                        after = r.seq,
                        seq = m.seq,
                        span = m.span,
                        "resumed: the periods since the predecessor's last sample in one sample"
                    );
                    let t_ns = t0 + (m.seq + 1) * period_ns;
                    out.send(RawMsg::from_sample(&m, t_ns))?;
                    n += 1;
                    sim_stats.samples += 1;
                    sim_stats.spans += 1;
                }
            }
            tracing::info!(
                stage = "driver",
                source = "sim",
                rate_hz = cfg.rate_hz,
                "running"
            );
            for (s, _) in sim {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                // sample k latches at t0 + (k+1) T
                let t_ns = t0 + (s.seq + 1) * period_ns;
                wait_until_ns(t_ns, spin);
                out.send(RawMsg::from_sample(&s, t_ns))?;
                n += 1;
                sim_stats.samples += 1;
                if s.missing > 0 {
                    sim_stats.gaps += 1;
                    sim_stats.missing += u64::from(s.missing);
                }
                stats.maybe(&sim_stats, t_ns)?;
            }
            stats.finish(&sim_stats)?;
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
            let mut src = rlg_source::SocketCanSource::open(iface, cfg.can.layout, ac)?;
            tracing::info!(stage = "driver", source = %iface, kernel_timestamps = src.kernel_timestamps(), "running");
            while let Some(s) = rlg_source::SampleSource::next_sample(&mut src) {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let s: RawSample = s?;
                // the latch is when the bus delivered the pair: now, on CLOCK_MONOTONIC
                let now = monotonic_ns();
                out.send(RawMsg::from_sample(&s, now))?;
                n += 1;
                stats.maybe(rlg_source::SampleSource::stats(&src), now)?;
            }
            stats.finish(rlg_source::SampleSource::stats(&src))?;
        }
        Source::Replay {
            input,
            format,
            fast,
            lenient,
        } => {
            let o = crate::cli::strip::recording_options(cfg, *format, *lenient);
            let mut src =
                rlg_source::open_recording(input, &o).map_err(|e| InputError(e.into()))?;
            let rate = if *fast {
                Some(Inbox::open(&node, &RATE, 256)?)
            } else {
                None
            };
            let mut last_rate_seq = 0u64;
            let mut first: Option<(f64, u64)> = None;
            tracing::info!(stage = "driver", source = %input.display(), fast, "running");
            let mut batch = 0;
            while let Some(s) = src.next_sample() {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let s: RawSample = match s {
                    Ok(s) => s,
                    Err(e) => {
                        // what was read is out; the counters say how far
                        out.notify()?;
                        stats.finish(src.stats())?;
                        return Err(InputError(e.into()).into());
                    }
                };
                if resume.is_some_and(|r| s.seq <= r.seq) {
                    continue; // published by the predecessor
                }
                let t_ns = match (&rate, first) {
                    (Some(r), _) => {
                        // credit-based flow control: never more than MAX_IN_FLIGHT ahead
                        loop {
                            while let Some(m) = r.receive()? {
                                last_rate_seq = last_rate_seq.max(m.seq);
                            }
                            if s.seq <= last_rate_seq + MAX_IN_FLIGHT
                                || n < MAX_IN_FLIGHT
                                || stop.load(Ordering::Relaxed)
                            {
                                break;
                            }
                            out.notify()?;
                            r.wait(Duration::from_millis(20))?;
                        }
                        monotonic_ns()
                    }
                    (None, None) => {
                        let now = monotonic_ns();
                        first = Some((s.t_s, now));
                        now
                    }
                    (None, Some((t_s0, t0))) => {
                        let t = t0 + ((s.t_s - t_s0).max(0.0) * 1e9) as u64;
                        wait_until_ns(t, spin);
                        t
                    }
                };
                out.publish(RawMsg::from_sample(&s, t_ns))?;
                n += 1;
                stats.maybe(src.stats(), t_ns)?;
                batch += 1;
                if rate.is_none() || batch >= 64 {
                    out.notify()?;
                    batch = 0;
                }
            }
            out.notify()?;
            stats.finish(src.stats())?;
        }
    }
    tracing::info!(stage = "driver", samples = n, "source ended");
    Ok(())
}
