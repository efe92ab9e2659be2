//! The rlgd configuration file (ICD §2): TOML, parsed in two phases (raw with
//! spans, then validated), every error naming file, line and key.
//!
//! Every key, unit and default is listed in `docs/icd.md` (§2, §8.1).

use std::path::{Path, PathBuf};

use rlg_estimator::{EstimatorConfig, EstimatorSettings, WindowKind};
use rlg_types::Axis;
use rlg_wire::FrameLayout;
use serde::{Deserialize, Serialize};
use serde_path_to_error::Segment;
use toml::Spanned;

/// A configuration error: `file:line: key: message`, or `file: message`
/// when no line and key apply (the file cannot be read).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", if *.line == 0 && .key.is_empty() { format!("{}: {}", .file, .message) } else { format!("{}:{}: {}: {}", .file, .line, .key, .message) })]
pub struct ConfigError {
    /// The file (or `<embedded default>`).
    pub file: String,
    /// 1-based line of the offending key or value (0 when unknown).
    pub line: usize,
    /// Dotted key, e.g. `axis.x.dither_hz` (empty when none applies).
    pub key: String,
    /// What is wrong.
    pub message: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    sampling: Spanned<RawSampling>,
    axis: Spanned<RawAxes>,
    #[serde(default)]
    estimator: Option<Spanned<RawEstimator>>,
    #[serde(default)]
    can: Option<Spanned<RawCan>>,
    #[serde(default)]
    realtime: Option<Spanned<RawRealtimeAll>>,
    #[serde(default)]
    fusion: Option<Spanned<RawFusion>>,
    #[serde(default)]
    log: Option<Spanned<RawLog>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLog {
    level: Option<Spanned<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFusion {
    late_ms: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealtimeAll {
    driver: Option<Spanned<RawRealtime>>,
    estimator: Option<Spanned<RawRealtime>>,
    fusion: Option<Spanned<RawRealtime>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealtime {
    priority: Option<Spanned<i64>>,
    cpus: Option<Spanned<Vec<i64>>>,
    mlockall: Option<Spanned<bool>>,
    spin: Option<Spanned<bool>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSampling {
    rate_hz: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxes {
    x: Option<Spanned<RawAxis>>,
    y: Option<Spanned<RawAxis>>,
    z: Option<Spanned<RawAxis>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    dither_hz: Spanned<f64>,
    rlg_pulse_arcsec: Spanned<f64>,
    vf_pulse_arcsec: Spanned<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEstimator {
    window: Option<Spanned<String>>,
    window_s: Option<Spanned<f64>>,
    ramp: Option<Spanned<bool>>,
    gain_tau_s: Option<Spanned<f64>>,
    track_frequency: Option<Spanned<bool>>,
    freq_tau_s: Option<Spanned<f64>>,
    max_freq_offset_hz: Option<Spanned<f64>>,
    phase_compensation: Option<Spanned<bool>>,
    converge_s: Option<Spanned<f64>>,
    max_gain_error: Option<Spanned<f64>>,
    min_dither_fraction: Option<Spanned<f64>>,
    dither_peak_rate_dps: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCan {
    dbc: Option<Spanned<String>>,
    max_rate_dps: Option<Spanned<f64>>,
}

/// CAN settings (ICD §6).
#[derive(Debug, Clone, PartialEq)]
pub struct CanConfig {
    /// DBC file describing the frame layout; `None`: the embedded `config/rlg.dbc`.
    pub dbc: Option<PathBuf>,
    /// The frame layout read from it (checked when the config is loaded).
    pub layout: FrameLayout,
    /// Largest physical rate of the block (case + dither), deg/s: sets when a
    /// gap's increment is flagged as a counter ambiguity.
    pub max_rate_dps: f64,
}

/// One axis as configured (`[axis.<name>]`, serialised by its TOML keys).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisConfig {
    /// Nominal dither frequency, Hz.
    pub dither_hz: f64,
    /// RLG pulse weight, arcsec.
    pub rlg_pulse_arcsec: f64,
    /// Nominal V/F pulse weight, arcsec.
    pub vf_pulse_arcsec: f64,
}

impl AxisConfig {
    /// Nominal gain K, RLG counts per V/F count: `vf_pulse_arcsec /
    /// rlg_pulse_arcsec`.
    pub fn k_nominal(&self) -> f64 {
        self.vf_pulse_arcsec / self.rlg_pulse_arcsec
    }

    /// The deg/h equivalent of a V/F bias of `bias_counts` V/F counts per
    /// sample period at `rate_hz`: the rate error it would make if it were
    /// not removed (the daemon's status line and rlgmon show it).
    ///
    /// Math note: `b` [V/F counts / period] x `w_vf` [arcsec / V/F count] x
    /// `f_s` [periods / s] = arcsec/s, and 1 arcsec/s = (1/3600 deg) /
    /// (1/3600 h) = 1 deg/h, so `deg/h = b * w_vf * f_s`. The V/F pulse
    /// weight is the estimated one, `w_vf = K * rlg_pulse_arcsec` (K: RLG
    /// counts per V/F count, the weight the stripping applies), or the
    /// nominal `vf_pulse_arcsec` while K is not a finite positive number.
    pub fn bias_deg_h(&self, bias_counts: f64, k_gain: f64, rate_hz: f64) -> f64 {
        let w_vf = if k_gain.is_finite() && k_gain > 0.0 {
            k_gain * self.rlg_pulse_arcsec
        } else {
            self.vf_pulse_arcsec
        };
        bias_counts * w_vf * rate_hz
    }
}

/// The validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Where it came from.
    pub source: String,
    /// INS sample rate, Hz.
    pub rate_hz: f64,
    /// Axes x, y, z.
    pub axes: [AxisConfig; 3],
    /// Estimator per axis (validated).
    pub estimators: [EstimatorConfig; 3],
    /// CAN settings.
    pub can: CanConfig,
    /// Real-time settings per stage: driver, estimator (all three), fusion.
    pub realtime: [Realtime; 3],
    /// Fusion publishes without an axis whose message is this late, ms
    /// (`None`: min(100 ms, 200 sample periods), so that the backlog
    /// released then fits a 256-sample subscriber buffer).
    pub fusion_late_ms: Option<f64>,
    /// `[log] level`: a `tracing` filter (`RUST_LOG` overrides it); `None`:
    /// [`DEFAULT_LEVEL`].
    pub log_level: Option<String>,
}

/// Real-time settings of one stage (`[realtime.<stage>]`); all optional and
/// applied at the stage's start, with a warning (and continued service) when
/// the system does not permit them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Realtime {
    /// SCHED_FIFO priority 1..=99 (`None`: the default scheduler).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub priority: Option<i32>,
    /// CPUs to pin the stage to (empty: no pinning).
    pub cpus: Vec<usize>,
    /// Lock all memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`).
    pub mlockall: bool,
    /// Busy-poll instead of sleeping in a WaitSet (the driver spins to its
    /// deadlines): for isolated cores. Between empty polls the stage yields
    /// its CPU, so spinning stages can share cores.
    pub spin: bool,
}

/// Index of a stage in [`Config::realtime`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// `rlgd driver`.
    Driver = 0,
    /// `rlgd estimator`.
    Estimator = 1,
    /// `rlgd fusion`.
    Fusion = 2,
}

/// The configuration `rlgd run` uses without `--config`: the built-in
/// simulated gyro at 2 kHz.
pub const EMBEDDED_DEFAULT: &str = include_str!("../../../config/default.toml");

/// A valid mask (bit i: axis i) as the status lines show it: `xyz`, `x-z`, `---`.
pub fn valid_axes(mask: u16) -> String {
    Axis::ALL
        .into_iter()
        .map(|a| if mask & a.bit() != 0 { a.name() } else { "-" })
        .collect()
}

/// The dotted key at byte `offset` of a document that does not parse (no
/// deserialiser path to it): the nearest `[table]` header above it and, if
/// the line is `key = value`, that key.
fn key_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let line_end = text[offset..]
        .find('\n')
        .map(|i| offset + i)
        .unwrap_or(text.len());
    let line = text[line_start..line_end].trim();
    let mut table = String::new();
    for l in text[..line_start].lines().rev() {
        let l = l.trim();
        if l.starts_with('[') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            break;
        }
    }
    if line.starts_with('[') {
        let header = line.trim_matches(|c| c == '[' || c == ']').trim();
        return if header.is_empty() { "-" } else { header }.to_string();
    }
    match line.split_once('=') {
        Some((k, _)) if k.trim().is_empty() && table.is_empty() => "-".into(),
        Some((k, _)) if k.trim().is_empty() => table,
        Some((k, _)) if table.is_empty() => k.trim().to_string(),
        Some((k, _)) => format!("{table}.{}", k.trim()),
        None if table.is_empty() => "-".into(),
        None => table,
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The raw document of `text`: a syntax error is named at the key the
/// scanner ([`key_at`]) finds at its span; a deserialisation error (a wrong
/// type, an unknown or missing key) at the key path that
/// `serde_path_to_error` tracked, on the line of toml's span.
fn parse_raw(text: &str, file: &str) -> Result<RawConfig, ConfigError> {
    let error = |e: &toml::de::Error, key: String| ConfigError {
        file: file.to_string(),
        line: e.span().map(|s| line_of(text, s.start)).unwrap_or(0),
        key,
        message: e.message().trim().to_string(),
    };
    let de = toml::Deserializer::parse(text).map_err(|e| {
        // an empty span at 0 or one over the whole document: the root table
        let key = match e.span() {
            Some(s) if !(s.start == 0 && (s.end == 0 || s.end >= text.trim_end().len())) => {
                key_at(text, s.start)
            }
            _ => "-".into(),
        };
        error(&e, key)
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        // the path through `Spanned`'s private fields: only the config's keys
        let mut key: Vec<&str> = e
            .path()
            .iter()
            .filter_map(|s| match s {
                Segment::Map { key } if !key.starts_with("$__serde_spanned_private") => {
                    Some(key.as_str())
                }
                _ => None,
            })
            .collect();
        // a missing key is named in the message, the path ends at its table
        let msg = e.inner().message();
        if let Some(f) = msg
            .strip_prefix("missing field `")
            .and_then(|m| m.split('`').next())
        {
            key.push(f);
        }
        let key = if key.is_empty() {
            "-".into()
        } else {
            key.join(".")
        };
        error(e.inner(), key)
    })
}

/// The config key of [`EstimatorSettings`] field `key` for axis `axis`:
/// `sampling.rate_hz`, `axis.<a>.{dither_hz, rlg_pulse_arcsec,
/// vf_pulse_arcsec}`, else `estimator.<key>` (one table for all axes).
fn settings_key(axis: Axis, key: &str) -> String {
    match key {
        "rate_hz" => "sampling.rate_hz".into(),
        "dither_hz" | "rlg_pulse_arcsec" | "vf_pulse_arcsec" => {
            format!("axis.{axis}.{key}")
        }
        k => format!("estimator.{k}"),
    }
}

/// The reason of a settings error, with the axis where the key does not name it.
fn settings_message(axis: Axis, se: rlg_estimator::SettingError) -> String {
    match se.key {
        "dither_hz" | "rlg_pulse_arcsec" | "vf_pulse_arcsec" => se.reason,
        _ => format!("{} (axis {axis})", se.reason),
    }
}

impl Config {
    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.display().to_string(),
            line: 0,
            key: String::new(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The embedded default (simulated gyro).
    pub fn embedded_default() -> Self {
        Self::parse(EMBEDDED_DEFAULT, "<embedded default>")
            .expect("embedded default config is valid")
    }

    /// Parses and validates TOML `text`; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let err = |span: std::ops::Range<usize>, key: &str, message: String| ConfigError {
            file: file.to_string(),
            line: line_of(text, span.start),
            key: key.to_string(),
            message,
        };
        let raw = parse_raw(text, file)?;
        let finite_pos = |v: &Spanned<f64>, key: &str| -> Result<f64, ConfigError> {
            let x = *v.get_ref();
            if x.is_finite() && x > 0.0 {
                Ok(x)
            } else {
                Err(err(
                    v.span(),
                    key,
                    format!("must be a finite number > 0, got {x}"),
                ))
            }
        };
        let rate_hz = finite_pos(&raw.sampling.get_ref().rate_hz, "sampling.rate_hz")?;
        if !(100.0..=100_000.0).contains(&rate_hz) {
            return Err(err(
                raw.sampling.get_ref().rate_hz.span(),
                "sampling.rate_hz",
                format!("{rate_hz} Hz is outside 100..=100000 Hz"),
            ));
        }
        let ax = raw.axis.get_ref();
        // a missing axis is named here: serde would report it at the first
        // `[axis.*]` header as if a key of that axis were missing
        let mut raw_axes = Vec::with_capacity(3);
        for (name, a) in Axis::ALL.into_iter().zip([&ax.x, &ax.y, &ax.z]) {
            match a {
                Some(a) => raw_axes.push(a.get_ref()),
                None => {
                    return Err(err(
                        raw.axis.span(),
                        &format!("axis.{name}"),
                        format!(
                            "missing table [axis.{name}] (every config has [axis.x], [axis.y] and [axis.z])"
                        ),
                    ))
                }
            }
        }
        let mut axes = Vec::with_capacity(3);
        for (name, a) in Axis::ALL.into_iter().zip(raw_axes.iter().copied()) {
            axes.push(AxisConfig {
                dither_hz: finite_pos(&a.dither_hz, &format!("axis.{name}.dither_hz"))?,
                rlg_pulse_arcsec: finite_pos(
                    &a.rlg_pulse_arcsec,
                    &format!("axis.{name}.rlg_pulse_arcsec"),
                )?,
                vf_pulse_arcsec: finite_pos(
                    &a.vf_pulse_arcsec,
                    &format!("axis.{name}.vf_pulse_arcsec"),
                )?,
            });
        }
        let est_raw = raw.estimator.as_ref().map(|e| e.get_ref());
        let default_est = RawEstimator::default();
        let e = est_raw.unwrap_or(&default_est);
        let est_span = raw.estimator.as_ref().map(|e| e.span()).unwrap_or(0..0);
        // spans of estimator keys, for errors raised by EstimatorConfig::new
        let span_of = |key: &str| -> std::ops::Range<usize> {
            let s = match key {
                "window_s" => e.window_s.as_ref().map(|v| v.span()),
                "gain_tau_s" => e.gain_tau_s.as_ref().map(|v| v.span()),
                "freq_tau_s" => e.freq_tau_s.as_ref().map(|v| v.span()),
                "max_freq_offset_hz" => e.max_freq_offset_hz.as_ref().map(|v| v.span()),
                "converge_s" => e.converge_s.as_ref().map(|v| v.span()),
                "max_gain_error" => e.max_gain_error.as_ref().map(|v| v.span()),
                "min_dither_fraction" => e.min_dither_fraction.as_ref().map(|v| v.span()),
                "dither_peak_rate_dps" => e.dither_peak_rate_dps.as_ref().map(|v| v.span()),
                _ => None,
            };
            s.unwrap_or(est_span.clone())
        };
        let window = match &e.window {
            None => WindowKind::Rectangular,
            Some(w) => match w.get_ref().as_str() {
                "rectangular" => WindowKind::Rectangular,
                "exponential" => WindowKind::Exponential,
                other => {
                    return Err(err(
                        w.span(),
                        "estimator.window",
                        format!("`{other}` is not a window kind (rectangular | exponential)"),
                    ))
                }
            },
        };
        let mut estimators = Vec::with_capacity(3);
        for (i, a) in axes.iter().enumerate() {
            let mut s = EstimatorSettings::with_defaults(
                rate_hz,
                a.dither_hz,
                a.rlg_pulse_arcsec,
                a.vf_pulse_arcsec,
            );
            s.window = window;
            macro_rules! set {
                ($field:ident) => {
                    if let Some(v) = &e.$field {
                        s.$field = *v.get_ref();
                    }
                };
            }
            set!(window_s);
            set!(ramp);
            set!(gain_tau_s);
            set!(track_frequency);
            set!(freq_tau_s);
            set!(max_freq_offset_hz);
            set!(phase_compensation);
            set!(converge_s);
            set!(max_gain_error);
            set!(min_dither_fraction);
            set!(dither_peak_rate_dps);
            let c = EstimatorConfig::new(s).map_err(|se| {
                let raw_axis = raw_axes[i];
                // each key at its own value (the review found the pulse
                // weights and the rate reported at `dither_hz`)
                let span = match se.key {
                    "dither_hz" => raw_axis.dither_hz.span(),
                    "rlg_pulse_arcsec" => raw_axis.rlg_pulse_arcsec.span(),
                    "vf_pulse_arcsec" => raw_axis.vf_pulse_arcsec.span(),
                    "rate_hz" => raw.sampling.get_ref().rate_hz.span(),
                    k => span_of(k),
                };
                err(
                    span,
                    &settings_key(Axis::ALL[i], se.key),
                    settings_message(Axis::ALL[i], se),
                )
            })?;
            estimators.push(c);
        }
        // distinct dither frequencies, tracking ranges apart
        let sep = 2.0 * estimators[0].settings.max_freq_offset_hz;
        for i in 0..3 {
            for j in i + 1..3 {
                if (axes[i].dither_hz - axes[j].dither_hz).abs() <= sep {
                    return Err(err(
                        raw_axes[j].dither_hz.span(),
                        &format!("axis.{}.dither_hz", Axis::ALL[j]),
                        format!(
                            "{} Hz is within {sep} Hz of axis {} ({} Hz): the three axes' dither \
                             frequencies must differ by more than twice estimator.max_freq_offset_hz",
                            axes[j].dither_hz, Axis::ALL[i], axes[i].dither_hz
                        ),
                    ));
                }
            }
        }
        let c = raw.can.as_ref().map(|c| c.get_ref());
        let max_rate_dps = match c.and_then(|c| c.max_rate_dps.as_ref()) {
            Some(v) => finite_pos(v, "can.max_rate_dps")?,
            None => 1000.0,
        };
        let dbc = c.and_then(|c| c.dbc.as_ref()).map(|d| {
            let p = PathBuf::from(d.get_ref());
            let p = if p.is_relative() {
                // relative to the config file's folder
                Path::new(file)
                    .parent()
                    .map(|dir| dir.join(&p))
                    .unwrap_or(p)
            } else {
                p
            };
            (p, d.span())
        });
        // the DBC is read now: a missing or bad one refuses the config
        let layout = match &dbc {
            None => FrameLayout::default_layout(),
            Some((p, span)) => std::fs::read_to_string(p)
                .map_err(|e| format!("cannot read `{}`: {e}", p.display()))
                .and_then(|text| {
                    FrameLayout::from_dbc_str(&text).map_err(|e| format!("`{}`: {e}", p.display()))
                })
                .map_err(|m| err(span.clone(), "can.dbc", m))?,
        };
        let dbc = dbc.map(|(p, _)| p);
        let mut realtime: [Realtime; 3] = Default::default();
        if let Some(rt) = raw.realtime.as_ref().map(|r| r.get_ref()) {
            for (i, (name, r)) in [
                ("driver", &rt.driver),
                ("estimator", &rt.estimator),
                ("fusion", &rt.fusion),
            ]
            .into_iter()
            .enumerate()
            {
                let Some(r) = r.as_ref().map(|r| r.get_ref()) else {
                    continue;
                };
                if let Some(p) = &r.priority {
                    let v = *p.get_ref();
                    if !(1..=99).contains(&v) {
                        return Err(err(
                            p.span(),
                            &format!("realtime.{name}.priority"),
                            format!("{v} is outside 1..=99"),
                        ));
                    }
                    realtime[i].priority = Some(v as i32);
                }
                if let Some(c) = &r.cpus {
                    let ncpu = std::thread::available_parallelism()
                        .map(|n| n.get())
                        .unwrap_or(1024)
                        .max(1024);
                    for &v in c.get_ref() {
                        if !(0..ncpu as i64).contains(&v) {
                            return Err(err(
                                c.span(),
                                &format!("realtime.{name}.cpus"),
                                format!("{v} is not a CPU index"),
                            ));
                        }
                        realtime[i].cpus.push(v as usize);
                    }
                }
                realtime[i].mlockall = r.mlockall.as_ref().map(|m| *m.get_ref()).unwrap_or(false);
                realtime[i].spin = r.spin.as_ref().map(|m| *m.get_ref()).unwrap_or(false);
            }
        }
        let fusion_late_ms = match raw
            .fusion
            .as_ref()
            .and_then(|f| f.get_ref().late_ms.as_ref())
        {
            Some(v) => {
                let x = *v.get_ref();
                if !(10.0..=10_000.0).contains(&x) {
                    return Err(err(
                        v.span(),
                        "fusion.late_ms",
                        format!("{x} ms is outside 10..=10000"),
                    ));
                }
                Some(x)
            }
            None => None,
        };
        let log_level = match raw.log.as_ref().and_then(|l| l.get_ref().level.as_ref()) {
            Some(v) => {
                check_level(v.get_ref()).map_err(|m| err(v.span(), "log.level", m))?;
                Some(v.get_ref().trim().to_string())
            }
            None => None,
        };
        let axes: [AxisConfig; 3] = axes.try_into().expect("three axes");
        let estimators: [EstimatorConfig; 3] = estimators.try_into().expect("three axes");
        Ok(Config {
            source: file.to_string(),
            rate_hz,
            axes,
            estimators,
            can: CanConfig {
                dbc,
                layout,
                max_rate_dps,
            },
            realtime,
            fusion_late_ms,
            log_level,
        })
    }

    /// The same configuration at another sample rate (`--rate-hz`), re-validated.
    pub fn with_rate_hz(&self, rate_hz: f64) -> Result<Self, ConfigError> {
        let err = |key: &str, message: String| ConfigError {
            file: self.source.clone(),
            line: 0,
            key: key.to_string(),
            message: format!("{message} (with --rate-hz {rate_hz})"),
        };
        if !(rate_hz.is_finite() && (100.0..=100_000.0).contains(&rate_hz)) {
            return Err(err(
                "sampling.rate_hz",
                "must lie in 100..=100000 Hz".into(),
            ));
        }
        let mut c = self.clone();
        c.rate_hz = rate_hz;
        for (a, e) in Axis::ALL.into_iter().zip(c.estimators.iter_mut()) {
            let mut s = e.settings.clone();
            s.rate_hz = rate_hz;
            *e = EstimatorConfig::new(s)
                .map_err(|se| err(&settings_key(a, se.key), settings_message(a, se)))?;
        }
        Ok(c)
    }

    /// Largest counter increment per sample period on any channel, counts:
    /// what the CAN assembler needs to flag counter ambiguities.
    pub fn max_counts_per_period(&self) -> u32 {
        let w = self
            .axes
            .iter()
            .map(|a| a.rlg_pulse_arcsec.min(a.vf_pulse_arcsec))
            .fold(f64::INFINITY, f64::min);
        let counts = self.can.max_rate_dps * 3600.0 / w / self.rate_hz;
        counts.ceil().clamp(1.0, u32::MAX as f64) as u32
    }

    /// The effective settings as TOML, defaults filled in: each section's
    /// values written by `toml`'s serializer, and as a comment what TOML
    /// cannot hold as a value (a default that is a rule, the embedded DBC,
    /// `RUST_LOG`'s precedence). Loads back as the same configuration
    /// (test).
    pub fn effective_toml(&self) -> Result<String, toml::ser::Error> {
        #[derive(Serialize)]
        struct Sampling {
            rate_hz: f64,
        }
        #[derive(Serialize)]
        struct Estimator {
            window: &'static str,
            window_s: f64,
            ramp: bool,
            gain_tau_s: f64,
            track_frequency: bool,
            freq_tau_s: f64,
            max_freq_offset_hz: f64,
            phase_compensation: bool,
            converge_s: f64,
            max_gain_error: f64,
            min_dither_fraction: f64,
            dither_peak_rate_dps: f64,
        }
        #[derive(Serialize)]
        struct Fusion {
            #[serde(skip_serializing_if = "Option::is_none")]
            late_ms: Option<f64>,
        }
        #[derive(Serialize)]
        struct Log<'a> {
            level: &'a str,
        }
        #[derive(Serialize)]
        struct Can {
            #[serde(skip_serializing_if = "Option::is_none")]
            dbc: Option<String>,
            max_rate_dps: f64,
        }
        /// `[header]`, the comment lines, the values.
        fn section(
            out: &mut String,
            header: &str,
            comments: &[String],
            values: &impl Serialize,
        ) -> Result<(), toml::ser::Error> {
            out.push_str(&format!("\n[{header}]\n"));
            for c in comments {
                out.push_str(&format!("# {c}\n"));
            }
            out.push_str(&toml::to_string(values)?);
            Ok(())
        }
        let mut out = format!("# effective configuration of {}\n", self.source);
        let rate_hz = self.rate_hz;
        section(&mut out, "sampling", &[], &Sampling { rate_hz })?;
        for (axis, a) in Axis::ALL.into_iter().zip(&self.axes) {
            section(&mut out, &format!("axis.{axis}"), &[], a)?;
        }
        let e = &self.estimators[0].settings;
        let estimator = Estimator {
            window: match e.window {
                WindowKind::Rectangular => "rectangular",
                WindowKind::Exponential => "exponential",
            },
            window_s: e.window_s,
            ramp: e.ramp,
            gain_tau_s: e.gain_tau_s,
            track_frequency: e.track_frequency,
            freq_tau_s: e.freq_tau_s,
            max_freq_offset_hz: e.max_freq_offset_hz,
            phase_compensation: e.phase_compensation,
            converge_s: e.converge_s,
            max_gain_error: e.max_gain_error,
            min_dither_fraction: e.min_dither_fraction,
            dither_peak_rate_dps: e.dither_peak_rate_dps,
        };
        section(&mut out, "estimator", &[], &estimator)?;
        for (stage, r) in ["driver", "estimator", "fusion"].iter().zip(&self.realtime) {
            let comments = match r.priority {
                Some(_) => vec![],
                None => vec!["priority: default scheduler".to_string()],
            };
            section(&mut out, &format!("realtime.{stage}"), &comments, r)?;
        }
        let late = match self.fusion_late_ms {
            Some(_) => vec![],
            None => vec![format!(
                "late_ms: default min(100 ms, 200 periods) = {} ms",
                (100.0f64).min(200.0 * 1000.0 / self.rate_hz)
            )],
        };
        let late_ms = self.fusion_late_ms;
        section(&mut out, "fusion", &late, &Fusion { late_ms })?;
        let level = self.log_level.as_deref().unwrap_or(DEFAULT_LEVEL);
        let rust_log = ["RUST_LOG, when set, overrides this".to_string()];
        section(&mut out, "log", &rust_log, &Log { level })?;
        // the embedded DBC as a comment: a `dbc = "<embedded ...>"` key
        // named a file that does not exist, so the output did not load back
        let dbc = self.can.dbc.as_ref().map(|p| p.display().to_string());
        let embedded = match dbc {
            Some(_) => vec![],
            None => vec!["dbc: the embedded config/rlg.dbc".to_string()],
        };
        let max_rate_dps = self.can.max_rate_dps;
        section(&mut out, "can", &embedded, &Can { dbc, max_rate_dps })?;
        Ok(out)
    }
}

/// Level when neither `RUST_LOG` nor `[log] level` is given.
pub const DEFAULT_LEVEL: &str = "warn";

/// Checks a `[log] level` value: comma-separated directives, each a level
/// (`off`, `error`, `warn`, `info`, `debug`, `trace`) or `target=level`,
/// e.g. `info` or `warn,rlgd::daemon::stages::fusion=debug` (a bare word that is no
/// level, which `EnvFilter` would take for a target, is refused: a typo
/// must not silence the log).
pub fn check_level(level: &str) -> Result<(), String> {
    const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    if level.trim().is_empty() {
        return Err("is empty".into());
    }
    for d in level.split(',').map(str::trim) {
        let lv = match d.rsplit_once('=') {
            Some((target, lv)) if !target.is_empty() && !target.contains('=') => lv,
            Some(_) => return Err(format!("`{d}` is not `target=level`")),
            None => d,
        };
        if !LEVELS.contains(&lv.to_ascii_lowercase().as_str()) {
            return Err(format!(
                "`{lv}` is not a level (off, error, warn, info, debug, trace)"
            ));
        }
    }
    tracing_subscriber::EnvFilter::builder()
        .parse(level)
        .map(|_| ())
        .map_err(|e| e.to_string())
}
