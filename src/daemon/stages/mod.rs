//! The stages the supervisor runs as processes: [`driver`] (samples ->
//! `rlg/raw`), [`worker`] (one axis' estimator: `rlg/raw` ->
//! `rlg/axis/<axis>`), [`fusion`] (the axes -> `rlg/rate`, `rlg/health`).

pub mod driver;
pub mod fusion;
pub mod worker;
