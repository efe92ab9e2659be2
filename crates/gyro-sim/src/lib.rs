//! Physics simulator of a three-axis mechanically dithered ring laser gyro
//! (RLG) with a V/F pickoff chain, emitting [`rlg_types::RawSample`]s together
//! with their ground [`Truth`].
//!
//! A [`SimConfig`] (sample rate, duration, seed, a shared [`MotionProfile`] of
//! the case and one [`AxisPhysics`] per axis) drives a [`Simulator`], an
//! iterator over `(RawSample, Truth)`. [`Scenario`] names ready-made presets
//! (`paper`, `maneuver`, `vibration`, `static`, `demo`, `random`,
//! `realistic`, `realistic-maneuver`) and
//! [`nominal_config_toml`] writes the rlgd configuration (ICD §2) that a user
//! of the simulated gyro would have: nominal values only.
//!
//! ```
//! use gyro_sim::{nominal_config_toml, Scenario, Simulator};
//!
//! let mut cfg = Scenario::Static.config(42);
//! cfg.duration_s = 0.5;
//! let toml = nominal_config_toml(&cfg); // what rlgd would be given
//! assert!(toml.contains("[axis.x]"));
//! let sim = Simulator::new(&cfg)?;
//! assert_eq!(sim.len(), 1000);
//! let mut rlg_x = 0i64;
//! for (sample, truth) in sim {
//!     rlg_x += i64::from(sample.rlg[0]);
//!     assert_eq!(sample.seq, truth.seq);
//! }
//! # let _ = rlg_x;
//! # Ok::<(), gyro_sim::SimError>(())
//! ```
//!
//! # Physics
//!
//! Everything is evaluated in closed form at the latch instants
//! `t_k = (k+1)/rate_hz` (sample `k` covers `(t_{k-1}, t_k]`, `t_{-1} = 0`), so
//! a 2000 s, 2 kHz run takes about a second. Per axis:
//!
//! ```text
//! theta_d(t) = A_m sin(phi(t)),  phi = 2 pi integral f + phi0   (dither, block vs case)
//! theta_c(t)                                                    (case motion, closed form)
//! C_rlg(t)   = floor((theta_c(t) + theta_d(t) - theta_d(0)) / w_rlg + c0_rlg)
//! C_vf(t)    = floor((g(t) theta_d(t - tau) + O(t) - u(0)) / w_vf + c0_vf)
//! ```
//!
//! and the sample carries `C(t_k) - C(t_{k-1})` for both counters. The truth
//! `K = w_vf / (g w_rlg)` and bias `(O(t_k) - O(t_{k-1})) / w_vf` are the
//! quantities of the stripping law `case = RLG - K (VF - b)`. Details and
//! defaults are on [`AxisPhysics`] and [`MotionProfile`].
//!
//! # A real gyro's behaviour
//!
//! Every knob below is off by default (a configuration that sets none of
//! them runs bit for bit as before they existed); each knob's doc states
//! its equation and what a real gyro does.
//!
//! | behaviour | knobs |
//! |---|---|
//! | pulsed dither drive, cycle-phase noise | [`AxisPhysics::amp_law`] ([`AmplitudeLaw`]), [`AxisPhysics::phase_noise_deg_per_sqrt_s`] |
//! | ring-down, drive sag, cold start | [`AxisPhysics::ring_down_s`], [`AxisPhysics::sag_start_s`], [`AxisPhysics::dither_start_s`] and their shape keys |
//! | V/F pickoff noise and nonlinearity | [`AxisPhysics::vf_white_noise_dps_per_sqrt_hz`], [`AxisPhysics::vf_flicker_dps`], [`AxisPhysics::vf_cubic`] |
//! | latch jitter and RLG-V/F skew | [`SimConfig::latch_jitter_s`], [`AxisPhysics::vf_latch_skew_s`] |
//! | cross-axis dither coupling | [`AxisPhysics::dither_coupling`] |
//! | lost CAN frames, bit flips | [`SimConfig::counter_faults`] ([`CounterFaults`], [`BitFlip`]) |
//! | missing CSV rows | [`SimConfig::faults`] ([`StreamFaults`]) |
//!
//! [`Truth`] stays what is knowable (true K, bias, phase lag with the skew,
//! frequency, case angle at the latch), so an oracle stripping with it is
//! the floor any estimator can reach on the same run.
//!
//! Every random process (frequency walk, offset walk, per-cycle amplitudes,
//! initial phases, micro-motion, phase noise, pickoff noise, latch jitter,
//! dropped rows, lost frames, bit flips) has its own PCG64 stream derived
//! from the seed, so the same seed gives the same run bit for bit, and
//! switching one fault on leaves the others unchanged.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod axis;
mod config;
mod motion;
mod rng;
mod scenario;
mod sim;

pub use config::{
    AmplitudeLaw, AxisPhysics, BitFlip, BuildShape, CounterFaults, FlipCounter, MicroMotion,
    MotionProfile, SagShape, SimConfig, StreamFaults, Turns, Vibration, EARTH_RATE_DEG_H,
    MAX_DITHER_FREQ_RATE_HZ_PER_S,
};
pub use scenario::{nominal_config_toml, Scenario};
pub use sim::{Simulator, Truth};

/// Errors of the simulator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration value is out of range.
    #[error("invalid simulator parameter `{key}` = {value}: {reason}")]
    InvalidParameter {
        /// Path of the key, e.g. `axes[1].vf_gain`.
        key: String,
        /// The offending value.
        value: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// [`Scenario::from_name`] got an unknown name.
    #[error("unknown scenario `{name}` (known: {known})")]
    UnknownScenario {
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
}
