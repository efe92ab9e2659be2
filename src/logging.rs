//! Logging through `tracing`: to journald when systemd runs rlgd (its
//! `JOURNAL_STREAM` names the stderr the process has), as structured
//! entries whose fields (`STAGE`, `AXIS`, `SEQ`, ...) `journalctl` can
//! filter on; to stderr otherwise (and when journald cannot be reached).
//!
//! The level: `RUST_LOG` if set (any `tracing_subscriber::EnvFilter`
//! directive), else the config's `[log] level`, else `warn`.

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::EnvFilter;

pub use rlg_config::{check_level, DEFAULT_LEVEL};

/// Where the log goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sink {
    /// journald's native protocol (`/run/systemd/journal/socket`).
    Journald,
    /// Formatted lines on stderr.
    Stderr,
}

/// True if stderr is the stream systemd connected to the journal:
/// `JOURNAL_STREAM` is `<device>:<inode>` of it (systemd.exec(5)); a child
/// whose stderr was redirected elsewhere keeps the variable but not the stream.
pub fn stderr_is_journal() -> bool {
    use std::os::unix::fs::MetadataExt;
    let Ok(v) = std::env::var("JOURNAL_STREAM") else {
        return false;
    };
    let Some((dev, ino)) = v.split_once(':') else {
        return false;
    };
    let (Ok(dev), Ok(ino)) = (dev.parse::<u64>(), ino.parse::<u64>()) else {
        return false;
    };
    std::fs::metadata("/proc/self/fd/2").is_ok_and(|m| m.dev() == dev && m.ino() == ino)
}

/// The filter: `RUST_LOG`, else `config_level`, else [`DEFAULT_LEVEL`];
/// the second value is a complaint about a `RUST_LOG` that does not parse.
fn filter(config_level: Option<&str>) -> (EnvFilter, Option<String>) {
    let fallback = || EnvFilter::new(config_level.unwrap_or(DEFAULT_LEVEL));
    match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => match EnvFilter::try_new(&v) {
            Ok(f) => (f, None),
            Err(e) => (fallback(), Some(format!("RUST_LOG `{v}` ignored: {e}"))),
        },
        _ => (fallback(), None),
    }
}

/// Installs the global subscriber; `config_level` is the config's `[log]
/// level` (already validated). Returns where the log goes.
pub fn init(config_level: Option<&str>) -> Sink {
    let (filter, complaint) = filter(config_level);
    let journald = if stderr_is_journal() {
        match tracing_journald::layer() {
            Ok(l) => Some(
                // fields as they are named in the code (STAGE, AXIS, SEQ), not F_STAGE
                l.with_field_prefix(None)
                    .with_syslog_identifier("rlgd".into())
                    // syslog's meaning: info is 6 (tracing-journald: 5, notice),
                    // so that `journalctl -p notice` hides the routine
                    .with_priority_mappings(tracing_journald::PriorityMappings {
                        error: tracing_journald::Priority::Error,
                        warn: tracing_journald::Priority::Warning,
                        info: tracing_journald::Priority::Informational,
                        debug: tracing_journald::Priority::Debug,
                        trace: tracing_journald::Priority::Debug,
                    }),
            ),
            Err(e) => {
                eprintln!("rlgd: journald not reachable ({e}); logging to stderr");
                None
            }
        }
    } else {
        None
    };
    let sink = if journald.is_some() {
        Sink::Journald
    } else {
        Sink::Stderr
    };
    let fmt = journald.is_none().then(|| {
        tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
    });
    tracing_subscriber::registry()
        .with(filter)
        .with(journald)
        .with(fmt)
        .init();
    if let Some(c) = complaint {
        tracing::warn!("{c}");
    }
    sink
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_checked() {
        for ok in [
            "info",
            "warn",
            "debug,rlgd::daemon::stages::fusion=trace",
            "error",
        ] {
            assert_eq!(check_level(ok), Ok(()), "{ok}");
        }
        for bad in ["", "  ", "loud", "info,=x=y"] {
            assert!(check_level(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn journal_stream_must_name_our_stderr() {
        // whatever stderr is in the test harness, these never match it
        for v in ["", "x", "1:", "0:0", "18446744073709551615:1"] {
            std::env::set_var("JOURNAL_STREAM", v);
            assert!(!stderr_is_journal(), "{v:?}");
        }
        std::env::remove_var("JOURNAL_STREAM");
        assert!(!stderr_is_journal());
    }
}
