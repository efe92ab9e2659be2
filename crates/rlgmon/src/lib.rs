//! rlgmon: the health monitor of rlgd. It subscribes to the daemon's
//! `rlg/health` (fusion, ~10 Hz) and `rlg/stages` (supervisor, 1 Hz)
//! services, never creating them, and turns what arrives into a verdict
//! (ok, degraded, failed) with its reasons.
//!
//! * [`model`]: [`Monitor`] (the pure state: latest messages, a 10 s window
//!   of counters, a 10 min history) and its [`Snapshot`] (verdict, per-axis
//!   and pipeline views; the `--once --json` document). The rules of the
//!   verdict are in the module's doc.
//! * [`feed`]: [`Feed`], the open-only iceoryx2 subscribers.
//! * [`ui`]: the ratatui dashboard; [`ui::render_lines`] draws it into a
//!   test backend.
//! * [`text`]: the `--watch` log line.
//! * [`app`]: the modes [`app::once`], [`app::watch`], [`app::tui`].
//!
//! Units: counts are pulses per sample period unless named otherwise; the
//! V/F bias's rate equivalent is deg/h ([`rlg_config::AxisConfig::bias_deg_h`]); times are
//! CLOCK_MONOTONIC ns, the clock of every `t_ns` on the wire.
//!
//! ```no_run
//! use rlgmon::{app, AxisNominal, Nominal};
//! let axis = |dither_hz| AxisNominal {
//!     config: rlg_config::AxisConfig {
//!         dither_hz,
//!         rlg_pulse_arcsec: 1.5,
//!         vf_pulse_arcsec: 1.2,
//!     },
//!     min_dither_fraction: 0.3,
//! };
//! let o = app::Options {
//!     nominal: Nominal {
//!         source: "example".into(),
//!         rate_hz: 2000.0,
//!         axes: [axis(412.0), axis(523.0), axis(617.0)],
//!     },
//!     stale_s: 1.0,
//!     node_name: "rlgmon".into(),
//!     ipc: rlg_ipc::IpcContext::discover(&rlg_ipc::Discovery::default())?,
//! };
//! let s = app::once(&o)?;
//! println!("{}", serde_json::to_string(&s)?);
//! std::process::exit(i32::from(s.exit_code));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod app;
pub mod feed;
pub mod model;
mod nominal;
pub mod text;
pub mod ui;

pub use feed::Feed;
pub use model::{AxisNominal, Monitor, Nominal, Snapshot, Status};

/// Errors of the monitor.
#[derive(Debug, thiserror::Error)]
pub enum MonError {
    /// iceoryx2: the node could not be created, or a service exists but
    /// does not match (another rlgd version?).
    #[error(transparent)]
    Ipc(#[from] rlg_ipc::IpcError),
    /// The terminal could not be set up, drawn or read.
    #[error("terminal: {0}")]
    Terminal(std::io::Error),
    /// Writing the output failed.
    #[error("writing output: {0}")]
    Output(std::io::Error),
    /// Serialising the snapshot failed.
    #[error("JSON: {0}")]
    Json(serde_json::Error),
    /// Installing the signal handlers failed.
    #[error("signal handler: {0}")]
    Signal(std::io::Error),
}
