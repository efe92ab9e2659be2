//! An axis estimator's state and the reason for it, with their wire codes
//! (`rlg/axis/*`, `rlg/health`, the stripped CSV's `state_*` column).

/// Estimator state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum State {
    /// Not yet converged since (re)start.
    Warming,
    /// Converged and healthy: output valid.
    Converged,
    /// Was converged, now unhealthy; stripping continues with frozen gain,
    /// phase and frequency.
    Degraded,
}

impl State {
    /// Every state, in the order of their wire [`code`](State::code)s.
    pub const ALL: [State; 3] = [State::Warming, State::Converged, State::Degraded];

    /// Stable code of the state on the wire: 0 warming, 1 converged,
    /// 2 degraded.
    #[inline]
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The state of a wire code (`None` for a code this version does not know).
    pub fn from_code(code: u8) -> Option<State> {
        State::ALL.get(usize::from(code)).copied()
    }

    /// Short lower-case name.
    pub const fn as_str(self) -> &'static str {
        match self {
            State::Warming => "warming",
            State::Converged => "converged",
            State::Degraded => "degraded",
        }
    }
}

/// Why the state is what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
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
    /// angle may pick up some of the dither's leakage; or a latched sample
    /// covered more periods than the estimator keeps valid across
    /// (`rlg_estimator::SPAN_VALID_MAX`) less than
    /// `rlg_estimator::EstimatorConfig::span_heal_periods` ago (two windows
    /// and 0.4 s, 0.9 s at the defaults): the window and the level filter
    /// hold what the model rows for them left and the
    /// integrated angle carries a transient of a few pulses until they have
    /// left both (no pulse is lost).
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
    #[inline]
    pub const fn code(&self) -> u8 {
        *self as u8
    }

    /// Short lower-case name (the same as its serde name).
    pub const fn as_str(&self) -> &'static str {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_codes_are_the_declaration_order_and_round_trip() {
        for (i, s) in State::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(s.code()), i);
            assert_eq!(State::from_code(s.code()), Some(s));
        }
        for (i, r) in Reason::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(r.code()), i);
            assert_eq!(Reason::from_code(r.code()), Some(r));
        }
        assert_eq!(State::from_code(3), None);
        assert_eq!(Reason::from_code(9), None);
        assert_eq!(Reason::Gap.code(), 8);
    }
}
