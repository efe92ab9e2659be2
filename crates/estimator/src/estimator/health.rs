//! The axis' health: the dither floor and reference, the state machine and
//! the reasons it gives.

use super::freq::FreqLoop;
use crate::config::EstimatorConfig;
use crate::estimator::{Reason, State};

/// A window whose amplitude ratio `|c_rlg| / |c_vf|` differs from `K` by
/// more than this (relative) leaves the axis not valid (reason settling):
/// `K` error `e` leaves `e` times the dither angle (~100 counts) in the
/// output, so 3 % is ~3 pulses of residual dither.
const GAIN_AGREEMENT: f64 = 0.03;

/// A dither or V/F declared lost below `min_dither_fraction` counts as
/// back only above this multiple of it.
const RECOVER: f64 = 5.0 / 3.0;

/// State, reason and the references they are judged against.
///
/// `Warming -> Converged` (the warm-up's convergence, decided by the
/// estimator); `Converged -> Degraded` on the first unhealthy window;
/// `Degraded -> Converged` after a window of healthy ones. Invariant: the
/// RLG reference `rlg_ref` never decreases while the axis lives (a
/// ring-down or a sagging drive is seen against the level it fell from).
#[derive(Debug, Clone)]
pub(crate) struct Health {
    pub state: State,
    pub reason: Reason,
    /// 1 s averages of the window amplitudes (V/F, RLG) while converged
    /// and healthy, counts.
    amp_avg: (f64, f64),
    /// The healthy RLG dither amplitude: the highest 1 s average since
    /// convergence. It never follows the amplitude down, so a ring-down or
    /// a drive sagging over minutes is seen against the level it fell
    /// from, counts.
    pub rlg_ref: f64,
    /// Absolute floor of the RLG dither amplitude, `min_dither_fraction`
    /// of the configured peak rate's (`dither_peak_rate_dps`), counts: no
    /// reference moves it.
    pub rlg_floor: f64,
    /// The dither-lost floors of [`Self::check`], `rlg_floor fd /
    /// min_dither_fraction` for `fd` the threshold and its recovery
    /// (`RECOVER` times it): constants of the configuration, taken once.
    floors: (f64, f64),
    /// The range `K` must stay in, `(1 -+ max_gain_error) k_nominal`.
    k_range: (f64, f64),
    /// Consecutive healthy periods while degraded.
    healthy_run: usize,
    /// Samples still to output not valid (reason settling): the
    /// convergence sample, which carries the warm-up's correction.
    pub settle_hold: usize,
    /// Samples still to output not valid (reason gap) after a hole in the
    /// window or a long latched span.
    pub gap_hold: usize,
}

/// What the health check sees of the estimator.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Seen<'a> {
    /// The window solved.
    pub solved: bool,
    /// The window's amplitudes `(|c_vf|, |c_rlg|)`, counts.
    pub amp: (f64, f64),
    /// `K`.
    pub k: f64,
    /// The frequency loop (its limits) and the frequency, rad per period.
    pub freq: (&'a FreqLoop, f64),
}

impl Health {
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let s = &cfg.settings;
        // increments of A sin(p): amplitude 2 sin(Omega/2) A, with
        // A = peak rate / (2 pi f) the angle amplitude
        let a_rad = s.dither_peak_rate_dps.to_radians() / (std::f64::consts::TAU * s.dither_hz);
        let rlg_floor =
            s.min_dither_fraction * 2.0 * (0.5 * cfg.omega0).sin() * a_rad / cfg.rlg_pulse_rad;
        let f = s.min_dither_fraction;
        let floor = |fd: f64| rlg_floor * fd / f.max(f64::MIN_POSITIVE);
        let kn = cfg.k_nominal;
        Self {
            state: State::Warming,
            reason: Reason::WindowFilling,
            amp_avg: (0.0, 0.0),
            rlg_ref: 0.0,
            rlg_floor,
            floors: (floor(f), floor(RECOVER * f)),
            k_range: ((1.0 - s.max_gain_error) * kn, (1.0 + s.max_gain_error) * kn),
            healthy_run: 0,
            settle_hold: 0,
            gap_hold: 0,
        }
    }

    /// A restart (the gap hold runs on).
    pub fn reset(&mut self) {
        self.state = State::Warming;
        self.reason = Reason::WindowFilling;
        self.amp_avg = (0.0, 0.0);
        self.rlg_ref = 0.0;
        self.settle_hold = 0;
        self.healthy_run = 0;
    }

    /// Declares convergence; the next output is not valid (it carries the
    /// warm-up's correction of the angle).
    pub fn converged(&mut self) {
        self.state = State::Converged;
        self.reason = Reason::Ok;
        self.settle_hold = 1;
    }

    /// Gain, phase and frequency are frozen while the data cannot be trusted
    /// (dither or V/F lost, window singular); other degradations keep
    /// estimating so that they can recover.
    #[inline]
    pub fn frozen(&self) -> bool {
        self.state == State::Degraded
            && matches!(
                self.reason,
                Reason::DitherLost | Reason::VfLost | Reason::IllConditioned
            )
    }

    /// The RLG dither is there: its amplitude at or above the floor.
    #[inline]
    pub fn dither(&self, amp_rlg: f64) -> bool {
        amp_rlg >= self.rlg_floor
    }

    /// The axis' health (for a converged or degraded axis), in order:
    /// the window not solvable; the RLG dither amplitude below
    /// `min_dither_fraction` of its healthy level (`rlg_ref`) or
    /// below the absolute floor from the configured peak rate (dither
    /// lost: lock-in ahead, whatever the V/F says); the V/F carrying less
    /// than `min_dither_fraction` of the dither the RLG shows (`K |c_vf| <
    /// f |c_rlg|`: V/F lost); `K` out of range; the frequency at its limit;
    /// `K` not describing the window (`| |c_rlg| / (K |c_vf|) - 1 | >
    /// GAIN_AGREEMENT`: the gain average still settling after a change).
    #[inline]
    fn check(&self, x: Seen<'_>, cfg: &EstimatorConfig) -> Reason {
        let s = &cfg.settings;
        if !x.solved {
            return Reason::IllConditioned;
        }
        let (av, ar) = x.amp;
        // hysteresis: a lost dither or V/F is back at RECOVER times the
        // threshold, not at the threshold it hovers around while dying
        let lost = |r: Reason| self.state == State::Degraded && self.reason == r;
        let f = s.min_dither_fraction;
        let (fd, floor) = if lost(Reason::DitherLost) {
            (RECOVER * f, self.floors.1)
        } else {
            (f, self.floors.0)
        };
        if ar < fd * self.rlg_ref || ar < floor {
            return Reason::DitherLost;
        }
        let fv = if lost(Reason::VfLost) { RECOVER * f } else { f };
        if av * x.k < fv * ar {
            return Reason::VfLost;
        }
        if !(self.k_range.0..=self.k_range.1).contains(&x.k) {
            return Reason::GainOutOfRange;
        }
        if x.freq.0.at_limit(x.freq.1) {
            return Reason::FrequencyAtLimit;
        }
        // |ar / (av K) - 1| > GAIN_AGREEMENT, without a division
        if (ar - av * x.k).abs() > GAIN_AGREEMENT * av * x.k {
            return Reason::Settling;
        }
        Reason::Ok
    }

    /// One step of a converged or degraded axis over `periods` (the
    /// periods the step counts as evidence, `super::evidence`: the check
    /// runs on the live fit's solves); true when it recovered (degraded to
    /// converged).
    #[inline]
    pub fn step(&mut self, x: Seen<'_>, cfg: &EstimatorConfig, periods: u64) -> bool {
        let s = &cfg.settings;
        let n = cfg.n_window;
        match self.state {
            State::Warming => false,
            State::Converged => {
                // the healthy level: 1 s averages, seeded at the first
                // converged sample; the RLG's highest average is the
                // reference (never lowered while the axis lives)
                let a = (periods as f64 / s.rate_hz).min(1.0);
                if self.amp_avg.1 == 0.0 {
                    self.amp_avg = x.amp;
                } else {
                    self.amp_avg.0 += a * (x.amp.0 - self.amp_avg.0);
                    self.amp_avg.1 += a * (x.amp.1 - self.amp_avg.1);
                }
                self.rlg_ref = self.rlg_ref.max(self.amp_avg.1);
                let h = self.check(x, cfg);
                if h != Reason::Ok {
                    self.state = State::Degraded;
                    self.reason = h;
                    self.healthy_run = 0;
                }
                false
            }
            State::Degraded => {
                let h = self.check(x, cfg);
                if h == Reason::Ok {
                    self.healthy_run += periods as usize;
                    if self.healthy_run >= n {
                        self.state = State::Converged;
                        self.reason = Reason::Ok;
                        return true;
                    }
                } else {
                    self.healthy_run = 0;
                    self.reason = h;
                }
                false
            }
        }
    }

    /// Counts the output's holds down: `(valid, reason)` of the output.
    #[inline]
    pub fn output(&mut self) -> (bool, Reason) {
        let gap = self.gap_hold > 0;
        self.gap_hold = self.gap_hold.saturating_sub(1);
        let settle = self.settle_hold > 0;
        self.settle_hold = self.settle_hold.saturating_sub(1);
        let valid = self.state == State::Converged && !gap && !settle;
        let reason = match self.state {
            State::Converged if settle => Reason::Settling,
            State::Converged if gap => Reason::Gap,
            _ => self.reason,
        };
        (valid, reason)
    }
}
