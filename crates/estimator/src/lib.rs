//! Dither stripping for mechanically dithered ring laser gyros.
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Textbook index loops read closer to the equations than iterator chains.
#![allow(clippy::needless_range_loop)]

pub mod baselines;
pub mod config;
pub mod estimator;
pub mod fit;
pub mod lse;
pub mod osc;
pub mod standin;

pub use config::{EstimatorConfig, EstimatorSettings, SettingError, WindowKind};
pub use estimator::{
    phase_taps, AxisEstimator, AxisInput, AxisOutput, Reason, State, WarmStart, MAX_SPLIT_PERIODS,
    SPAN_VALID_MAX,
};
pub use standin::{FrozenStrip, Integrity};
