//! The estimator's public inputs and outputs: one axis' sample, the
//! per-sample result, the state and its reasons, the warm-start parameters
//! (units and sign conventions: the crate docs).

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
    /// Axis `axis` (0, 1, 2) of a raw sample (ICD §3).
    #[inline]
    pub fn from_sample(s: &rlg_wire::RawSample, axis: usize) -> Self {
        Self {
            seq: s.seq,
            span: s.span,
            missing: s.missing,
            rlg: s.rlg[axis],
            vf: s.vf[axis],
            rlg_implausible: s.untrusted(axis).0,
            vf_implausible: s.untrusted(axis).1,
        }
    }
}

/// Estimator state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not yet converged since (re)start.
    Warming,
    /// Converged and healthy: output valid.
    Converged,
    /// Was converged, now unhealthy; stripping continues with frozen gain,
    /// phase and frequency.
    Degraded,
}

/// Why the state is what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// Healthy.
    Ok,
    /// Fewer rows than the window.
    WindowFilling,
    /// Frequency loop and gain average settling.
    Settling,
    /// Both channels lost their dither (dither stopped: lock-in risk).
    DitherLost,
    /// V/F channel lost its dither while the RLG still has it (V/F failed).
    VfLost,
    /// `K` out of the accepted range around nominal.
    GainOutOfRange,
    /// Dither frequency at the tracking limit.
    FrequencyAtLimit,
    /// Window not solvable (singular normal matrix).
    IllConditioned,
    /// Samples were missing (CSV gap) less than a window ago: the window has
    /// a hole, its bias filter is not time-invariant and the integrated
    /// angle may pick up some of the dither's leakage (see docs/estimator.md);
    /// or a latched sample covered more than [`SPAN_VALID_MAX`](crate::SPAN_VALID_MAX) periods
    /// less than two windows ago: the window holds model rows for them and
    /// the integrated angle carries a transient of a few pulses until they
    /// have left it (no pulse is lost).
    Gap,
}

impl Reason {
    /// Every reason, in the order of their wire [`code`](Reason::code)s.
    pub const ALL: [Reason; 9] = [
        Reason::Ok,
        Reason::WindowFilling,
        Reason::Settling,
        Reason::DitherLost,
        Reason::VfLost,
        Reason::GainOutOfRange,
        Reason::FrequencyAtLimit,
        Reason::IllConditioned,
        Reason::Gap,
    ];

    /// The reason of a wire code (`None` for a code this version does not know).
    pub fn from_code(code: u8) -> Option<Reason> {
        Reason::ALL.get(usize::from(code)).copied()
    }

    /// Stable code of the reason on the wire (`rlg/axis/*`, `rlg/health`):
    /// 0 ok, 1 window-filling, 2 settling, 3 dither-lost, 4 vf-lost,
    /// 5 gain-out-of-range, 6 frequency-at-limit, 7 ill-conditioned, 8 gap.
    pub fn code(&self) -> u8 {
        match self {
            Reason::Ok => 0,
            Reason::WindowFilling => 1,
            Reason::Settling => 2,
            Reason::DitherLost => 3,
            Reason::VfLost => 4,
            Reason::GainOutOfRange => 5,
            Reason::FrequencyAtLimit => 6,
            Reason::IllConditioned => 7,
            Reason::Gap => 8,
        }
    }

    /// Short lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Reason::Ok => "ok",
            Reason::WindowFilling => "window-filling",
            Reason::Settling => "settling",
            Reason::DitherLost => "dither-lost",
            Reason::VfLost => "vf-lost",
            Reason::GainOutOfRange => "gain-out-of-range",
            Reason::FrequencyAtLimit => "frequency-at-limit",
            Reason::IllConditioned => "ill-conditioned",
            Reason::Gap => "gap",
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
