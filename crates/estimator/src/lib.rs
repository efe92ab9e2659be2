//! Dither stripping for mechanically dithered ring laser gyros.
//!
//! One [`AxisEstimator`] per gyro axis takes the raw counter increments of
//! each sample ([`AxisInput`]) and returns the stripped angle increment
//! ([`AxisOutput`]): the RLG's count with the mechanical dither removed,
//! using the V/F (pickoff) counter as the dither's measurement. Fusion's
//! stand-in for a dead worker is [`FrozenStrip`].
//!
//! # Units and sign conventions
//!
//! Stated once here; the modules use them throughout.
//!
//! * **Counts.** Angles inside the estimator are in counter pulses: RLG
//!   counts (`rlg`, `R_k`, `dtheta_counts`) and V/F counts (`vf`,
//!   `Theta_k`, the bias). One RLG count is `rlg_pulse_arcsec`
//!   ([`EstimatorConfig::rlg_pulse_rad`] rad); the stripped output in rad is
//!   `dtheta_rad = dtheta_counts * rlg_pulse_rad`. Rates are per sample
//!   period (`bias_counts`: V/F counts per period; a rate in rad/s is an
//!   increment times `rate_hz`). The configuration ([`EstimatorSettings`])
//!   is in Hz, s, arcsec and deg/s.
//! * **Input.** [`AxisInput`] holds one sample of one axis: `seq` the
//!   (unwrapped) sample index at the end of its interval, `span >= 1` the
//!   periods its increments cover (latched counters after lost frames),
//!   `missing` the periods before it whose pulses are lost (a CSV gap),
//!   `rlg`, `vf` the two counters' increments over the span, signed, and
//!   `rlg_implausible` / `vf_implausible` when a count is not data
//!   (the model's prediction stands in for it).
//! * **Phase.** The model phase `p_k` is that of the period ending at `k`,
//!   advancing `Omega = 2 pi f / rate_hz` rad per period (`f` the tracked
//!   dither frequency, [`osc::Osc`]). Each channel's increment over one
//!   period is modelled as
//!   `z_k = x1 cos p_k + x2 sin p_k + x3 (+ x4 tau_k)` ([`lse`]): `x3` is the
//!   bias (counts per period), `x4` its ramp over the window, and the
//!   dither is `Re(c e^{j p_k})` with the complex amplitude `c = x1 - j x2`
//!   ([`fit::Fitted::phasor`]).
//! * **Gain and phase.** `G = E[c_rlg c_vf*] / E[|c_vf|^2]` is the complex
//!   V/F-to-RLG gain at the dither frequency; `K = |G|` (`k_gain`, RLG
//!   counts per V/F count, positive by construction, nominally
//!   `vf_pulse_arcsec / rlg_pulse_arcsec`) and `phi = arg G` (`phase_rad`)
//!   is the V/F's phase **lag**: a V/F dither `A cos(p - phi)` against an
//!   RLG dither `K A cos p` gives `G = K e^{j phi}`, `phi > 0`. Both counters
//!   are expected to count the dither in the same sense.
//! * **Output.** `dtheta_k = rlg_k - (R_k - R_{k-1})` with `R_k` the
//!   reconstructed dither angle in RLG counts (`estimator` module docs):
//!   it has the RLG counter's sign (the case rotation as the RLG counts it),
//!   and `sum dtheta = sum rlg - R_k` exactly since the last (re)start
//!   ([`AxisEstimator::reconstruction_counts`]): no pulse is lost.
//!   Amplitudes (`amp_*_counts`) are those of the per-sample increments.
//!   An output is to be used only while `valid`; `state` and `reason` say
//!   why not.
//!
//! # Example
//!
//! A simulated axis at 2 kHz: a 400 Hz dither of 100 deg/s peak rate, the
//! V/F lagging it by 1 deg with a bias of 0.2 deg/s, the case turning at
//! 10 deg/s.
//!
//! ```
//! use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings};
//!
//! let (rate_hz, dither_hz) = (2000.0, 400.0);
//! let (rlg_pulse, vf_pulse) = (1.5, 1.2); // arcsec
//! let settings = EstimatorSettings::with_defaults(rate_hz, dither_hz, rlg_pulse, vf_pulse);
//! let mut est = AxisEstimator::new(EstimatorConfig::new(settings)?);
//!
//! // dither angle amplitude, arcsec
//! let amp = 100.0 * 3600.0 / (std::f64::consts::TAU * dither_hz);
//! let (mut rlg_prev, mut vf_prev) = (0i64, 0i64);
//! let mut angle_rad = 0.0;
//! let mut last = None;
//! for k in 1..=(10.0 * rate_hz) as u64 {
//!     let t = k as f64 / rate_hz;
//!     let p = std::f64::consts::TAU * dither_hz * t;
//!     // cumulative counts: the RLG sees dither and case, the V/F the dither
//!     let rlg = ((amp * p.sin() + 10.0 * 3600.0 * t) / rlg_pulse).floor() as i64;
//!     let vf = ((amp * (p - 1f64.to_radians()).sin() + 0.2 * 3600.0 * t) / vf_pulse).floor()
//!         as i64;
//!     let out = est.update(AxisInput {
//!         seq: k,
//!         span: 1,
//!         rlg: (rlg - rlg_prev) as i32,
//!         vf: (vf - vf_prev) as i32,
//!         ..AxisInput::default()
//!     });
//!     (rlg_prev, vf_prev) = (rlg, vf);
//!     angle_rad += out.dtheta_rad;
//!     last = Some(out);
//! }
//! let out = last.expect("samples were fed");
//! assert!(out.valid, "{:?}", out.reason);
//! assert!((out.k_gain / 0.8 - 1.0).abs() < 1e-3, "K {}", out.k_gain);
//! assert!((out.phase_rad.to_degrees() - 1.0).abs() < 0.1, "phase {}", out.phase_rad);
//! assert!((out.freq_hz - dither_hz).abs() < 0.01, "f {}", out.freq_hz);
//! // the integrated stripped angle is the case's 100 deg, within a few pulses
//! let err_pulses = (angle_rad.to_degrees() - 100.0) * 3600.0 / rlg_pulse;
//! assert!(err_pulses.abs() < 3.0, "{err_pulses} pulses");
//! # Ok::<(), rlg_estimator::SettingError>(())
//! ```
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
