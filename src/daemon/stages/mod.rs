//! The stages the supervisor runs as processes: [`driver`] (samples ->
//! `rlg/raw`), [`worker`] (one axis' estimator: `rlg/raw` ->
//! `rlg/axis/<axis>`), [`fusion`] (the axes -> `rlg/rate`, `rlg/health`);
//! the last two run in the [`event_loop`].

pub mod driver;
pub mod event_loop;
pub mod fusion;
pub mod worker;
