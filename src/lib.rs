//! rlgd: the daemon's library side. The binary (`src/main.rs`) is a thin CLI
//! over these modules:
//!
//! * [`strip`]: `rlgd strip` (ICD §5), the estimator (or a baseline) over a
//!   recording, the same per-sample step as the daemon;
//! * [`sim`]: `rlgd sim`, recordings, truth and config from the simulator;
//! * [`stages`]: the daemon: driver, estimator workers, fusion, supervisor
//!   (and its systemd notifications, [`stages::notify`]);
//! * [`logging`]: `tracing` to journald under systemd, else to stderr;

// Textbook index loops over the three axes read closer to the equations.
#![allow(clippy::needless_range_loop)]

pub mod logging;
pub mod sim;
pub mod stages;
pub mod strip;
