//! rlgd: the daemon's library side. The binary (`src/main.rs`) is a thin CLI
//! over these modules:
//!
//! * [`config`]: the configuration file (ICD §2), two-phase parsing with
//!   errors naming file, line and key;
//! * [`strip`]: `rlgd strip` (ICD §5), the estimator (or a baseline) over a
//!   recording, the same per-sample step as the daemon;
//! * [`sim`]: `rlgd sim`, recordings, truth and config from the simulator;
//! * [`report`]: `rlgd report`, the paper's validation figures and every
//!   method compared on one recording or simulation;
//! * [`stages`]: the daemon: driver, estimator workers, fusion, supervisor
//!   (and its systemd notifications, [`stages::notify`]);
//! * [`logging`]: `tracing` to journald under systemd, else to stderr;
//! * [`monitor`]: what the `rlgmon` binary needs of a configuration.

// Textbook index loops over the three axes read closer to the equations.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod logging;
pub mod monitor;
pub mod report;
pub mod sim;
pub mod stages;
pub mod strip;
