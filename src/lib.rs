//! rlgd: the daemon's library side. The binary (`src/main.rs`) is a thin CLI
//! over these modules:
//!
//! * [`cli`]: the offline commands, `rlgd strip` (ICD §5: the estimator or
//!   a baseline over a recording, the same per-sample step as the daemon)
//!   and `rlgd sim` (recordings, truth and config from the simulator);
//! * [`daemon`]: `rlgd run`: the [`daemon::supervisor`] and its rules
//!   ([`daemon::lifecycle`]), the [`daemon::stages`] (driver, estimator
//!   workers, fusion), [`daemon::systemd`] and [`daemon::realtime`];
//! * [`logging`]: `tracing` to journald under systemd, else to stderr;

#![forbid(unsafe_code)]
// Textbook index loops over the three axes read closer to the equations.
#![allow(clippy::needless_range_loop)]

pub mod cli;
pub mod daemon;
pub mod logging;
