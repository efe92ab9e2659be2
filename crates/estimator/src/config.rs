//! Validated estimator configuration.

use thiserror::Error;

/// How old samples leave the least-squares fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowKind {
    /// Rectangular sliding window of `n` rows: exactly the paper's batch
    /// estimate (eq. 11) over the last `n` samples.
    Rectangular,
    /// Exponential forgetting `M <- lambda M + h h^T` with
    /// `lambda = 1 - 1/n` (the same effective memory as the window) for the
    /// gain, phase and frequency estimates. The V/F bias integrated into the
    /// dither angle does not come from the window at all (the level filter,
    /// `docs/estimator.md`); the warm-up is replayed through a rectangular
    /// window either way.
    Exponential,
}

/// Estimator settings for one axis, validated by [`EstimatorConfig::new`].
///
/// Units: `rate_hz` and `dither_hz` in Hz, `*_s` in seconds, pulse weights in
/// arcsec (ICD §2).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSettings {
    /// INS sample rate, Hz.
    pub rate_hz: f64,
    /// Nominal dither frequency of this gyro, Hz.
    pub dither_hz: f64,
    /// RLG pulse weight, arcsec (trusted).
    pub rlg_pulse_arcsec: f64,
    /// Nominal V/F pulse weight, arcsec (gain estimated online).
    pub vf_pulse_arcsec: f64,
    /// Window kind of the fit.
    pub window: WindowKind,
    /// Window length (or effective memory for [`WindowKind::Exponential`]), s.
    pub window_s: f64,
    /// Ramp column `tau` in the regressor `[cos, sin, 1, tau]`: removes the
    /// causal lag of a drifting bias. Off gives the paper's three columns.
    pub ramp: bool,
    /// Time constant of the gain/phase average `G = E[c_rlg c_vf*]/E[|c_vf|^2]`, s.
    pub gain_tau_s: f64,
    /// Track the dither frequency (off: fixed nominal frequency, as the paper).
    pub track_frequency: bool,
    /// Time constant of the frequency-locked loop, s.
    pub freq_tau_s: f64,
    /// Largest tracked offset from the nominal dither frequency, Hz.
    pub max_freq_offset_hz: f64,
    /// Estimate and compensate the V/F phase mismatch.
    pub phase_compensation: bool,
    /// Minimum time after start before the estimate may be declared converged, s.
    pub converge_s: f64,
    /// Largest accepted deviation of K from its nominal value, relative (0.25 = +-25 %).
    pub max_gain_error: f64,
    /// Fraction of the healthy dither amplitude below which the axis is
    /// degraded: the RLG's amplitude below this fraction of its highest
    /// 1 s average since convergence, or of the amplitude the configured
    /// peak rate gives (`dither_peak_rate_dps`), is `dither-lost` (lock-in
    /// ahead); the V/F carrying less than this fraction of the dither the
    /// RLG shows is `vf-lost`.
    pub min_dither_fraction: f64,
    /// Nominal peak dither rate of the gyro, deg/s (ICD §1: around 100).
    /// `min_dither_fraction` of it is an absolute floor of the RLG dither
    /// amplitude that no reference moves; 0 switches the floor off.
    pub dither_peak_rate_dps: f64,
}

impl EstimatorSettings {
    /// Defaults for everything but the ICD's mandatory keys.
    pub fn with_defaults(
        rate_hz: f64,
        dither_hz: f64,
        rlg_pulse_arcsec: f64,
        vf_pulse_arcsec: f64,
    ) -> Self {
        Self {
            rate_hz,
            dither_hz,
            rlg_pulse_arcsec,
            vf_pulse_arcsec,
            window: WindowKind::Rectangular,
            window_s: 0.25,
            ramp: true,
            gain_tau_s: 2.0,
            track_frequency: true,
            freq_tau_s: 0.5,
            max_freq_offset_hz: 5.0,
            phase_compensation: true,
            converge_s: 3.0,
            max_gain_error: 0.25,
            min_dither_fraction: 0.3,
            dither_peak_rate_dps: 100.0,
        }
    }
}

/// A rejected setting: names the setting (by its config key) and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {reason}")]
pub struct SettingError {
    /// Config key of the offending setting, e.g. `dither_hz`.
    pub key: &'static str,
    /// Why it is rejected.
    pub reason: String,
}

fn err(key: &'static str, reason: impl Into<String>) -> SettingError {
    SettingError {
        key,
        reason: reason.into(),
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be a finite number > 0, got {v}")))
    }
}

/// Validated configuration with derived per-sample quantities.
///
/// Invariants (checked in [`EstimatorConfig::new`]): all values finite;
/// `0 < dither_hz < rate_hz / 2`; the window holds at least two dither cycles
/// and at least two cycles of `rate_hz/2 - dither_hz` (so that the cos and sin
/// columns stay separable near Nyquist), also at the tracking limits.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// The settings as given.
    pub settings: EstimatorSettings,
    /// Rows in the window (`round(window_s * rate_hz)`).
    pub n_window: usize,
    /// Sample period, s.
    pub dt_s: f64,
    /// Nominal dither phase advance per sample, rad (`2 pi dither_hz / rate_hz`).
    pub omega0: f64,
    /// Nominal gain, RLG counts per V/F count (`vf_pulse_arcsec / rlg_pulse_arcsec`).
    pub k_nominal: f64,
    /// RLG pulse weight, rad.
    pub rlg_pulse_rad: f64,
}

/// Arcseconds to radians.
pub const ARCSEC_RAD: f64 = std::f64::consts::PI / (180.0 * 3600.0);

impl EstimatorConfig {
    /// Periods after a latched span longer than
    /// [`crate::SPAN_VALID_MAX`] during which the axis is not valid: the
    /// reconstruction depends on the last window's rows (two windows: the
    /// span's model rows leave the window, then the window's phasor and
    /// gain estimated with them) and on the level filter settling after
    /// them, `2 n + 4 tau_s rate` (`tau_s` = 0.1 s; 1800 periods, 0.9 s, at
    /// the defaults). The 28-pulse transient of a 6 s span then heals to
    /// within 0.1 pulse of the run without it
    /// (`tests/integration/longspan.rs`; it does with `tau_s` = 0.05 s, not
    /// with 0).
    pub fn span_heal_periods(&self) -> usize {
        let settle = 4.0 * crate::estimator::SETTLE_S * self.settings.rate_hz;
        2 * self.n_window + settle.ceil() as usize
    }

    /// Validates `s` and derives the per-sample constants.
    pub fn new(s: EstimatorSettings) -> Result<Self, SettingError> {
        positive("rate_hz", s.rate_hz)?;
        positive("dither_hz", s.dither_hz)?;
        positive("rlg_pulse_arcsec", s.rlg_pulse_arcsec)?;
        positive("vf_pulse_arcsec", s.vf_pulse_arcsec)?;
        positive("window_s", s.window_s)?;
        positive("gain_tau_s", s.gain_tau_s)?;
        positive("freq_tau_s", s.freq_tau_s)?;
        if !(s.max_freq_offset_hz.is_finite() && s.max_freq_offset_hz >= 0.0) {
            return Err(err("max_freq_offset_hz", "must be a finite number >= 0"));
        }
        if !(s.converge_s.is_finite() && s.converge_s >= 0.0) {
            return Err(err("converge_s", "must be a finite number >= 0"));
        }
        if !(0.0..1.0).contains(&s.max_gain_error) || s.max_gain_error == 0.0 {
            return Err(err("max_gain_error", "must lie in (0, 1)"));
        }
        if !(0.0..1.0).contains(&s.min_dither_fraction) {
            return Err(err("min_dither_fraction", "must lie in [0, 1)"));
        }
        if !(s.dither_peak_rate_dps.is_finite() && s.dither_peak_rate_dps >= 0.0) {
            return Err(err("dither_peak_rate_dps", "must be a finite number >= 0"));
        }
        let nyquist = s.rate_hz / 2.0;
        if !(s.dither_hz > 0.0 && s.dither_hz < nyquist) {
            return Err(err(
                "dither_hz",
                format!(
                    "{} Hz must lie strictly between 0 and rate_hz/2 = {} Hz",
                    s.dither_hz, nyquist
                ),
            ));
        }
        let lo = s.dither_hz - s.max_freq_offset_hz;
        let hi = s.dither_hz + s.max_freq_offset_hz;
        if lo * s.window_s < 2.0 {
            return Err(err(
                "window_s",
                format!(
                    "{} s holds {:.2} dither cycles at {} Hz; the fit needs at least 2 \
                     (use window_s >= {:.4})",
                    s.window_s,
                    lo * s.window_s,
                    lo,
                    2.0 / lo.max(f64::MIN_POSITIVE)
                ),
            ));
        }
        if (nyquist - hi) * s.window_s < 2.0 {
            return Err(err(
                "dither_hz",
                format!(
                    "{} Hz (+-{} Hz tracked) is too close to rate_hz/2 = {} Hz for a {} s window: \
                     cos and sin columns are not separable",
                    s.dither_hz, s.max_freq_offset_hz, nyquist, s.window_s
                ),
            ));
        }
        let n_window = (s.window_s * s.rate_hz).round() as usize;
        if n_window < 8 {
            return Err(err(
                "window_s",
                format!("{} s is only {n_window} samples (need >= 8)", s.window_s),
            ));
        }
        Ok(Self {
            n_window,
            dt_s: 1.0 / s.rate_hz,
            omega0: 2.0 * std::f64::consts::PI * s.dither_hz / s.rate_hz,
            k_nominal: s.vf_pulse_arcsec / s.rlg_pulse_arcsec,
            rlg_pulse_rad: s.rlg_pulse_arcsec * ARCSEC_RAD,
            settings: s,
        })
    }
}
