//! `rlgmon`: the health monitor of a running rlgd (live dashboard,
//! `--once --json` for monitoring systems, `--watch` for logs). A thin CLI
//! over the `rlgmon` library; the configuration is read with rlgd's own
//! parser (`rlg-config`), so the derived figures use exactly what the daemon
//! uses.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{ArgGroup, Parser};
use rlg_config::Config;
use rlgmon::app;

/// Exit code when rlgmon itself fails (bad arguments or config, terminal,
/// iceoryx2 errors): UNKNOWN in the monitoring plugin convention.
const EXIT_UNKNOWN: u8 = 3;

/// rlgmon shows whether rlgd's dither stripping is healthy: per axis the
/// estimator state and its reason, K, V/F bias (counts and deg/h), tracked
/// dither frequency, phase mismatch, fit residual, dither amplitude with a
/// lock-in warning, sparklines of bias and K; for the pipeline the sample
/// rate, gaps and lost frames, latency, stage CPU and restarts, and the
/// stripped-vs-trapped integrity difference.
///
/// Without --once or --watch: the live dashboard (q quits, p pauses, arrow
/// keys pick the axis in detail).
///
/// --once: one snapshot, exit code 0 ok, 1 degraded, 2 failed or no daemon
/// (3: rlgmon itself failed).
///
/// It reads rlg/health and rlg/stages of the daemon on the same
/// RLGD_IOX2_PREFIX, and never creates them.
///
/// Example: rlgmon --once --json
#[derive(Debug, Parser)]
#[command(name = "rlgmon", version, about, long_about)]
#[command(group(ArgGroup::new("mode").args(["once", "watch"])))]
struct Cli {
    /// The daemon's configuration (ICD §2): sample rate, pulse weights and
    /// nominal dither frequencies for the derived figures; default: the
    /// embedded one, as `rlgd run` uses without --config.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print one health snapshot and exit with 0 (ok), 1 (degraded) or 2
    /// (failed, stale or no daemon). Takes at most ~1.3 s.
    #[arg(long)]
    once: bool,
    /// Print one line per second (for logs) until Ctrl-C.
    #[arg(long)]
    watch: bool,
    /// With --once: the snapshot as a JSON document; with --watch: one JSON
    /// object per line.
    #[arg(long, requires = "mode")]
    json: bool,
    /// Health older than this is stale (the daemon stopped publishing), s.
    #[arg(long, value_name = "S", default_value_t = rlgmon::model::DEFAULT_STALE_S)]
    stale_s: f64,
}

fn run(cli: Cli) -> Result<u8> {
    anyhow::ensure!(
        cli.stale_s.is_finite() && cli.stale_s > 0.0,
        "--stale-s: must be a finite number > 0, got {}",
        cli.stale_s
    );
    let cfg = match &cli.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded_default(),
    };
    let o = app::Options {
        nominal: rlgmon::Nominal::from_config(&cfg),
        stale_s: cli.stale_s,
        node_name: "rlgmon".into(),
        ipc: ipc_context()?,
    };
    let mut out = std::io::stdout().lock();
    if cli.once {
        let s = app::once(&o).context("observing rlg/health")?;
        if cli.json {
            writeln!(out, "{}", s.to_json_pretty().context("JSON")?).context("writing")?;
        } else {
            writeln!(out, "{}", rlgmon::text::line(&s, &rlgmon::text::utc_now()))
                .context("writing")?;
        }
        out.flush().context("writing")?;
        return Ok(s.exit_code);
    }
    if cli.watch {
        app::watch(&o, &mut out, cli.json).context("watching rlg/health")?;
        return Ok(0);
    }
    drop(out);
    app::tui(&o).context("dashboard")?;
    Ok(0)
}

/// The daemon's iceoryx2 instance, from this process's environment
/// (`RLGD_IOX2_CONFIG`, `RLGD_IOX2_PREFIX`, `HOME`) as the daemon reads it.
fn ipc_context() -> Result<rlg_ipc::IpcContext> {
    let d = rlg_ipc::Discovery::from_vars(|k| std::env::var_os(k));
    Ok(rlg_ipc::IpcContext::discover(&d)?)
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(EXIT_UNKNOWN)
            } else {
                ExitCode::SUCCESS // --help, --version
            };
        }
    };
    // the dashboard owns the terminal: no log lines over it unless asked for
    let default_filter = if cli.once || cli.watch { "warn" } else { "off" };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| default_filter.into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match run(cli).context("rlgmon") {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            let chain: Vec<String> = e.chain().skip(1).map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::from(EXIT_UNKNOWN)
        }
    }
}
