//! The estimator's public inputs and outputs: one axis' sample, the
//! per-sample result, the state and its reasons, the warm-start parameters
//! (units and sign conventions: the crate docs). The state and reason
//! types, with their wire codes, are `rlg-types`' (re-exported here).

use rlg_types::{Axis, RawSample, SampleFlags};
pub use rlg_types::{Reason, State};

/// One axis' raw sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisInput {
    /// Sample index at the end of the interval (unwrapped).
    pub seq: u64,
    /// Periods covered by the increments (>= 1).
    pub span: u32,
    /// Periods before this sample whose pulses are lost (CSV gap).
    pub missing: u32,
    /// RLG pulse increment.
    pub rlg: i32,
    /// V/F pulse increment.
    pub vf: i32,
    /// The RLG count cannot be trusted (an increment beyond the physical
    /// maximum: a corrupted or reset counter; `RawSample::untrusted`): the
    /// model's prediction of its periods stands in for it.
    pub rlg_implausible: bool,
    /// The V/F count cannot be trusted: the model's prediction stands in
    /// for it in the fit and in the dither angle.
    pub vf_implausible: bool,
}

impl AxisInput {
    /// Axis `axis` of a raw sample (ICD §3).
    #[inline]
    pub fn from_sample(s: &RawSample, axis: Axis) -> Self {
        let (rlg_implausible, vf_implausible) = s.untrusted(axis);
        Self {
            seq: s.seq,
            span: s.span,
            missing: s.missing,
            rlg: s.rlg[axis.index()],
            vf: s.vf[axis.index()],
            rlg_implausible,
            vf_implausible,
        }
    }
}

/// Parameters to warm-start from (a restarted worker).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    /// Gain, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag at the dither frequency, rad.
    pub phase_rad: f64,
}

/// Per-sample result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisOutput {
    /// Stripped angle increment, rad.
    pub dtheta_rad: f64,
    /// Stripped increment, RLG counts.
    pub dtheta_counts: f64,
    /// Converged and healthy.
    pub valid: bool,
    /// First sample after a (re)start.
    pub restarted: bool,
    /// State.
    pub state: State,
    /// Reason for the state.
    pub reason: Reason,
    /// Gain `K`, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias at the newest period, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// Estimated V/F phase lag, rad.
    pub phase_rad: f64,
    /// RMS residual of the V/F fit, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude (per-sample increment), counts.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude (per-sample increment), counts.
    pub amp_rlg_counts: f64,
}

impl AxisOutput {
    /// Whether this output is valid as published (`rlg/axis/*`, `rlgd
    /// strip`): the estimator says so and the sample's counters were
    /// unambiguous (`flags` without `COUNTER_AMBIGUITY`: pulses modulo 2^16
    /// cannot be within any stated error). The one place this rule is written.
    #[inline]
    pub fn valid_for(&self, flags: SampleFlags) -> bool {
        self.valid && !flags.contains(SampleFlags::COUNTER_AMBIGUITY)
    }
}
