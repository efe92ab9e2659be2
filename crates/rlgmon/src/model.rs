//! The health model: what the monitor knows (the latest `rlg/health` and
//! `rlg/stages` messages with their receive times, a 10 s window of
//! counters, a 10 min history for the sparklines) and its verdict, the
//! [`Snapshot`]. Pure: no I/O, the clock is passed in (`now_ns`,
//! CLOCK_MONOTONIC, the clock of every `t_ns` on the wire).
//!
//! # The verdict (exit codes 0, 1, 2 of `rlgmon --once`)
//!
//! * **failed** (2): no daemon (`rlg/health` does not exist or has no
//!   publisher); stale (no health message received for more than the stale
//!   limit, 1 s by default, or the newest one was made longer ago than that);
//!   no samples (`published` has not advanced for 1 s, or nothing was ever
//!   published); no axis valid.
//! * **degraded** (1), when not failed: an axis warming, degraded or not
//!   valid; an axis stood in for by fusion; an integrity alarm
//!   (|stripped - trapped| > 3 RLG pulses); the dither stopped or collapsed
//!   (lock-in risk); source error counters or fusion's drops grew within the
//!   last 10 s; sample periods skipped on `rlg/rate` within the last 10 s
//!   (`seq` advanced more than `published` and the source's gaps explain);
//!   estimator or stage restarts within the last 10 s; a stage
//!   down; `rlg/stages` stale (supervisor gone, > 3 s).
//! * **ok** (0): none of these.

use std::collections::VecDeque;

use hdrhistogram::Histogram;
use rlg_config::AxisConfig;
use rlg_ipc::{AxisHealth, HealthMsg, StagesMsg, INTEGRITY_ALARM_PULSES, STAGE_NAMES};
use rlg_types::SourceStats;
use rlg_types::{Axis, Reason, State};
use serde::Serialize;

/// Health older than this is stale (default of `--stale-s`), s.
pub const DEFAULT_STALE_S: f64 = 1.0;
/// Window over which error counters and restarts must not grow, s.
pub const ERROR_WINDOW_S: f64 = 10.0;
/// `rlg/stages` (published at 1 Hz) older than this is stale, s.
pub const STAGES_STALE_S: f64 = 3.0;
/// `published` must advance within this, s (else: no samples).
pub const NO_SAMPLES_S: f64 = 1.0;
/// Resolution of the dither amplitudes in [`Monitor::amp_median`]'s histogram, counts.
const AMP_QUANTUM_COUNTS: f64 = 1e-3;
/// One history point per this many seconds (the sparklines).
pub const HISTORY_STEP_S: f64 = 1.0;
/// History points kept (10 minutes at [`HISTORY_STEP_S`]).
pub const HISTORY_LEN: usize = 600;
/// An RLG dither amplitude below this (counts per sample) is a stopped dither.
pub const DITHER_FLOOR_COUNTS: f64 = 1.0;
/// Name and version of the JSON snapshot's layout.
pub const SCHEMA: &str = "rlgmon-health/1";

const NS: f64 = 1e9;

/// One axis as configured (what the monitor compares against).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisNominal {
    /// Nominal dither frequency and pulse weights (with the gain and
    /// bias-rate conversions, [`AxisConfig::bias_deg_h`]).
    pub config: AxisConfig,
    /// The estimator's `min_dither_fraction`: a dither amplitude below this
    /// fraction of its usual level has collapsed.
    pub min_dither_fraction: f64,
}

/// The configuration the daemon runs with, as far as the monitor needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct Nominal {
    /// Where it came from (a file, or `<embedded default>`).
    pub source: String,
    /// INS sample rate, Hz.
    pub rate_hz: f64,
    /// Axes x, y, z.
    pub axes: [AxisNominal; 3],
}

/// Peak dither rate, deg/s, from the per-sample dither amplitude `amp_counts`
/// (pulses of weight `pulse_arcsec`) at dither frequency `freq_hz` and sample
/// rate `rate_hz`.
///
/// Math note: the increment over one period `dt` of `theta' = R sin(w t)` is
/// `(2 R / w) sin(w dt / 2)` in amplitude, so `R = A w / (2 sin(w dt / 2))`
/// with `A = amp_counts * pulse_arcsec / 3600` deg. NaN when undefined.
pub fn dither_peak_dps(amp_counts: f64, pulse_arcsec: f64, freq_hz: f64, rate_hz: f64) -> f64 {
    let w = std::f64::consts::TAU * freq_hz;
    let s = (w / (2.0 * rate_hz)).sin();
    if !(s.is_finite() && s > 0.0) {
        return f64::NAN;
    }
    amp_counts * pulse_arcsec / 3600.0 * w / (2.0 * s)
}

/// The overall verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Every axis converged and valid, nothing growing.
    Ok,
    /// Stripping goes on, but something needs attention.
    Degraded,
    /// No usable output: no daemon, stale, no samples or no axis valid.
    Failed,
}

impl Status {
    /// Exit code of `rlgmon --once` (monitoring plugin convention).
    pub fn exit_code(self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::Degraded => 1,
            Status::Failed => 2,
        }
    }

    /// Upper-case word for the screen and the log line.
    pub fn word(self) -> &'static str {
        match self {
            Status::Ok => "OK",
            Status::Degraded => "DEGRADED",
            Status::Failed => "FAILED",
        }
    }
}

/// Whether a daemon is there and talking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Daemon {
    /// Health messages arrive.
    Running,
    /// `rlg/health` is open but nothing arrived yet (within the stale limit).
    Waiting,
    /// No `rlg/health` service, or no publisher on it.
    NoDaemon,
    /// `rlg/health` has a publisher but no fresh message.
    Stale,
}

/// One finding behind the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    /// Its weight: `degraded` or `failed`.
    pub level: Status,
    /// Stable kebab-case code (`no-daemon`, `stale`, `no-samples`,
    /// `no-axis-valid`, `axis-warming`, `axis-degraded`, `axis-invalid`,
    /// `stand-in`, `integrity-alarm`, `dither-stopped`, `dither-collapsed`,
    /// `source-errors`, `samples-skipped`, `restarts`, `stage-down`,
    /// `stages-stale`).
    pub code: &'static str,
    /// The axis it is about, if any.
    pub axis: Option<Axis>,
    /// What a person reads.
    pub text: String,
}

impl Problem {
    fn new(level: Status, code: &'static str, axis: Option<usize>, text: String) -> Self {
        Self {
            level,
            code,
            axis: axis.and_then(Axis::from_index),
            text,
        }
    }
}

/// Dither warning of an axis (lock-in risk).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DitherWarning {
    /// The RLG dither amplitude is below [`DITHER_FLOOR_COUNTS`]: the block
    /// no longer oscillates, the gyro locks in at low rates.
    Stopped,
    /// The estimator says `dither-lost`, or the amplitude fell below
    /// `min_dither_fraction` of its median over the history.
    Collapsed,
}

/// One axis in a [`Snapshot`]. `None` stands for a value not defined yet (NaN).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisView {
    /// `x`, `y` or `z`.
    pub axis: Axis,
    /// `warming`, `converged`, `degraded` (or `unknown-<code>`).
    pub state: String,
    /// The estimator's reason (`ok`, `window-filling`, `settling`,
    /// `dither-lost`, `vf-lost`, `gain-out-of-range`, `frequency-at-limit`,
    /// `ill-conditioned`, `gap`, or `unknown-<code>`).
    pub reason: String,
    /// Converged and healthy (its bit in `rlg/rate`'s `valid`).
    pub valid: bool,
    /// Fusion strips this axis itself now (worker late or dead).
    pub stand_in: bool,
    /// Gain K, RLG counts per V/F count.
    pub k_gain: Option<f64>,
    /// Nominal K (`vf_pulse_arcsec / rlg_pulse_arcsec`).
    pub k_nominal: f64,
    /// K relative to nominal, %.
    pub k_error_pct: Option<f64>,
    /// V/F bias, V/F counts per sample period.
    pub bias_counts: Option<f64>,
    /// Its rate equivalent, deg/h (see [`AxisConfig::bias_deg_h`]).
    pub bias_deg_h: Option<f64>,
    /// Tracked dither frequency, Hz.
    pub freq_hz: Option<f64>,
    /// Configured (nominal) dither frequency, Hz.
    pub nominal_hz: f64,
    /// Tracked minus nominal, Hz.
    pub freq_offset_hz: Option<f64>,
    /// V/F phase mismatch (lag), rad.
    pub phase_rad: Option<f64>,
    /// V/F fit residual RMS, counts.
    pub residual_counts: Option<f64>,
    /// RLG dither amplitude, counts per sample.
    pub amp_rlg_counts: Option<f64>,
    /// V/F dither amplitude, counts per sample.
    pub amp_vf_counts: Option<f64>,
    /// Peak dither rate from the RLG amplitude, deg/s (see [`dither_peak_dps`]).
    pub dither_peak_dps: Option<f64>,
    /// Lock-in warning, if any.
    pub dither_warning: Option<DitherWarning>,
    /// Stripped minus trapped integrated angle, RLG pulses (`None` before
    /// its reference).
    pub integrity_pulses: Option<f64>,
    /// Largest |integrity| since the reference, RLG pulses.
    pub integrity_worst_pulses: Option<f64>,
    /// |integrity| above 3 pulses.
    pub integrity_alarm: bool,
    /// Samples fusion stripped for this axis with frozen parameters.
    pub stand_in_samples: u64,
    /// Dither cycles the integrity check has seen.
    pub dither_cycles: u64,
    /// Sample index of the axis' last message.
    pub last_seq: u64,
}

/// Latency percentiles, us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// Maximum.
    pub max: Option<f64>,
}

/// The counters whose growth degrades the pipeline, with their names.
fn error_counters(h: &HealthMsg) -> [(&'static str, u64); 10] {
    let s = &h.source.stats;
    [
        ("gaps", s.gaps),
        ("missing", s.missing),
        ("lost frames", s.lost_frames),
        ("late frames", s.late_frames),
        ("bad dlc", s.bad_dlc),
        ("ambiguous", s.ambiguous),
        ("resyncs", s.resyncs),
        ("malformed lines", s.malformed_lines),
        ("dropped frames", s.dropped_frames),
        ("fusion dropped", h.fusion_dropped),
    ]
}

/// The pipeline in a [`Snapshot`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipelineView {
    /// Last sample index published on `rlg/rate`.
    pub seq: u64,
    /// Messages published since fusion started.
    pub published: u64,
    /// Published rate over fusion's last health period, Hz.
    pub rate_hz: f64,
    /// Configured sample rate, Hz.
    pub nominal_rate_hz: f64,
    /// Latch-to-publish latency over fusion's last health period.
    pub latency_us: Latency,
    /// Messages with an axis stood in for.
    pub stand_ins: u64,
    /// Axis estimator (re)starts seen by fusion.
    pub restarts: u64,
    /// Samples published with pulses missing before them.
    pub gap_samples: u64,
    /// Raw samples fusion lost itself (input overflow).
    pub fusion_dropped: u64,
    /// Age of the driver's counters when fusion sent them, s (`None`: no
    /// driver seen).
    pub source_age_s: Option<f64>,
    /// The driver's counters (cumulative since the driver started).
    pub source: SourceStats,
    /// Sum of the error counters (gaps, missing, lost/late frames, bad DLC,
    /// ambiguous, resyncs, malformed lines, dropped frames, fusion dropped).
    pub errors: u64,
    /// Their growth over `window_s`.
    pub errors_in_window: u64,
    /// The window the growth is measured over, s (at most 10).
    pub window_s: f64,
}

/// One stage process.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageView {
    /// `fusion`, `estimator-x`, `-y`, `-z`, `driver`.
    pub name: &'static str,
    /// Running now.
    pub up: bool,
    /// Process id (0: not running).
    pub pid: u32,
    /// CPU over the supervisor's last second, % of one core.
    pub cpu_pct: f64,
    /// Resident memory, KiB.
    pub rss_kib: u64,
    /// Times the supervisor restarted it.
    pub restarts: u32,
}

/// The supervisor's view of its stages (`rlg/stages`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StagesView {
    /// Age of the message, s.
    pub age_s: f64,
    /// More than 3 s old (the supervisor stopped publishing).
    pub stale: bool,
    /// The supervisor's own CPU, % of one core.
    pub supervisor_cpu_pct: f64,
    /// Per stage.
    pub stages: Vec<StageView>,
}

/// What was last seen of a daemon that is gone or stale.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LastSeen {
    /// Its last published sample index.
    pub seq: u64,
    /// Seconds since that health message was received.
    pub age_s: f64,
}

/// The monitor's verdict and view at one instant: the `--once --json`
/// output, the `--watch` line and what the dashboard draws. While there is
/// no fresh health (no daemon, stale), `pipeline` and `axes` are `None`:
/// old numbers are never shown as current.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// [`SCHEMA`].
    pub schema: &'static str,
    /// The verdict.
    pub status: Status,
    /// `rlgmon --once` exits with this (0 ok, 1 degraded, 2 failed).
    pub exit_code: u8,
    /// Whether a daemon is there and talking.
    pub daemon: Daemon,
    /// Age of the newest health message, s (the larger of receive age and
    /// `t_ns` age).
    pub health_age_s: Option<f64>,
    /// The stale limit in force, s.
    pub stale_after_s: f64,
    /// Configuration the figures are derived with.
    pub config: String,
    /// Findings behind the verdict, worst first.
    pub problems: Vec<Problem>,
    /// The pipeline (`None` unless the daemon is running).
    pub pipeline: Option<PipelineView>,
    /// Axes x, y, z (`None` unless the daemon is running).
    pub axes: Option<Vec<AxisView>>,
    /// The stages (`None` if `rlg/stages` was never seen).
    pub stages: Option<StagesView>,
    /// What was last seen of a gone or stale daemon.
    pub last_seen: Option<LastSeen>,
}

impl Snapshot {
    /// The snapshot as one line of JSON (`--watch --json`).
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// The snapshot as an indented JSON document (`--once --json`).
    pub fn to_json_pretty(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}

/// One point of the sparkline history, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistPoint {
    /// The health message's `t_ns`.
    pub t_ns: u64,
    /// V/F bias, deg/h.
    pub bias_deg_h: [f64; 3],
    /// Gain K.
    pub k_gain: [f64; 3],
    /// RLG dither amplitude, counts per sample.
    pub amp_rlg_counts: [f64; 3],
}

#[derive(Debug, Clone, Copy)]
struct Counters {
    t_ns: u64,
    seq: u64,
    published: u64,
    missing: u64,
    spans: u64,
    errors: [u64; 10],
    restarts: u64,
}

impl Counters {
    fn of(h: &HealthMsg) -> Self {
        Self {
            t_ns: h.t_ns,
            seq: h.seq,
            published: h.published,
            missing: h.source.stats.missing,
            spans: h.source.stats.spans,
            errors: error_counters(h).map(|(_, v)| v),
            restarts: h.restarts,
        }
    }

    /// No counter went down (a restarted fusion starts from 0).
    fn follows(&self, earlier: &Counters) -> bool {
        self.published >= earlier.published
            && self.seq >= earlier.seq
            && self.restarts >= earlier.restarts
            && self.errors.iter().zip(&earlier.errors).all(|(a, b)| a >= b)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    /// Never tried.
    Unknown,
    /// The feed found no daemon.
    Absent(&'static str),
    /// `rlg/health` open since this time.
    Open(u64),
}

/// The monitor's state; feed it messages, take [`Snapshot`]s.
#[derive(Debug, Clone)]
pub struct Monitor {
    nominal: Nominal,
    stale_ns: u64,
    link: Link,
    latest: Option<(HealthMsg, u64)>,
    window: VecDeque<Counters>,
    stages: Option<(StagesMsg, u64)>,
    stage_window: VecDeque<(u64, [u32; 5])>,
    history: VecDeque<HistPoint>,
}

fn fin(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn secs(ns: u64) -> f64 {
    ns as f64 / NS
}

/// `warming`, `converged`, `degraded` for the wire's state code.
pub fn state_name(code: u8) -> String {
    State::from_code(code)
        .map(|s| s.as_str().to_string())
        .unwrap_or_else(|| format!("unknown-{code}"))
}

/// The estimator reason's name for the wire's reason code.
pub fn reason_name(code: u8) -> String {
    Reason::from_code(code)
        .map(|r| r.as_str().to_string())
        .unwrap_or_else(|| format!("unknown-{code}"))
}

impl Monitor {
    /// A monitor for a daemon configured as `nominal`; health older than
    /// `stale_s` seconds is stale (NaN or non-positive: [`DEFAULT_STALE_S`]).
    pub fn new(nominal: Nominal, stale_s: f64) -> Self {
        let stale_s = if stale_s.is_finite() && stale_s > 0.0 {
            stale_s
        } else {
            DEFAULT_STALE_S
        };
        Self {
            nominal,
            stale_ns: (stale_s * NS) as u64,
            link: Link::Unknown,
            latest: None,
            window: VecDeque::with_capacity(128),
            stages: None,
            stage_window: VecDeque::with_capacity(16),
            history: VecDeque::with_capacity(HISTORY_LEN),
        }
    }

    /// The configuration it compares against.
    pub fn nominal(&self) -> &Nominal {
        &self.nominal
    }

    /// The feed opened `rlg/health` at `now_ns`.
    pub fn on_open(&mut self, now_ns: u64) {
        if !matches!(self.link, Link::Open(_)) {
            self.link = Link::Open(now_ns);
        }
    }

    /// The feed found no daemon (`detail` says what it found).
    pub fn on_absent(&mut self, detail: &'static str) {
        self.link = Link::Absent(detail);
    }

    /// No daemon found (yet) and no service open.
    pub fn is_absent(&self) -> bool {
        matches!(self.link, Link::Absent(_))
    }

    /// A health message received at `recv_ns`.
    pub fn on_health(&mut self, m: HealthMsg, recv_ns: u64) {
        let c = Counters::of(&m);
        if self.window.back().is_some_and(|b| !c.follows(b)) {
            // fusion restarted: its counters start again
            self.window.clear();
        }
        self.window.push_back(c);
        let horizon = m.t_ns.saturating_sub((ERROR_WINDOW_S * NS) as u64);
        while self.window.len() > 1 && self.window.front().is_some_and(|f| f.t_ns < horizon) {
            self.window.pop_front();
        }
        let due = self
            .history
            .back()
            .is_none_or(|p| m.t_ns < p.t_ns || m.t_ns - p.t_ns >= (HISTORY_STEP_S * NS) as u64);
        if due {
            if self.history.len() == HISTORY_LEN {
                self.history.pop_front();
            }
            let rate = self.nominal.rate_hz;
            // a warming axis' values are no estimates yet (zeros, nominal K,
            // settling transients): gaps in the sparklines
            let v = |a: usize, x: f64| if m.axes[a].state == 0 { f64::NAN } else { x };
            self.history.push_back(HistPoint {
                t_ns: m.t_ns,
                bias_deg_h: std::array::from_fn(|a| {
                    let h = &m.axes[a];
                    v(
                        a,
                        self.nominal.axes[a]
                            .config
                            .bias_deg_h(h.bias_counts, h.k_gain, rate),
                    )
                }),
                k_gain: std::array::from_fn(|a| v(a, m.axes[a].k_gain)),
                amp_rlg_counts: std::array::from_fn(|a| v(a, m.axes[a].amp_rlg_counts)),
            });
        }
        self.latest = Some((m, recv_ns));
    }

    /// A stages message received at `recv_ns`.
    pub fn on_stages(&mut self, m: StagesMsg, recv_ns: u64) {
        let r = m.stages.map(|s| s.restarts);
        if self
            .stage_window
            .back()
            .is_some_and(|(_, b)| r.iter().zip(b).any(|(x, y)| x < y))
        {
            self.stage_window.clear();
        }
        self.stage_window.push_back((recv_ns, r));
        let horizon = recv_ns.saturating_sub((ERROR_WINDOW_S * NS) as u64);
        while self.stage_window.len() > 1
            && self.stage_window.front().is_some_and(|(t, _)| *t < horizon)
        {
            self.stage_window.pop_front();
        }
        self.stages = Some((m, recv_ns));
    }

    /// The newest health message and when it was received.
    pub fn latest(&self) -> Option<&(HealthMsg, u64)> {
        self.latest.as_ref()
    }

    /// The sparkline history, oldest first (one point per second, 10 min).
    pub fn history(&self) -> impl ExactSizeIterator<Item = &HistPoint> + Clone {
        self.history.iter()
    }

    /// Seconds of health held in the counter window.
    pub fn window_span_s(&self) -> f64 {
        match (self.window.front(), self.window.back()) {
            (Some(f), Some(b)) => secs(b.t_ns.saturating_sub(f.t_ns)),
            _ => 0.0,
        }
    }

    /// A stages message was received.
    pub fn has_stages(&self) -> bool {
        self.stages.is_some()
    }

    /// The verdict and view at `now_ns` (CLOCK_MONOTONIC).
    pub fn snapshot(&self, now_ns: u64) -> Snapshot {
        let mut problems = Vec::new();
        let age_ns = self
            .latest
            .as_ref()
            .map(|(m, r)| now_ns.saturating_sub(*r).max(now_ns.saturating_sub(m.t_ns)));
        let daemon = match self.link {
            Link::Absent(detail) => {
                problems.push(Problem::new(
                    Status::Failed,
                    "no-daemon",
                    None,
                    format!("no daemon: rlg/health {detail}"),
                ));
                Daemon::NoDaemon
            }
            Link::Unknown => {
                problems.push(Problem::new(
                    Status::Failed,
                    "no-daemon",
                    None,
                    "no daemon: rlg/health not looked up yet".into(),
                ));
                Daemon::NoDaemon
            }
            Link::Open(since) => match age_ns {
                Some(a) if a <= self.stale_ns => Daemon::Running,
                Some(a) => {
                    problems.push(Problem::new(
                        Status::Failed,
                        "stale",
                        None,
                        format!(
                            "stale: no health for {:.1} s (limit {:.1} s): the daemon stopped publishing",
                            secs(a),
                            secs(self.stale_ns)
                        ),
                    ));
                    Daemon::Stale
                }
                None if now_ns.saturating_sub(since) > self.stale_ns => {
                    problems.push(Problem::new(
                        Status::Failed,
                        "stale",
                        None,
                        format!(
                            "stale: rlg/health has a publisher but sent nothing in {:.1} s",
                            secs(now_ns.saturating_sub(since))
                        ),
                    ));
                    Daemon::Stale
                }
                None => {
                    problems.push(Problem::new(
                        Status::Failed,
                        "no-health-yet",
                        None,
                        "waiting for the first health message".into(),
                    ));
                    Daemon::Waiting
                }
            },
        };
        let running = daemon == Daemon::Running;
        let (pipeline, axes) = match (&self.latest, running) {
            (Some((m, _)), true) => {
                let axes: Vec<AxisView> = (0..3).map(|a| self.axis_view(m, a)).collect();
                self.pipeline_problems(m, &axes, &mut problems);
                (Some(self.pipeline_view(m)), Some(axes))
            }
            _ => (None, None),
        };
        let stages = self.stages.as_ref().map(|(m, r)| {
            let age = secs(now_ns.saturating_sub(*r));
            StagesView {
                age_s: age,
                stale: age > STAGES_STALE_S,
                supervisor_cpu_pct: m.supervisor_cpu_pct,
                stages: m
                    .stages
                    .iter()
                    .zip(STAGE_NAMES)
                    .map(|(s, name)| StageView {
                        name,
                        up: s.up != 0,
                        pid: s.pid,
                        cpu_pct: s.cpu_pct,
                        rss_kib: s.rss_kib,
                        restarts: s.restarts,
                    })
                    .collect(),
            }
        });
        if let (Some(v), true) = (&stages, running) {
            self.stage_problems(v, &mut problems);
        }
        let last_seen = match (&self.latest, running) {
            (Some((m, r)), false) => Some(LastSeen {
                seq: m.seq,
                age_s: secs(now_ns.saturating_sub(*r)),
            }),
            _ => None,
        };
        problems.sort_by_key(|p| std::cmp::Reverse(p.level));
        let status = problems.iter().map(|p| p.level).max().unwrap_or(Status::Ok);
        Snapshot {
            schema: SCHEMA,
            status,
            exit_code: status.exit_code(),
            daemon,
            health_age_s: age_ns.map(secs),
            stale_after_s: secs(self.stale_ns),
            config: self.nominal.source.clone(),
            problems,
            pipeline,
            axes,
            stages,
            last_seen,
        }
    }

    fn axis_view(&self, m: &HealthMsg, a: usize) -> AxisView {
        let h: &AxisHealth = &m.axes[a];
        let n = &self.nominal.axes[a];
        let rate = self.nominal.rate_hz;
        let freq = if h.freq_hz.is_finite() && h.freq_hz > 0.0 {
            h.freq_hz
        } else {
            n.config.dither_hz
        };
        AxisView {
            axis: Axis::ALL[a],
            state: state_name(h.state),
            reason: reason_name(h.reason),
            valid: h.valid != 0,
            stand_in: h.stand_in != 0,
            k_gain: fin(h.k_gain),
            k_nominal: n.config.k_nominal(),
            k_error_pct: fin((h.k_gain / n.config.k_nominal() - 1.0) * 100.0),
            bias_counts: fin(h.bias_counts),
            bias_deg_h: fin(n.config.bias_deg_h(h.bias_counts, h.k_gain, rate)),
            freq_hz: fin(h.freq_hz),
            nominal_hz: n.config.dither_hz,
            freq_offset_hz: fin(h.freq_hz - n.config.dither_hz),
            phase_rad: fin(h.phase_rad),
            residual_counts: fin(h.residual_counts),
            amp_rlg_counts: fin(h.amp_rlg_counts),
            amp_vf_counts: fin(h.amp_vf_counts),
            dither_peak_dps: fin(dither_peak_dps(
                h.amp_rlg_counts,
                n.config.rlg_pulse_arcsec,
                freq,
                rate,
            )),
            dither_warning: self.dither_warning(h, a),
            integrity_pulses: fin(h.integrity_pulses),
            integrity_worst_pulses: fin(h.integrity_worst_pulses),
            integrity_alarm: h.integrity_alarm != 0,
            stand_in_samples: h.stand_in_samples,
            dither_cycles: h.dither_cycles,
            last_seq: h.last_seq,
        }
    }

    /// Median RLG dither amplitude of axis `a` over the history (its usual
    /// level; `None` below 5 finite points). An HDR histogram of the
    /// amplitudes in units of [`AMP_QUANTUM_COUNTS`], 3 significant digits:
    /// the median is within 0.1 % of the exact one (the check compares it
    /// with `min_dither_fraction` of itself).
    fn amp_median(&self, a: usize) -> Option<f64> {
        let mut h = Histogram::<u64>::new(3).ok()?;
        for x in self.history.iter().map(|p| p.amp_rlg_counts[a]) {
            if x.is_finite() {
                // an amplitude is >= 0; the cast saturates anything else to 0
                h.record((x / AMP_QUANTUM_COUNTS).round() as u64).ok()?;
            }
        }
        if h.len() < 5 {
            return None;
        }
        Some(h.value_at_quantile(0.5) as f64 * AMP_QUANTUM_COUNTS)
    }

    fn dither_warning(&self, h: &AxisHealth, a: usize) -> Option<DitherWarning> {
        let amp = h.amp_rlg_counts;
        // no evidence either way before the first fit: no axis message yet
        // (K 0), the window still filling, or a NaN amplitude
        let fitted = h.k_gain > 0.0
            && !(h.state == 0 && Reason::from_code(h.reason) == Some(Reason::WindowFilling));
        if !fitted {
            return None;
        }
        if amp.is_finite() && amp.abs() < DITHER_FLOOR_COUNTS {
            return Some(DitherWarning::Stopped);
        }
        let frac = self.nominal.axes[a].min_dither_fraction;
        let collapsed = Reason::from_code(h.reason) == Some(Reason::DitherLost)
            || self
                .amp_median(a)
                .is_some_and(|r| amp.is_finite() && amp < frac * r);
        collapsed.then_some(DitherWarning::Collapsed)
    }

    fn pipeline_view(&self, m: &HealthMsg) -> PipelineView {
        let errors: u64 = error_counters(m).iter().map(|(_, v)| v).sum();
        let first = self.window.front();
        let errors_in_window = first
            .map(|f| errors.saturating_sub(f.errors.iter().sum()))
            .unwrap_or(0);
        PipelineView {
            seq: m.seq,
            published: m.published,
            rate_hz: m.rate_hz,
            nominal_rate_hz: self.nominal.rate_hz,
            latency_us: Latency {
                p50: fin(m.latency_us[0]),
                p99: fin(m.latency_us[1]),
                max: fin(m.latency_us[2]),
            },
            stand_ins: m.stand_ins,
            restarts: m.restarts,
            gap_samples: m.gap_samples,
            fusion_dropped: m.fusion_dropped,
            source_age_s: (m.source.t_ns != 0).then(|| secs(m.t_ns.saturating_sub(m.source.t_ns))),
            source: m.source.stats,
            errors,
            errors_in_window,
            window_s: self.window_span_s(),
        }
    }

    /// Seconds since `published` last advanced, if it has not for the
    /// whole window (then: the window's span), from the counter window.
    fn stalled_s(&self) -> f64 {
        let Some(b) = self.window.back() else {
            return 0.0;
        };
        let mut since = b.t_ns;
        for c in self.window.iter().rev() {
            if c.published != b.published {
                break;
            }
            since = c.t_ns;
        }
        secs(b.t_ns.saturating_sub(since))
    }

    fn pipeline_problems(&self, m: &HealthMsg, axes: &[AxisView], out: &mut Vec<Problem>) {
        let stalled = self.stalled_s();
        if m.published == 0 {
            out.push(Problem::new(
                Status::Failed,
                "no-samples",
                None,
                "no samples published yet on rlg/rate".into(),
            ));
        } else if stalled >= NO_SAMPLES_S {
            out.push(Problem::new(
                Status::Failed,
                "no-samples",
                None,
                format!(
                    "no samples published for {stalled:.1} s (last seq {})",
                    m.seq
                ),
            ));
        }
        if !axes.iter().any(|a| a.valid) {
            out.push(Problem::new(
                Status::Failed,
                "no-axis-valid",
                None,
                "no axis valid".into(),
            ));
        }
        for (a, v) in axes.iter().enumerate() {
            self.axis_problems(m, a, v, out);
        }
        if let (Some(f), Some(b)) = (self.window.front(), self.window.back()) {
            let span = secs(b.t_ns.saturating_sub(f.t_ns));
            let grown: Vec<String> = error_counters(m)
                .iter()
                .zip(b.errors.iter().zip(&f.errors))
                .filter(|(_, (now, then))| now > then)
                .map(|((name, _), (now, then))| format!("{name} +{}", now - then))
                .collect();
            if !grown.is_empty() {
                out.push(Problem::new(
                    Status::Degraded,
                    "source-errors",
                    None,
                    format!(
                        "source errors growing in the last {span:.0} s: {}",
                        grown.join(", ")
                    ),
                ));
            }
            // every sample period is published once (ICD §7) unless its
            // pulses are missing at the source (gaps) or a CAN span covers it
            let skipped = (b.seq - f.seq)
                .saturating_sub(b.published - f.published)
                .saturating_sub(b.missing.saturating_sub(f.missing));
            if skipped > 0 && b.spans == f.spans {
                out.push(Problem::new(
                    Status::Degraded,
                    "samples-skipped",
                    None,
                    format!(
                        "rlg/rate skipped {skipped} sample periods in the last {span:.0} s \
                         (seq advanced by {}, {} published, no source gap)",
                        b.seq - f.seq,
                        b.published - f.published
                    ),
                ));
            }
            if b.restarts > f.restarts {
                out.push(Problem::new(
                    Status::Degraded,
                    "restarts",
                    None,
                    format!(
                        "axis estimator (re)starts +{} in the last {span:.0} s",
                        b.restarts - f.restarts
                    ),
                ));
            }
        }
    }

    fn axis_problems(&self, m: &HealthMsg, a: usize, v: &AxisView, out: &mut Vec<Problem>) {
        let n = v.axis;
        let h = &m.axes[a];
        match h.state {
            0 => out.push(Problem::new(
                Status::Degraded,
                "axis-warming",
                Some(a),
                format!("axis {n} warming ({})", v.reason),
            )),
            1 if !v.valid => out.push(Problem::new(
                Status::Degraded,
                "axis-invalid",
                Some(a),
                format!("axis {n} not valid ({})", v.reason),
            )),
            1 => {}
            _ => out.push(Problem::new(
                Status::Degraded,
                "axis-degraded",
                Some(a),
                format!("axis {n} {} ({})", v.state, v.reason),
            )),
        }
        if v.stand_in {
            out.push(Problem::new(
                Status::Degraded,
                "stand-in",
                Some(a),
                format!("axis {n} stripped by fusion's stand-in (worker late or dead)"),
            ));
        }
        if v.integrity_alarm {
            out.push(Problem::new(
                Status::Degraded,
                "integrity-alarm",
                Some(a),
                format!(
                    "axis {n} integrity alarm: stripped - trapped {:+.1} pulses (limit {INTEGRITY_ALARM_PULSES})",
                    h.integrity_pulses
                ),
            ));
        }
        match v.dither_warning {
            Some(DitherWarning::Stopped) => out.push(Problem::new(
                Status::Degraded,
                "dither-stopped",
                Some(a),
                format!(
                    "axis {n} dither stopped (RLG amplitude {:.2} counts): LOCK-IN",
                    h.amp_rlg_counts
                ),
            )),
            Some(DitherWarning::Collapsed) => out.push(Problem::new(
                Status::Degraded,
                "dither-collapsed",
                Some(a),
                format!(
                    "axis {n} dither collapsed (RLG amplitude {:.1} counts): lock-in risk",
                    h.amp_rlg_counts
                ),
            )),
            None => {}
        }
    }

    fn stage_problems(&self, v: &StagesView, out: &mut Vec<Problem>) {
        if v.stale {
            out.push(Problem::new(
                Status::Degraded,
                "stages-stale",
                None,
                format!(
                    "rlg/stages stale for {:.0} s: the supervisor stopped publishing",
                    v.age_s
                ),
            ));
            return;
        }
        for s in v.stages.iter().filter(|s| !s.up) {
            out.push(Problem::new(
                Status::Degraded,
                "stage-down",
                None,
                format!("stage {} down", s.name),
            ));
        }
        if let (Some((t0, first)), Some((t1, last))) =
            (self.stage_window.front(), self.stage_window.back())
        {
            for (k, name) in STAGE_NAMES.iter().enumerate() {
                if last[k] > first[k] {
                    out.push(Problem::new(
                        Status::Degraded,
                        "restarts",
                        None,
                        format!(
                            "stage {name} restarted +{} in the last {:.0} s",
                            last[k] - first[k],
                            secs(t1.saturating_sub(*t0))
                        ),
                    ));
                }
            }
        }
    }
}
