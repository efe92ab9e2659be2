//! `rlgd`: dither stripping for mechanically dithered ring laser gyros.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use rlg_config::Config;
use rlg_report::{ReportInput, ReportOptions};
use rlg_source::InputFormat;
use rlg_types::Axis;
use rlgd::cli::sim::SimOptions;
use rlgd::cli::strip::{Method, StripOptions};

/// rlgd turns the raw counters of a three-axis mechanically dithered ring
/// laser gyro into dither-free angular increments.
///
/// Offline: `rlgd sim` makes a recording of a simulated gyro (with its truth
/// and config); `rlgd strip` runs a recording through exactly the estimator
/// the daemon runs; `rlgd report` draws the paper's validation figures and
/// compares every method on a recording or simulation. Units are SI (rad, s)
/// unless a name says otherwise.
#[derive(Debug, Parser)]
#[command(name = "rlgd", version, about, long_about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Strip a recording (raw CSV or candump log) into stripped increments.
    ///
    /// Writes one row `seq,t_s,dtheta_x,dtheta_y,dtheta_z,valid` per input
    /// sample (candump: per complete sample after the first, which sets the
    /// counter baseline). Causal: row k uses samples up to k only.
    ///
    /// Example: rlgd strip --config out/config.toml --input out/raw.csv --output out/stripped.csv
    Strip {
        /// Configuration file (ICD §2).
        #[arg(long, value_name = "FILE.toml")]
        config: PathBuf,
        /// Recording: raw CSV (ICD §3) or candump log (ICD §6).
        #[arg(long, value_name = "RAW")]
        input: PathBuf,
        /// Stripped CSV to write (ICD §4).
        #[arg(long, value_name = "OUT.csv")]
        output: PathBuf,
        /// Input format; default from the extension (.csv, .log).
        #[arg(long, value_enum)]
        format: Option<InputFormat>,
        /// Stripping method: rlgd's estimator or one of the baselines.
        #[arg(long, value_enum, default_value = "estimator")]
        method: Method,
        /// Add per-axis diagnostic columns: k_*, bias_* (V/F counts per
        /// sample), freq_* (Hz), phase_* (rad), state_* (0 warming,
        /// 1 converged, 2 degraded).
        #[arg(long)]
        diagnostics: bool,
        /// Count and skip malformed candump lines and CSV rows instead of
        /// stopping (the summary line counts them as malformed_lines; a
        /// skipped CSV row is a gap).
        #[arg(long)]
        lenient: bool,
        /// No progress display.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Simulate a gyro: writes raw.csv, raw.log (candump), truth.csv and
    /// config.toml (the gyro's nominal values) into a folder.
    ///
    /// Example: rlgd sim --scenario maneuver --out out/
    Sim {
        /// Preset: paper (2000 s static), maneuver, vibration, static, demo, random,
        /// realistic (120 s static, a real gyro's behaviour), realistic-maneuver.
        #[arg(long, default_value = "paper")]
        scenario: gyro_sim::Scenario,
        /// Seed of every random process (same seed, same recording).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Duration, s (default: the preset's).
        #[arg(long)]
        duration: Option<f64>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Do not write the candump log.
        #[arg(long)]
        no_candump: bool,
        /// No progress display.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Reproduce the paper's validation on a recording or a simulation:
    /// figures (PNG), a table comparing every method, report.md.
    ///
    /// Runs rlgd's estimator, the paper's fixed-frequency batch LSE, the
    /// STD-ratio gain, differentiation, trapping and (with truth) the oracle
    /// (the same reconstruction with the true K, bias and phase) on the same
    /// samples, and writes into --out:
    ///
    /// * <run>-angle.png: integrated angle per axis over the whole run,
    ///   stripped vs trapped vs truth, and the error in RLG pulses.
    ///
    /// * <run>-start-end.png: the first 0.25 s after the warm-up and the last
    ///   0.25 s at INS rate, in pulses (the paper's Figs. 3-4: stripped within
    ///   quantisation of trapped over the run; under motion, minus the
    ///   reference, with trapping at its cycle ends).
    ///
    /// * <run>-rapid.png: 50 ms around each axis' largest |rate| (from the
    ///   truth, else from the trapped angle), stripped vs trapped at INS rate
    ///   (the paper's Fig. 2: trapping updates once per dither cycle).
    ///
    /// * <run>-estimates.png: V/F bias, gain K, dither frequency and phase
    ///   lag over time, truth beside them.
    ///
    /// * <run>-spectrum.png: the stripped rate's spectrum around each dither
    ///   frequency (residual dither), oracle and baselines beside it.
    ///
    /// * report.md (the table, the figures, the definitions) and metrics.csv
    ///   (the table at full precision).
    ///
    /// Table columns, per method and axis (x / y / z): max and RMS
    /// integrated-angle error after the warm-up, in RLG pulses and arcsec;
    /// drift, the least-squares slope of that error (deg/h); residual dither,
    /// the mean amplitude at the dither frequency in 1 s blocks (counts);
    /// output rate, outputs carrying new information per second (the sample
    /// rate for strippers, one per dither cycle for trapping); lag, the group
    /// delay by construction, and its fit against the true rate when there
    /// is motion. The reference is the truth (--truth, or --scenario);
    /// without truth it is trapping at whole dither cycles (so a constant
    /// offset cannot show) and the oracle is left out.
    ///
    /// Example (the figures of docs/validation.md, ~12 s): rlgd report --scenario paper --out report/
    ///
    /// Example: rlgd report --config rec/config.toml --input rec/raw.csv --truth rec/truth.csv --out rec/report/
    Report {
        /// Configuration of the recording (ICD §2).
        #[arg(long, value_name = "FILE.toml", required_unless_present = "scenario")]
        config: Option<PathBuf>,
        /// Recording: raw CSV (ICD §3) or candump log (ICD §6).
        #[arg(long, value_name = "RAW", required_unless_present = "scenario")]
        input: Option<PathBuf>,
        /// Format of --input; default from the extension (.csv, .log).
        #[arg(long, value_enum)]
        format: Option<InputFormat>,
        /// The truth CSV written by `rlgd sim` (errors against it, oracle).
        #[arg(long, value_name = "T")]
        truth: Option<PathBuf>,
        /// Simulate instead of reading a recording: a preset of `rlgd sim`;
        /// `paper` runs the paper's two tests (2000 s static and the
        /// maneuver run).
        #[arg(long, conflicts_with_all = ["config", "input", "truth", "format"])]
        scenario: Option<gyro_sim::Scenario>,
        /// Seed of the simulation.
        #[arg(long, default_value_t = 1, requires = "scenario")]
        seed: u64,
        /// Duration of every simulated run, s (default: the preset's).
        #[arg(long, requires = "scenario")]
        duration: Option<f64>,
        /// Start of the error statistics, s from the start.
        #[arg(long, default_value_t = rlg_report::DEFAULT_WARMUP_S)]
        warmup: f64,
        /// Output folder (created).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// No progress display.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run the daemon: the supervisor starts the stages as processes over
    /// iceoryx2 (driver -> estimator x, y, z -> fusion -> `rlg/rate`),
    /// restarts a crashed one, stops them in order on Ctrl-C, and prints one
    /// status line per second (samples, valid axes, latency, K and V/F bias
    /// per axis).
    ///
    /// Without --config and --input: the built-in simulated gyro at 2 kHz.
    ///
    /// Example: rlgd run --duration 30
    Run {
        #[command(flatten)]
        common: StageArgs,
        #[command(flatten)]
        source: SourceArgs,
        /// No status lines.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Stage: sample the counters and publish raw samples on `rlg/raw`.
    Driver {
        #[command(flatten)]
        common: StageArgs,
        #[command(flatten)]
        source: SourceArgs,
    },
    /// Stage: one axis' estimator (`rlg/raw` -> `rlg/axis/<axis>`).
    Estimator {
        #[command(flatten)]
        common: StageArgs,
        /// The axis: x, y or z.
        #[arg(long)]
        axis: Axis,
    },
    /// Stage: align the axes and publish `rlg/rate` (ICD §7).
    Fusion {
        #[command(flatten)]
        common: StageArgs,
        /// Continue `rlg/rate` after this sample (the last one a predecessor
        /// published), from the internal services' history: the supervisor
        /// passes it when it restarts fusion.
        #[arg(long, value_name = "SEQ")]
        resume_after: Option<u64>,
    },
    /// Validate a configuration and print the effective settings, defaults
    /// filled in.
    CheckConfig {
        /// Configuration file; without it, the embedded default.
        file: Option<PathBuf>,
    },
}

/// Arguments every stage takes.
#[derive(Debug, Clone, clap::Args)]
struct StageArgs {
    /// Configuration file (ICD §2); default: the embedded one (simulated gyro).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Override sampling.rate_hz (the simulated gyro runs at this rate).
    #[arg(long)]
    rate_hz: Option<f64>,
}

impl StageArgs {
    /// Every stage starts here: it follows its supervisor (dies with it),
    /// then loads its configuration.
    fn load(&self) -> Result<Config> {
        rlgd::daemon::supervisor::follow_supervisor()?;
        let cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::embedded_default(),
        };
        Ok(match self.rate_hz {
            Some(r) => cfg.with_rate_hz(r)?,
            None => cfg,
        })
    }
}

/// The driver's source.
#[derive(Debug, Clone, clap::Args)]
struct SourceArgs {
    /// Replay this recording (raw CSV or candump) instead of the simulated gyro.
    #[arg(long, value_name = "RAW")]
    input: Option<PathBuf>,
    /// Read the counters live from this SocketCAN interface (e.g. can0).
    #[arg(long, value_name = "IFACE", conflicts_with = "input")]
    can: Option<String>,
    /// Format of --input; default from the extension.
    #[arg(long, value_enum)]
    format: Option<InputFormat>,
    /// Replay as fast as the pipeline takes it (never dropping) instead of at the recorded pace.
    #[arg(long)]
    fast: bool,
    /// Count (in `rlg/health`'s source counters) and skip malformed lines of
    /// the recording instead of stopping at the first one.
    #[arg(long, requires = "input")]
    lenient: bool,
    /// Seed of the simulated gyro.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop the simulated gyro after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Continue after this sample (the last one a predecessor published):
    /// the supervisor passes it when it restarts the driver.
    #[arg(long, value_name = "SEQ", requires = "resume_t0_ns")]
    resume_after: Option<u64>,
    /// The time origin of the run being resumed (CLOCK_MONOTONIC ns).
    #[arg(long, value_name = "NS", requires = "resume_after")]
    resume_t0_ns: Option<u64>,
}

impl SourceArgs {
    fn source(&self) -> Result<rlgd::daemon::stages::driver::Source> {
        if let Some(d) = self.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration: must be a finite number > 0, got {d}"
            );
        }
        if let Some(iface) = &self.can {
            return Ok(rlgd::daemon::stages::driver::Source::Can {
                iface: iface.clone(),
            });
        }
        Ok(match &self.input {
            Some(p) => rlgd::daemon::stages::driver::Source::Replay {
                input: p.clone(),
                format: self.format,
                fast: self.fast,
                lenient: self.lenient,
            },
            None => rlgd::daemon::stages::driver::Source::Sim {
                seed: self.seed,
                duration_s: self.duration,
            },
        })
    }

    /// As command-line arguments for the driver child.
    fn to_args(&self) -> Vec<String> {
        let mut a = vec!["--seed".to_string(), self.seed.to_string()];
        if let Some(p) = &self.input {
            a.push("--input".into());
            a.push(p.display().to_string());
        }
        if let Some(c) = &self.can {
            a.push("--can".into());
            a.push(c.clone());
        }
        if let Some(f) = self.format {
            a.push("--format".into());
            a.push(match f {
                InputFormat::Csv => "csv".into(),
                InputFormat::Candump => "candump".into(),
            });
        }
        if self.fast {
            a.push("--fast".into());
        }
        if self.lenient {
            a.push("--lenient".into());
        }
        if let Some(d) = self.duration {
            a.push("--duration".into());
            a.push(d.to_string());
        }
        a
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Strip {
            config,
            input,
            output,
            format,
            method,
            diagnostics,
            lenient,
            quiet,
        } => {
            let cfg = Config::load(&config)?;
            let o = StripOptions {
                input,
                output,
                format,
                method,
                diagnostics,
                lenient,
                progress: !quiet,
            };
            let s = rlgd::cli::strip::run(&cfg, &o)?;
            tracing::info!(
                rows = s.rows,
                seconds = s.seconds,
                source = %s.stats,
                "stripped"
            );
            if !quiet {
                eprintln!(
                    "{} rows in {:.2} s ({:.2} M samples/s); valid x/y/z {}/{}/{}; source: {}",
                    s.rows,
                    s.seconds,
                    s.rows as f64 / s.seconds.max(1e-9) / 1e6,
                    s.valid[0],
                    s.valid[1],
                    s.valid[2],
                    s.stats
                );
            }
        }
        Cmd::Sim {
            scenario,
            seed,
            duration,
            out,
            no_candump,
            quiet,
        } => {
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "--duration: must be a finite number > 0, got {d}"
                );
            }
            let o = SimOptions {
                scenario,
                seed,
                duration_s: duration,
                out,
                candump: !no_candump,
                progress: !quiet,
            };
            let f = rlgd::cli::sim::run(&o)?;
            if !quiet {
                eprintln!(
                    "{} samples: {}, {}{}, {}",
                    f.samples,
                    f.raw_csv.display(),
                    f.candump
                        .as_ref()
                        .map(|p| format!("{}, ", p.display()))
                        .unwrap_or_default(),
                    f.truth.display(),
                    f.config.display()
                );
            }
        }
        Cmd::Report {
            config,
            input,
            format,
            truth,
            scenario,
            seed,
            duration,
            warmup,
            out,
            quiet,
        } => {
            let input = match (scenario, config, input) {
                (Some(scenario), _, _) => {
                    if let Some(d) = duration {
                        anyhow::ensure!(
                            d.is_finite() && d > 0.0,
                            "--duration: must be a finite number > 0, got {d}"
                        );
                    }
                    ReportInput::Scenario {
                        scenario,
                        seed,
                        duration_s: duration,
                    }
                }
                (None, Some(config), Some(input)) => ReportInput::Recording {
                    config,
                    input,
                    format,
                    truth,
                },
                _ => anyhow::bail!("give --config and --input, or --scenario"),
            };
            let o = ReportOptions {
                input,
                out,
                warmup_s: warmup,
                progress: !quiet,
                command: command_line(),
            };
            let s = rlg_report::run(&o)?;
            // the binary's one line: where the report is
            println!("{}", s.report_md.display());
            if !quiet {
                eprintln!(
                    "report: {} run(s), {} figures, metrics {} ({:.1} s)",
                    s.runs.len(),
                    s.runs.iter().map(|r| r.figures.len()).sum::<usize>(),
                    s.metrics_csv.display(),
                    s.seconds
                );
            }
        }
        Cmd::Run {
            common,
            source,
            quiet,
        } => {
            let cfg = common.load()?;
            // validate before starting anything: a bad config (DBC
            // included) or recording refuses to start instead of running
            // degraded
            if let rlgd::daemon::stages::driver::Source::Replay {
                input,
                format,
                lenient,
                ..
            } = source.source()?
            {
                rlg_source::open_recording(
                    &input,
                    &rlgd::cli::strip::recording_options(&cfg, format, lenient),
                )?;
            }
            let o = rlgd::daemon::supervisor::RunOptions {
                config: common.config.clone(),
                rate_hz: common.rate_hz,
                driver_args: source.to_args(),
                quiet,
            };
            rlgd::daemon::supervisor::run(&ipc_context()?, &cfg, &o)?;
        }
        Cmd::Driver { common, source } => {
            let cfg = common.load()?;
            let resume = source
                .resume_after
                .zip(source.resume_t0_ns)
                .map(|(seq, t0_ns)| rlgd::daemon::stages::driver::Resume { seq, t0_ns });
            rlgd::daemon::stages::driver::run(&ipc_context()?, &cfg, &source.source()?, resume)?;
        }
        Cmd::Estimator { common, axis } => {
            let cfg = common.load()?;
            rlgd::daemon::stages::worker::run(&ipc_context()?, &cfg, axis)?;
        }
        Cmd::Fusion {
            common,
            resume_after,
        } => {
            let cfg = common.load()?;
            rlgd::daemon::stages::fusion::run(&ipc_context()?, &cfg, resume_after)?;
        }
        Cmd::CheckConfig { file } => {
            let cfg = match &file {
                Some(p) => Config::load(p)?,
                None => Config::embedded_default(),
            };
            let text = cfg
                .effective_toml()
                .with_context(|| format!("writing the effective settings of {}", cfg.source))?;
            print!("{text}");
        }
    }
    Ok(())
}

/// The iceoryx2 instance of this process, built once here at the edge:
/// `RLGD_IOX2_CONFIG`, `RLGD_IOX2_PREFIX`, `HOME` (the stages `rlgd run`
/// starts inherit the environment, and with it the same instance).
fn ipc_context() -> Result<rlg_ipc::IpcContext> {
    let d = rlg_ipc::Discovery::from_vars(|k| std::env::var_os(k));
    Ok(rlg_ipc::IpcContext::discover(&d)?)
}

/// The command line as typed (arguments with spaces quoted), for the report.
fn command_line() -> String {
    let mut args = std::env::args();
    let mut v = vec!["rlgd".to_string()];
    args.next();
    v.extend(args.map(|a| {
        if a.contains(char::is_whitespace) {
            format!("'{a}'")
        } else {
            a
        }
    }));
    v.join(" ")
}

impl Cmd {
    /// The config file the command reads, for its `[log] level`.
    fn config_file(&self) -> Option<&std::path::Path> {
        match self {
            Cmd::Strip { config, .. } => Some(config),
            Cmd::Report { config, .. } => config.as_deref(),
            Cmd::Run { common, .. }
            | Cmd::Driver { common, .. }
            | Cmd::Estimator { common, .. }
            | Cmd::Fusion { common, .. } => common.config.as_deref(),
            Cmd::Sim { .. } | Cmd::CheckConfig { .. } => None,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // the level from [log] (a bad config is reported by the command itself)
    let level = cli
        .cmd
        .config_file()
        .and_then(|p| Config::load(p).ok())
        .and_then(|c| c.log_level);
    rlgd::logging::init(level.as_deref());
    match run(cli).context("rlgd") {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // one line: the innermost causes carry file and line
            let chain: Vec<String> = e.chain().skip(1).map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            if e.chain()
                .any(|c| c.is::<rlgd::daemon::stages::driver::InputError>())
            {
                ExitCode::from(rlgd::daemon::stages::driver::EXIT_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
