//! Simulator configuration: per-axis gyro physics, case motion, stream faults.
//!
//! Every struct is `#[serde(default, deny_unknown_fields)]`: a TOML/JSON file
//! needs to name only the keys that differ from the documented defaults, and a
//! misspelt key is an error.

use serde::{Deserialize, Serialize};

use crate::SimError;

/// Upper bound on the true dither frequency's rate of change, Hz/s (linear
/// drift plus random walk together).
pub const MAX_DITHER_FREQ_RATE_HZ_PER_S: f64 = 0.05;

/// Magnitude of the earth rotation rate, deg/h.
pub const EARTH_RATE_DEG_H: f64 = 15.041;

/// Physics of one gyro axis: dither spring, RLG counter, V/F pickoff chain and
/// optional faults.
///
/// Dither (block-vs-case angle, rad):
///
/// ```text
/// theta_d(t) = E(t) * A(t) * sin(phi(t)),   phi(t) = 2*pi * integral_0^t f(s) ds + phi0 + psi(t)
/// f(t)       = nominal_dither_hz + freq_offset_hz + freq_drift_hz * t / T + r(t)
/// A          = dither_peak_rate / (2*pi*f(0))          (mean angle amplitude)
/// A_m        = A * (1 + amp_jitter * u_m),  u_m ~ U[-1, 1]
/// x_i(t)     = theta_d,i(t) + sum_j c_ij theta_d,j(t)  (block vs case, with cross-axis coupling)
/// ```
///
/// `T` is the drift horizon ([`SimConfig::drift_horizon_s`], by default the
/// run duration), `r(t)` a bounded, piecewise-linear random walk
/// (knots every second, step `freq_rw_hz_per_sqrt_s * sqrt(1 s)`, reflected at
/// `+-freq_rw_bound_hz`) and `|df/dt| <= 0.05 Hz/s` always
/// ([`MAX_DITHER_FREQ_RATE_HZ_PER_S`]). A new amplitude `A_m` is drawn for each
/// dither cycle `m = floor(phi / 2pi)` (or each half cycle), and `A(t)`
/// follows [`AmplitudeLaw`]; the zero crossings of `sin(phi)` are where
/// it steps, so the angle is continuous. `psi(t)` is the cycle-phase noise
/// (`phase_noise_deg_per_sqrt_s`), `E(t)` the envelope of a cold start, a
/// sag and a ring-down ([`AxisPhysics::envelope`]), `c_ij` the
/// `dither_coupling`. All of these are off by default.
///
/// RLG counter (exact latched quantization, `w_rlg = rlg_pulse_arcsec` in
/// rad), latched at `t_r = t_k + j_k` ([`SimConfig::latch_jitter_s`]):
///
/// ```text
/// C_rlg(t_r) = floor((theta_c(t_r) + x(t_r) - x(0)) / w_rlg + c0_rlg)
/// ```
///
/// V/F counter (`w_vf = vf_pulse_arcsec` nominal weight, in rad), latched at
/// `t_v = t_r + vf_latch_skew_s`:
///
/// ```text
/// C_vf(t_v) = floor((u(t_v) - u(skew)) / w_vf + c0_vf)
/// u(t)    = g(t) * NL(x(t - tau)) + O(t) + N(t),   NL(x) = x + vf_cubic * x^3 / A^2
/// g(t)    = vf_gain * (1 + gain_drift * (1 - exp(-t/gain_drift_tau_s)) / (1 - exp(-T/gain_drift_tau_s)))
/// tau     = vf_phase_lag_deg / (360 * f(t))            (pure delay)
/// O(t)    = integral_0^t o(s) ds,
/// o(t)    = offset_final + (offset_initial - offset_final) * exp(-t/offset_warmup_tau_s) + w(t)
/// ```
///
/// with `w(t)` a piecewise-linear random walk (knots every second, step
/// `offset_rw_dps_per_sqrt_s * sqrt(1 s)`) and `N(t)` the pickoff noise
/// (`vf_white_noise_dps_per_sqrt_hz`, `vf_flicker_dps`; its slow flicker
/// part counts as bias). The counters are referenced to their first latch
/// (RLG at t = 0, V/F at `t = skew`), so both read 0 there whatever `c0`
/// in `[0, 1)`; `c0` is the fractional fringe/pulse phase at t = 0 and the
/// default 0.5 makes the counters round to nearest.
///
/// Typical ranges of a real gyro (ICD §1 and beside it) are on each knob.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AxisPhysics {
    /// Nominal dither frequency, Hz (what the user's config says). Default 500.
    pub nominal_dither_hz: f64,
    /// True minus nominal dither frequency at t = 0, Hz. Default 0.
    pub freq_offset_hz: f64,
    /// Linear frequency drift, Hz in total over the run. Default 0.
    pub freq_drift_hz: f64,
    /// Frequency random walk intensity, Hz/sqrt(s). Default 0.002.
    pub freq_rw_hz_per_sqrt_s: f64,
    /// Bound of the frequency random walk, Hz. Default 0.1.
    pub freq_rw_bound_hz: f64,
    /// Mean peak dither rate, deg/s. Default 100.
    pub dither_peak_rate_dps: f64,
    /// Relative cycle-to-cycle amplitude jitter (uniform +-), in [0, 1). Default 0.2.
    pub amp_jitter: f64,
    /// How the amplitude passes from one cycle's draw to the next. `false`
    /// (default): smoothly over the cycle, `A(phi) = A_{m-1} + (A_m - A_{m-1})
    /// (1 - cos(pi frac))/2` with `frac` the fraction of cycle `m` done, so
    /// angle and rate stay continuous (a resonant spring cannot jump its
    /// rate). `true`: abruptly at the upward zero crossing (continuous angle,
    /// rate jumps): a harsher test of phase-mismatch compensation.
    pub amp_step: bool,
    /// Initial dither phase `phi0`, rad; `None` (default) draws it from the seed.
    pub dither_phase0_rad: Option<f64>,
    /// RLG pulse weight, arcsec (trusted). Default 1.5.
    pub rlg_pulse_arcsec: f64,
    /// RLG counter fractional phase at t = 0, in [0, 1). Default 0.5 (round to nearest).
    pub c0_rlg: f64,
    /// Nominal V/F pulse weight, arcsec. Default 1.5.
    pub vf_pulse_arcsec: f64,
    /// True V/F gain factor at t = 0 relative to the nominal weight. Default 1.
    pub vf_gain: f64,
    /// Total relative gain change over the run (e.g. 0.015), warm-up shaped. Default 0.
    pub gain_drift: f64,
    /// Time constant of the gain warm-up shape, s. Default 600.
    pub gain_drift_tau_s: f64,
    /// V/F phase lag, degrees of dither phase (a pure delay). Default 1.
    pub vf_phase_lag_deg: f64,
    /// V/F offset at t = 0, deg/s equivalent. Default 0.1.
    pub offset_initial_dps: f64,
    /// V/F offset after warm-up, deg/s equivalent. Default 0.1.
    pub offset_final_dps: f64,
    /// Offset warm-up time constant, s. Default 300.
    pub offset_warmup_tau_s: f64,
    /// Offset random walk, deg/s/sqrt(s). Default 0.
    pub offset_rw_dps_per_sqrt_s: f64,
    /// V/F counter fractional phase at t = 0, in [0, 1). Default 0.5.
    pub c0_vf: f64,
    /// Fault: the V/F counter stops at this time, s (later increments are 0). Default none.
    pub vf_stop_s: Option<f64>,
    /// Fault: the dither stops at the end of the dither cycle running at the
    /// first sample at or after this time, s; the RLG then locks in. Default none.
    pub dither_stop_s: Option<f64>,
    /// Lock-in threshold, deg/s, used only once the dither has stopped (or,
    /// with a dither envelope, while its peak rate `E(t) A 2 pi f` is below
    /// it): a sample interval whose mean case rate is below it adds no RLG
    /// pulses. Default 0.1. A real RLG locks in below 0.01-0.1 deg/s
    /// (36-360 deg/h); the dither exists to keep it out of that band.
    pub lock_in_dps: f64,

    // ---- real-gyro behaviour (every knob off by default) ----
    /// How the per-step amplitude draws pass into the angle (see
    /// [`AmplitudeLaw`]). Default [`AmplitudeLaw::Smooth`]. `amp_step = true`
    /// is the older spelling of [`AmplitudeLaw::StepPerCycle`].
    pub amp_law: AmplitudeLaw,
    /// Cycle-phase noise: a random walk `psi(t)` added to the dither phase,
    /// deg/sqrt(s): `phi(t) = 2 pi integral f + phi0 + psi(t)`, with
    /// `psi` piecewise linear between knots `Delta` apart (one nominal
    /// dither period, or twice the V/F's look-back `2 max|skew| + max tau`
    /// over the axes if that is longer), `psi_{j+1} = psi_j + sigma sqrt(Delta)
    /// N(0,1)`, `sigma` this value in rad. The angle stays continuous; its
    /// slope is a frequency jitter of rms `sigma / (2 pi sqrt(Delta))` Hz.
    /// `Truth::dither_hz` keeps the noise-free `f(t)`. In [0, 100]. Default 0.
    /// A real dither spring's phase diffuses by a few deg/sqrt(s) (drive
    /// pulses, mechanical noise); the frequency walk `r(t)` is the slow part.
    pub phase_noise_deg_per_sqrt_s: f64,
    /// Cold start: the dither is absent (`E = 0`) until this time, s, then
    /// builds up over `dither_build_s` ([`BuildShape`]). The frequency law
    /// is unchanged (a spring comes up at its own resonance, which is the
    /// true `f(t)`, off the nominal by `freq_offset_hz`). While the peak
    /// dither rate is below `lock_in_dps` the RLG is locked in. Default none.
    pub dither_start_s: Option<f64>,
    /// Build-up time of the cold start, s (> 0). Default 2. A real dither
    /// drive brings the spring to its amplitude in 0.5-5 s (the spring's
    /// `Q / (pi f)` and the amplitude loop).
    pub dither_build_s: f64,
    /// Shape of the cold-start build-up. Default [`BuildShape::RaisedCosine`].
    pub dither_build_shape: BuildShape,
    /// Slow sag of the drive: from this time, s, the amplitude falls to
    /// `sag_fraction` of its value over `sag_duration_s` ([`SagShape`]) and
    /// stays there. Default none. A failing drive (ageing PZT, drive
    /// electronics) sags over minutes to hours before the gyro locks in.
    pub sag_start_s: Option<f64>,
    /// Duration of the sag, s (> 0). Default 600.
    pub sag_duration_s: f64,
    /// Amplitude fraction `F` reached at the end of the sag, in [0, 1]
    /// (`(0, 1]` for [`SagShape::Exponential`]). Default 0.2.
    pub sag_fraction: f64,
    /// Shape of the sag. Default [`SagShape::Linear`].
    pub sag_shape: SagShape,
    /// Ring-down: the drive fails at this time `t0`, s, and the free spring
    /// decays, `E_r(t) = exp(-(t - t0) / ring_down_tau_s)` for `t >= t0`
    /// (1 before), at its own frequency. Default none.
    pub ring_down_s: Option<f64>,
    /// Ring-down time constant, s, in [0.01, 1e6]. Default 1. A real dither
    /// spring (Q of a few hundred to a few thousand at 300-800 Hz) rings
    /// down in 0.05-30 s; 0.2-2 s is typical.
    pub ring_down_tau_s: f64,
    /// White rate noise at the V/F pickoff, density `D` in deg/s/sqrt(Hz)
    /// (equivalently the angle random walk in deg/sqrt(s)): over an
    /// interval `Delta` between V/F latches it adds `D sqrt(Delta) N(0,1)`
    /// deg to the V/F input, so the rms rate over one sample period is
    /// `D / sqrt(Delta)`. It is integrated by the V/F, so it accumulates in
    /// `Theta = sum(vf - b)` as a random walk. In [0, 1]. Default 0. A real
    /// pickoff chain (coil or PZT amplifier, V/F) has 1e-6-1e-5 deg/s/sqrt(Hz)
    /// (tens of nV/sqrt(Hz) on a volt-level signal at 100 deg/s).
    pub vf_white_noise_dps_per_sqrt_hz: f64,
    /// Flicker (1/f) rate noise at the V/F pickoff, as its bias instability
    /// `B` in deg/s (the Allan-deviation floor, `S(f) = B^2 / (2 ln2 f)`,
    /// one-sided). Made of five first-order Gauss-Markov processes with
    /// time constants `tau_i = 0.01, 0.1, 1, 10, 100` s, each of variance
    /// `q = B^2 ln10 / (2 ln2)`, `x_{k} = a_i x_{k-1} + sqrt(q (1 - a_i^2))
    /// N(0,1)`, `a_i = exp(-T_s / tau_i)` (`T_s` the sample period, states
    /// drawn stationary at t = 0), summed and integrated with the trapezoid
    /// rule between V/F latches: a 1/f spectrum between ~0.002 and ~20 Hz
    /// within +-1 dB. The components with `tau_i >= 1` s are slow enough for
    /// a window fit to see as bias, so `Truth::vf_bias_counts` includes
    /// them; the faster ones are noise. In [0, 1]. Default 0. A real V/F
    /// chain's offset flickers at 1e-6-1e-4 deg/s.
    pub vf_flicker_dps: f64,
    /// Odd (third-order) nonlinearity of the V/F chain `c3`:
    /// `u = g (x + c3 x^3 / A^2) + O + N` with `x` the block-vs-case angle
    /// seen by the pickoff and `A` the mean amplitude
    /// ([`AxisPhysics::mean_amplitude_rad`]), so the error is `c3` of the
    /// signal at the mean amplitude. For a sinusoid of amplitude `A_m` the
    /// fundamental's gain is `g (1 + 3/4 c3 A_m^2 / A^2)` and a third
    /// harmonic of `c3 A_m^3 / (4 A^2)` appears. `Truth::k` uses the gain
    /// at the mean square amplitude, `E[A_m^2] = E(t)^2 A^2 (1 +
    /// amp_jitter^2 / 3)` (a per-cycle gain, multiplied into the V/F
    /// increments, would drift: the dither and the gain's changes are
    /// correlated within a cycle). In [-0.1, 0.1]. Default 0. A real
    /// pickoff + V/F chain is linear to 0.01-1 %.
    pub vf_cubic: f64,
    /// RLG-V/F latch skew of this axis, s: the V/F counter is latched at
    /// `t_k + j_k + vf_latch_skew_s`, the RLG counter at `t_k + j_k`.
    /// A later V/F latch sees the dither later: the V/F's phase lag
    /// against the RLG becomes `2 pi f (tau - vf_latch_skew_s)`
    /// (`Truth::phase_lag_rad`), so a *negative* skew (V/F latched first)
    /// adds lag `2 pi f |skew|`. `|skew|` at most `min(1 ms, 0.25 / rate_hz)`.
    /// Default 0. Real latch electronics skew the two counters by up to
    /// ~20 us (counters read in sequence, different clock domains).
    pub vf_latch_skew_s: f64,
    /// Cross-axis dither coupling: fractions `c_ij` (amplitude ratio,
    /// `20 log10 c` dB; 0.01 is -40 dB) of axis `j`'s dither angle that
    /// appear in this axis' block-vs-case motion, hence in its RLG and in
    /// its V/F pickoff: `x_i(t) = theta_d,i(t) + sum_j c_ij theta_d,j(t)`.
    /// The own entry must be 0; each `|c_ij| <= 0.1`. Default 0. Real
    /// IMU blocks couple the dithers of the other gyros at -60 to -30 dB.
    pub dither_coupling: [f64; 3],
}

/// How the per-step dither amplitude draws `A_m = A (1 + amp_jitter u_m)`
/// enter the angle ([`AxisPhysics::amp_law`]). Serialised in kebab case
/// (`"smooth"`, `"step-per-cycle"`, `"step-per-half-cycle"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AmplitudeLaw {
    /// One draw per cycle `m = floor(phi / 2 pi)`, passed smoothly over the
    /// cycle, `A(phi) = A_{m-1} + (A_m - A_{m-1}) (1 - cos(pi frac)) / 2`,
    /// so angle and rate stay continuous. A resonant spring with a smooth
    /// amplitude loop.
    #[default]
    Smooth,
    /// One draw per cycle, applied abruptly at the upward zero crossing
    /// (continuous angle, the rate jumps).
    StepPerCycle,
    /// Pulsed drive: one draw per half cycle `h = floor(phi / pi)`,
    /// applied at each zero crossing (both directions): continuous angle,
    /// the rate steps twice a cycle. A real pulsed drive kicks the spring
    /// at every crossing with a random +-20 % (`amp_jitter`) to scramble
    /// lock-in.
    StepPerHalfCycle,
}

/// Shape of the cold-start build-up ([`AxisPhysics::dither_build_shape`]),
/// `x = (t - dither_start_s) / dither_build_s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BuildShape {
    /// `E_c = (1 - cos(pi x)) / 2` for `x` in [0, 1], 1 after.
    #[default]
    RaisedCosine,
    /// `E_c = 1 - exp(-3 x)` (95 % at the end of the build time, as a
    /// constant drive on a resonance builds up).
    Exponential,
}

/// Shape of the drive sag ([`AxisPhysics::sag_shape`]),
/// `x = min((t - sag_start_s) / sag_duration_s, 1)`, `F = sag_fraction`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SagShape {
    /// `E_s = 1 - (1 - F) x`.
    #[default]
    Linear,
    /// `E_s = F^x` (exponential in time, `F` at the end).
    Exponential,
}

impl Default for AxisPhysics {
    fn default() -> Self {
        Self {
            nominal_dither_hz: 500.0,
            freq_offset_hz: 0.0,
            freq_drift_hz: 0.0,
            freq_rw_hz_per_sqrt_s: 0.002,
            freq_rw_bound_hz: 0.1,
            dither_peak_rate_dps: 100.0,
            amp_jitter: 0.2,
            amp_step: false,
            dither_phase0_rad: None,
            rlg_pulse_arcsec: 1.5,
            c0_rlg: 0.5,
            vf_pulse_arcsec: 1.5,
            vf_gain: 1.0,
            gain_drift: 0.0,
            gain_drift_tau_s: 600.0,
            vf_phase_lag_deg: 1.0,
            offset_initial_dps: 0.1,
            offset_final_dps: 0.1,
            offset_warmup_tau_s: 300.0,
            offset_rw_dps_per_sqrt_s: 0.0,
            c0_vf: 0.5,
            vf_stop_s: None,
            dither_stop_s: None,
            lock_in_dps: 0.1,
            amp_law: AmplitudeLaw::Smooth,
            phase_noise_deg_per_sqrt_s: 0.0,
            dither_start_s: None,
            dither_build_s: 2.0,
            dither_build_shape: BuildShape::RaisedCosine,
            sag_start_s: None,
            sag_duration_s: 600.0,
            sag_fraction: 0.2,
            sag_shape: SagShape::Linear,
            ring_down_s: None,
            ring_down_tau_s: 1.0,
            vf_white_noise_dps_per_sqrt_hz: 0.0,
            vf_flicker_dps: 0.0,
            vf_cubic: 0.0,
            vf_latch_skew_s: 0.0,
            dither_coupling: [0.0; 3],
        }
    }
}

impl AxisPhysics {
    /// True dither frequency at t = 0, Hz.
    pub fn initial_dither_hz(&self) -> f64 {
        self.nominal_dither_hz + self.freq_offset_hz
    }

    /// Mean dither angle amplitude `A = peak_rate / (2 pi f(0))`, rad.
    pub fn mean_amplitude_rad(&self) -> f64 {
        self.dither_peak_rate_dps.to_radians() / (std::f64::consts::TAU * self.initial_dither_hz())
    }

    /// The amplitude law in force: `amp_step = true` is
    /// [`AmplitudeLaw::StepPerCycle`], else `amp_law`.
    pub fn amplitude_law(&self) -> AmplitudeLaw {
        if self.amp_step {
            AmplitudeLaw::StepPerCycle
        } else {
            self.amp_law
        }
    }

    /// True if a dither envelope (cold start, sag or ring-down) is set.
    pub fn has_envelope(&self) -> bool {
        self.dither_start_s.is_some() || self.sag_start_s.is_some() || self.ring_down_s.is_some()
    }

    /// The dither envelope `E(t) = E_c(t) E_s(t) E_r(t)` in [0, 1]
    /// (cold start, sag, ring-down; 1 when none is set): the true
    /// amplitude is `E(t) A_m`.
    pub fn envelope(&self, t: f64) -> f64 {
        Envelope::of(self).eval(t)
    }
}

/// The envelope parameters of one axis (a copy, evaluated per sample).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Envelope {
    start: Option<f64>,
    build: f64,
    build_shape: BuildShape,
    sag_start: Option<f64>,
    sag_duration: f64,
    sag_fraction: f64,
    sag_shape: SagShape,
    ring_down: Option<f64>,
    ring_down_tau: f64,
}

impl Envelope {
    pub(crate) fn of(p: &AxisPhysics) -> Self {
        Self {
            start: p.dither_start_s,
            build: p.dither_build_s,
            build_shape: p.dither_build_shape,
            sag_start: p.sag_start_s,
            sag_duration: p.sag_duration_s,
            sag_fraction: p.sag_fraction,
            sag_shape: p.sag_shape,
            ring_down: p.ring_down_s,
            ring_down_tau: p.ring_down_tau_s,
        }
    }

    /// `E(t)`, see [`AxisPhysics::envelope`].
    pub(crate) fn eval(&self, t: f64) -> f64 {
        let mut e = 1.0;
        if let Some(ts) = self.start {
            let x = (t - ts) / self.build;
            e *= if x <= 0.0 {
                0.0
            } else {
                match self.build_shape {
                    BuildShape::RaisedCosine if x >= 1.0 => 1.0,
                    BuildShape::RaisedCosine => 0.5 * (1.0 - (std::f64::consts::PI * x).cos()),
                    BuildShape::Exponential => -(-3.0 * x).exp_m1(),
                }
            };
        }
        if let Some(ts) = self.sag_start {
            let x = ((t - ts) / self.sag_duration).clamp(0.0, 1.0);
            e *= match self.sag_shape {
                SagShape::Linear => 1.0 - (1.0 - self.sag_fraction) * x,
                SagShape::Exponential => self.sag_fraction.powf(x),
            };
        }
        if let Some(t0) = self.ring_down {
            if t > t0 {
                e *= (-(t - t0) / self.ring_down_tau).exp();
            }
        }
        e
    }
}

/// Micro-motion of a "static" case: a sum of small sinusoids per axis whose
/// frequencies and phases are drawn from the seed.
///
/// ```text
/// theta_micro(t) = sum_j a_j * (sin(2 pi f_j t + p_j) - sin(p_j))
/// ```
///
/// with `a_j = amplitude / sqrt(components) * U[0.5, 1.5]`,
/// `f_j ~ U[freq_min_hz, freq_max_hz]`, `p_j ~ U[0, 2 pi)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MicroMotion {
    /// Per-axis amplitude, arcsec. Default [2, 3, 2.5].
    pub amplitude_arcsec: [f64; 3],
    /// Lowest component frequency, Hz. Default 1.
    pub freq_min_hz: f64,
    /// Highest component frequency, Hz. Default 5.
    pub freq_max_hz: f64,
    /// Number of sinusoids per axis (0..=8). Default 3.
    pub components: u32,
}

impl Default for MicroMotion {
    fn default() -> Self {
        Self {
            amplitude_arcsec: [2.0, 3.0, 2.5],
            freq_min_hz: 1.0,
            freq_max_hz: 5.0,
            components: 3,
        }
    }
}

/// Repeated turns on each axis in turn (x, y, z, x, ...), each with a
/// raised-cosine rate profile, with rests between.
///
/// Turn `n` of axis `i` starts at `start_s + i*(duration_s + rest_s) + n*P`,
/// `P = 3*(duration_s + rest_s)`; during a turn (local time `x` in `[0, D]`):
///
/// ```text
/// rate(x)  = (angle/D) * (1 - cos(2 pi x / D))
/// angle(x) = angle * (x/D - sin(2 pi x / D) / (2 pi))
/// ```
///
/// With `alternate` the turns go +angle, -angle, +angle, ... so the case
/// returns to its start every second turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Turns {
    /// Per-axis turn angle, degrees. Default [90, 90, 90].
    pub angle_deg: [f64; 3],
    /// Duration of one turn, s (peak rate = 2 angle / duration). Default 0.8.
    pub duration_s: f64,
    /// Rest after each turn, s. Default 3.
    pub rest_s: f64,
    /// Time of the first turn (x axis), s. Default 1.
    pub start_s: f64,
    /// Alternate the turn direction on each axis. Default true.
    pub alternate: bool,
}

impl Default for Turns {
    fn default() -> Self {
        Self {
            angle_deg: [90.0; 3],
            duration_s: 0.8,
            rest_s: 3.0,
            start_s: 1.0,
            alternate: true,
        }
    }
}

/// Sinusoidal angular vibration of the case on every axis:
/// `theta_vib(t) = a * (sin(2 pi f t + p) - sin(p))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Vibration {
    /// Per-axis angle amplitude, degrees. Default [2, 3, 2.5].
    pub amplitude_deg: [f64; 3],
    /// Per-axis frequency, Hz. Default [6, 7.5, 9].
    pub freq_hz: [f64; 3],
    /// Per-axis phase, rad; `None` (default) draws them from the seed.
    pub phase_rad: Option<[f64; 3]>,
}

impl Default for Vibration {
    fn default() -> Self {
        Self {
            amplitude_deg: [2.0, 3.0, 2.5],
            freq_hz: [6.0, 7.5, 9.0],
            phase_rad: None,
        }
    }
}

/// Case motion shared by the three axes (each component has per-axis
/// amplitudes). The case angle of axis `i`, rad, cumulative from t = 0, is
///
/// ```text
/// theta_c(t) = earth_rate * earth_dir_cos[i] * t + theta_micro(t) + theta_turns(t) + theta_vib(t)
/// ```
///
/// all in closed form. The default is a static case ([`MotionProfile::stationary`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionProfile {
    /// Earth rate magnitude, deg/h. Default 15.041.
    pub earth_rate_deg_h: f64,
    /// Direction cosines of the earth rate vector on the case axes (norm <= 1).
    /// Default roughly a level IMU at 37 deg latitude, yawed:
    /// [0.55, -0.55, 0.6285] (norm 1).
    pub earth_dir_cos: [f64; 3],
    /// Micro-motion (always present; zero amplitudes switch it off).
    pub micro: MicroMotion,
    /// Turns, if any. Default none.
    pub turns: Option<Turns>,
    /// Vibration, if any. Default none.
    pub vibration: Option<Vibration>,
}

impl Default for MotionProfile {
    fn default() -> Self {
        Self::stationary()
    }
}

impl MotionProfile {
    /// Static case: earth rate projection plus micro-motion.
    pub fn stationary() -> Self {
        Self {
            earth_rate_deg_h: EARTH_RATE_DEG_H,
            earth_dir_cos: [0.55, -0.55, 0.628_490_3],
            micro: MicroMotion::default(),
            turns: None,
            vibration: None,
        }
    }

    /// Static case plus repeated 90 deg turns (0.8 s each, 3 s rest).
    pub fn turns() -> Self {
        Self {
            turns: Some(Turns::default()),
            ..Self::stationary()
        }
    }

    /// Static case plus 6-9 Hz vibration of 2-3 deg.
    pub fn vibration() -> Self {
        Self {
            vibration: Some(Vibration::default()),
            ..Self::stationary()
        }
    }

    /// Static case plus turns plus vibration.
    pub fn combined() -> Self {
        Self {
            turns: Some(Turns::default()),
            vibration: Some(Vibration::default()),
            ..Self::stationary()
        }
    }

    /// Motion-free case (no earth rate, no micro-motion): for tests.
    pub fn none() -> Self {
        Self {
            earth_rate_deg_h: 0.0,
            micro: MicroMotion {
                amplitude_arcsec: [0.0; 3],
                ..MicroMotion::default()
            },
            ..Self::stationary()
        }
    }

    /// Upper bound of the case rate magnitude on any axis, rad/s.
    pub(crate) fn max_rate_rad_s(&self) -> f64 {
        let mut r = self.earth_rate_deg_h.abs().to_radians() / 3600.0;
        let micro_max = self
            .micro
            .amplitude_arcsec
            .iter()
            .fold(0.0f64, |a, b| a.max(b.abs()));
        r += 1.5
            * (self.micro.components as f64).sqrt()
            * (micro_max / 3600.0).to_radians()
            * std::f64::consts::TAU
            * self.micro.freq_max_hz.abs();
        if let Some(t) = &self.turns {
            let a = t.angle_deg.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            r += 2.0 * a.to_radians() / t.duration_s;
        }
        if let Some(v) = &self.vibration {
            r += (0..3)
                .map(|i| {
                    v.amplitude_deg[i].abs().to_radians()
                        * std::f64::consts::TAU
                        * v.freq_hz[i].abs()
                })
                .fold(0.0f64, f64::max);
        }
        r
    }
}

/// Faults of the sample stream (not of a gyro): missing CSV rows.
///
/// A burst of `L ~ U{1..=drop_burst_max}` rows starts with probability
/// `q = p / (E[L] (1 - p))` at each kept row (never right after a burst,
/// never at sample 0), so a fraction `p = drop_fraction` of the rows is
/// missing. The next kept row has `missing = L` and
/// [`rlg_types::SampleFlags::GAP`]; its increments cover only its own
/// interval (ICD §3: the pulses of missing rows are gone). Missing rows in
/// runs of 1-60 (a logger dropping writes) are
/// `drop_fraction = 0.01, drop_burst_max = 60`. Latched CAN frames lost
/// (their pulses kept) are [`CounterFaults`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamFaults {
    /// Fraction of rows dropped (CSV gaps: `seq` jumps, the dropped pulses
    /// are lost), in [0, 0.5]. Sample 0 is never dropped. Default 0.
    pub drop_fraction: f64,
    /// Dropped rows come in bursts of 1..=`drop_burst_max` rows (uniform),
    /// in 1..=1000000. Default 1.
    pub drop_burst_max: u32,
}

/// Which counter a [`BitFlip`] corrupts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlipCounter {
    /// The RLG counter.
    Rlg,
    /// The V/F counter.
    #[default]
    Vf,
}

/// One corrupted counter value ([`CounterFaults::bit_flips`]), at the
/// first sample whose latch time `t_k >= at_s`.
///
/// * `latched = true` (a CAN frame): bit `bit` (0..=15) of the 16-bit
///   latched counter value `C_k mod 2^16` of that one frame is inverted.
///   That sample's increment is off by `delta = +2^bit` if the bit was 0,
///   `-2^bit` if it was 1, and the next emitted sample's by `-delta`: the
///   counter is back to the truth one sample later. Both increments are
///   what a 16-bit decoder reads (`(C_k - C_{k-1}) mod 2^16` as signed), so
///   `bit = 15` wraps. If that sample's frame is lost
///   ([`CounterFaults::frame_loss_fraction`]) the flip never arrives.
/// * `latched = false` (a CSV row): bit `bit` (0..=31) of that row's `i32`
///   increment is inverted (XOR); nothing returns.
///
/// The simulator flags nothing (a real gyro does not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BitFlip {
    /// Time of the corrupted sample, s (>= 0). Default 0.
    pub at_s: f64,
    /// Axis, 0..=2 (x, y, z). Default 0.
    pub axis: usize,
    /// Counter. Default [`FlipCounter::Vf`].
    pub counter: FlipCounter,
    /// Bit number (see above). Default 0.
    pub bit: u32,
    /// Latched 16-bit counter (CAN) or CSV increment. Default true.
    pub latched: bool,
}

impl Default for BitFlip {
    fn default() -> Self {
        Self {
            at_s: 0.0,
            axis: 0,
            counter: FlipCounter::Vf,
            bit: 0,
            latched: true,
        }
    }
}

/// Faults of the latched counters and their transport (CAN frames).
///
/// Lost frames: a run of `L ~ U{frame_loss_run_min..=frame_loss_run_max}`
/// sample periods starts with probability `q = p / (E[L] (1 - p))` at each
/// emitted sample (never right after a run, never at sample 0), so a
/// fraction `p = frame_loss_fraction` of the periods is lost. The latched
/// counters keep their pulses: the next emitted sample carries them all,
/// one merged [`rlg_types::RawSample`] with `span = L + 1`,
/// [`rlg_types::SampleFlags::SPAN`] set and the increments of the `L + 1`
/// periods summed (`RawSample::latch`); its truth is the last period's
/// with the bias summed over the span. A run still open at the end of the
/// run is never emitted. Real CAN buses under load lose 0.01-1 % of the
/// frames, in bursts of a few to tens of frames (error frames, bus-off
/// recovery). Every fault has its own random stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CounterFaults {
    /// Fraction of sample periods whose frames are lost, in [0, 0.5].
    /// Cannot be combined with [`StreamFaults::drop_fraction`] (a stream
    /// is latched frames or CSV rows). Default 0.
    pub frame_loss_fraction: f64,
    /// Shortest run of lost periods, >= 1. Default 2.
    pub frame_loss_run_min: u32,
    /// Longest run of lost periods, in `frame_loss_run_min..=1000000`. Default 50.
    pub frame_loss_run_max: u32,
    /// Scheduled corrupted counter values. Default none.
    pub bit_flips: Vec<BitFlip>,
    /// Random corrupted values, per second (each period independently with
    /// probability `rate / rate_hz`, in [0, rate_hz / 2]), on a uniform axis,
    /// counter and bit (0..=15 latched, 0..=31 not). Default 0.
    pub random_bit_flips_per_s: f64,
    /// Whether the random flips are in latched frames (true) or CSV
    /// increments. Default true.
    pub random_bit_flips_latched: bool,
}

impl CounterFaults {
    /// A CAN bus losing 1 % of the samples in runs of 2-50 (issue 12's
    /// candump case).
    pub fn lossy_can() -> Self {
        Self {
            frame_loss_fraction: 0.01,
            frame_loss_run_min: 2,
            frame_loss_run_max: 50,
            ..Self::default()
        }
    }
}

impl StreamFaults {
    /// A recording missing 1 % of its rows in runs of 1-60 (issue 12's
    /// CSV case).
    pub fn lossy_csv() -> Self {
        Self {
            drop_fraction: 0.01,
            drop_burst_max: 60,
        }
    }
}

impl Default for CounterFaults {
    fn default() -> Self {
        Self {
            frame_loss_fraction: 0.0,
            frame_loss_run_min: 2,
            frame_loss_run_max: 50,
            bit_flips: Vec::new(),
            random_bit_flips_per_s: 0.0,
            random_bit_flips_latched: true,
        }
    }
}

impl Default for StreamFaults {
    fn default() -> Self {
        Self {
            drop_fraction: 0.0,
            drop_burst_max: 1,
        }
    }
}

/// Complete simulator configuration.
///
/// Sample `k` (`seq = k`) covers the interval `(t_{k-1}, t_k]` with
/// `t_k = (k+1) / rate_hz` and `t_{-1} = 0`; the run has
/// `floor(duration_s * rate_hz)` sample periods.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// INS sample rate, Hz. Default 2000.
    pub rate_hz: f64,
    /// Run duration, s (finite). Default 60.
    pub duration_s: f64,
    /// Seed of every random process. Default 0.
    pub seed: u64,
    /// Case motion.
    pub motion: MotionProfile,
    /// Gyro physics of axes x, y, z. Default: error-free gyros at 412, 523, 617 Hz.
    pub axes: [AxisPhysics; 3],
    /// Time `T` over which the "total over the run" drifts
    /// (`freq_drift_hz`, `gain_drift`) are reached, s; the drift laws go on
    /// unchanged past it. `None` (default) means `duration_s`. The presets
    /// set it to their own duration, so a shortened preset run is an exact
    /// prefix of the full one.
    pub drift_horizon_s: Option<f64>,
    /// Stream faults (dropped rows).
    pub faults: StreamFaults,
    /// Latch jitter, rms, s: every counter of every axis is latched at
    /// `t_k + j_k`, `j_k ~ N(0, latch_jitter_s^2)` clipped at +-4 rms, the
    /// same `j_k` for the RLG and the V/F counters of all axes (the V/F
    /// adds its fixed [`AxisPhysics::vf_latch_skew_s`]); `seq` and `t_s`
    /// stay nominal (the INS time-tags nominally) and
    /// [`crate::Truth::latch_jitter_s`] reports `j_k`. In
    /// `[0, 0.02 / rate_hz]`. Default 0. A real INS latch (sync pulse,
    /// interrupt latency) jitters by ~1 us rms.
    pub latch_jitter_s: f64,
    /// Faults of the latched counters: lost frames, corrupted values.
    pub counter_faults: CounterFaults,
}

impl Default for SimConfig {
    fn default() -> Self {
        let ax = |f: f64| AxisPhysics {
            nominal_dither_hz: f,
            ..AxisPhysics::default()
        };
        Self {
            rate_hz: 2000.0,
            duration_s: 60.0,
            seed: 0,
            motion: MotionProfile::stationary(),
            axes: [ax(412.0), ax(523.0), ax(617.0)],
            drift_horizon_s: None,
            faults: StreamFaults::default(),
            latch_jitter_s: 0.0,
            counter_faults: CounterFaults::default(),
        }
    }
}

struct Checker;

impl Checker {
    fn ok(cond: bool, key: &str, value: f64, reason: &'static str) -> Result<(), SimError> {
        if cond {
            Ok(())
        } else {
            Err(SimError::InvalidParameter {
                key: key.to_string(),
                value: format!("{value}"),
                reason,
            })
        }
    }
    fn finite(key: &str, v: f64) -> Result<(), SimError> {
        Self::ok(v.is_finite(), key, v, "must be a finite number")
    }
    fn positive(key: &str, v: f64) -> Result<(), SimError> {
        Self::ok(v.is_finite() && v > 0.0, key, v, "must be finite and > 0")
    }
    fn non_negative(key: &str, v: f64) -> Result<(), SimError> {
        Self::ok(v.is_finite() && v >= 0.0, key, v, "must be finite and >= 0")
    }
    fn unit_interval(key: &str, v: f64) -> Result<(), SimError> {
        Self::ok((0.0..1.0).contains(&v), key, v, "must lie in [0, 1)")
    }
}

impl SimConfig {
    /// Number of sample periods of the run, `floor(duration_s * rate_hz)`
    /// (tolerant of rounding: 0.3 s at 10 Hz is 3 samples).
    pub fn sample_count(&self) -> u64 {
        let n = (self.duration_s * self.rate_hz * (1.0 + 1e-12)).floor();
        if n.is_finite() && n > 0.0 {
            n as u64
        } else {
            0
        }
    }

    /// The drift horizon `T` in s: `drift_horizon_s`, else `duration_s`.
    pub fn drift_horizon(&self) -> f64 {
        self.drift_horizon_s.unwrap_or(self.duration_s)
    }

    /// Checks every parameter; the error names the offending key
    /// (`axes[1].vf_gain`, `motion.turns.duration_s`, ...).
    pub fn validate(&self) -> Result<(), SimError> {
        use Checker as C;
        C::positive("rate_hz", self.rate_hz)?;
        C::ok(
            self.rate_hz >= 10.0,
            "rate_hz",
            self.rate_hz,
            "must be >= 10 Hz",
        )?;
        C::positive("duration_s", self.duration_s)?;
        let n = self.duration_s * self.rate_hz;
        C::ok(
            (1.0..=9.0e15).contains(&(n * (1.0 + 1e-12))),
            "duration_s",
            self.duration_s,
            "must give at least one and at most 9e15 samples",
        )?;
        if let Some(h) = self.drift_horizon_s {
            C::positive("drift_horizon_s", h)?;
        }
        self.validate_motion()?;
        let f = &self.faults;
        C::ok(
            (0.0..=0.5).contains(&f.drop_fraction),
            "faults.drop_fraction",
            f.drop_fraction,
            "must lie in [0, 0.5]",
        )?;
        C::ok(
            (1..=1_000_000).contains(&f.drop_burst_max),
            "faults.drop_burst_max",
            f.drop_burst_max as f64,
            "must lie in 1..=1000000",
        )?;
        C::ok(
            (0.0..=0.02 / self.rate_hz).contains(&self.latch_jitter_s),
            "latch_jitter_s",
            self.latch_jitter_s,
            "must lie in [0, 0.02 / rate_hz]",
        )?;
        self.validate_counter_faults()?;
        let case_rate = self.motion.max_rate_rad_s();
        for (i, a) in self.axes.iter().enumerate() {
            self.validate_axis(i, a, case_rate)?;
        }
        Ok(())
    }

    fn validate_counter_faults(&self) -> Result<(), SimError> {
        use Checker as C;
        let f = &self.counter_faults;
        C::ok(
            (0.0..=0.5).contains(&f.frame_loss_fraction),
            "counter_faults.frame_loss_fraction",
            f.frame_loss_fraction,
            "must lie in [0, 0.5]",
        )?;
        C::ok(
            !(f.frame_loss_fraction > 0.0 && self.faults.drop_fraction > 0.0),
            "counter_faults.frame_loss_fraction",
            f.frame_loss_fraction,
            "cannot be combined with faults.drop_fraction (latched frames or CSV rows)",
        )?;
        C::ok(
            f.frame_loss_run_min >= 1,
            "counter_faults.frame_loss_run_min",
            f.frame_loss_run_min as f64,
            "must be >= 1",
        )?;
        C::ok(
            (f.frame_loss_run_min..=1_000_000).contains(&f.frame_loss_run_max),
            "counter_faults.frame_loss_run_max",
            f.frame_loss_run_max as f64,
            "must lie in frame_loss_run_min..=1000000",
        )?;
        for (n, b) in f.bit_flips.iter().enumerate() {
            let k = |name: &str| format!("counter_faults.bit_flips[{n}].{name}");
            C::non_negative(&k("at_s"), b.at_s)?;
            C::ok(b.axis < 3, &k("axis"), b.axis as f64, "must lie in 0..=2")?;
            let bits = if b.latched { 16 } else { 32 };
            C::ok(
                b.bit < bits,
                &k("bit"),
                b.bit as f64,
                if b.latched {
                    "must lie in 0..=15 for a latched (16-bit) counter"
                } else {
                    "must lie in 0..=31 for an i32 increment"
                },
            )?;
        }
        C::ok(
            (0.0..=0.5 * self.rate_hz).contains(&f.random_bit_flips_per_s),
            "counter_faults.random_bit_flips_per_s",
            f.random_bit_flips_per_s,
            "must lie in [0, rate_hz / 2]",
        )?;
        Ok(())
    }

    /// How far before the latest latch instant of a sample the V/F of any
    /// axis evaluates a dither, s: `2 max|skew| + max(tau)`, with the
    /// longest pure delay `tau = lag / (360 f_min)`, `f_min` half the
    /// nominal frequency (the lowest the validation allows).
    pub(crate) fn look_back_s(&self) -> f64 {
        let skew = self
            .axes
            .iter()
            .fold(0.0f64, |m, a| m.max(a.vf_latch_skew_s.abs()));
        let tau = self.axes.iter().fold(0.0f64, |m, a| {
            m.max(a.vf_phase_lag_deg / (360.0 * 0.5 * a.nominal_dither_hz))
        });
        2.0 * skew + tau
    }

    /// Knot spacing of axis `i`'s phase-noise walk, s: one nominal dither
    /// period, or twice [`SimConfig::look_back_s`] if that is longer.
    pub(crate) fn phase_knot_s(&self, i: usize) -> f64 {
        (1.0 / self.axes[i].nominal_dither_hz).max(2.0 * self.look_back_s())
    }

    fn validate_motion(&self) -> Result<(), SimError> {
        use Checker as C;
        let m = &self.motion;
        C::finite("motion.earth_rate_deg_h", m.earth_rate_deg_h)?;
        let mut norm2 = 0.0;
        for (i, c) in m.earth_dir_cos.iter().enumerate() {
            C::finite(&format!("motion.earth_dir_cos[{i}]"), *c)?;
            norm2 += c * c;
        }
        C::ok(
            norm2 <= 1.0 + 1e-6,
            "motion.earth_dir_cos",
            norm2.sqrt(),
            "direction cosines must have norm <= 1",
        )?;
        for (i, a) in m.micro.amplitude_arcsec.iter().enumerate() {
            C::non_negative(&format!("motion.micro.amplitude_arcsec[{i}]"), *a)?;
        }
        C::positive("motion.micro.freq_min_hz", m.micro.freq_min_hz)?;
        C::ok(
            m.micro.freq_max_hz.is_finite() && m.micro.freq_max_hz >= m.micro.freq_min_hz,
            "motion.micro.freq_max_hz",
            m.micro.freq_max_hz,
            "must be finite and >= motion.micro.freq_min_hz",
        )?;
        C::ok(
            m.micro.components <= 8,
            "motion.micro.components",
            m.micro.components as f64,
            "must lie in 0..=8",
        )?;
        if let Some(t) = &m.turns {
            for (i, a) in t.angle_deg.iter().enumerate() {
                C::finite(&format!("motion.turns.angle_deg[{i}]"), *a)?;
            }
            C::positive("motion.turns.duration_s", t.duration_s)?;
            C::non_negative("motion.turns.rest_s", t.rest_s)?;
            C::non_negative("motion.turns.start_s", t.start_s)?;
        }
        if let Some(v) = &m.vibration {
            for i in 0..3 {
                C::finite(
                    &format!("motion.vibration.amplitude_deg[{i}]"),
                    v.amplitude_deg[i],
                )?;
                C::non_negative(&format!("motion.vibration.freq_hz[{i}]"), v.freq_hz[i])?;
                if let Some(p) = &v.phase_rad {
                    C::finite(&format!("motion.vibration.phase_rad[{i}]"), p[i])?;
                }
            }
        }
        Ok(())
    }

    fn validate_axis(&self, i: usize, a: &AxisPhysics, case_rate: f64) -> Result<(), SimError> {
        use Checker as C;
        let k = |name: &str| format!("axes[{i}].{name}");
        C::ok(
            a.nominal_dither_hz.is_finite()
                && a.nominal_dither_hz > 0.0
                && a.nominal_dither_hz < self.rate_hz / 2.0,
            &k("nominal_dither_hz"),
            a.nominal_dither_hz,
            "must lie strictly between 0 and rate_hz / 2",
        )?;
        C::finite(&k("freq_offset_hz"), a.freq_offset_hz)?;
        C::finite(&k("freq_drift_hz"), a.freq_drift_hz)?;
        C::ok(
            a.freq_drift_hz.abs() / self.drift_horizon() < MAX_DITHER_FREQ_RATE_HZ_PER_S,
            &k("freq_drift_hz"),
            a.freq_drift_hz,
            "drift over the drift horizon must stay below 0.05 Hz/s",
        )?;
        C::non_negative(&k("freq_rw_hz_per_sqrt_s"), a.freq_rw_hz_per_sqrt_s)?;
        C::non_negative(&k("freq_rw_bound_hz"), a.freq_rw_bound_hz)?;
        let drift_end = a.freq_drift_hz.abs() * (self.duration_s / self.drift_horizon()).max(1.0);
        let f_min = a.initial_dither_hz() - drift_end - a.freq_rw_bound_hz;
        C::ok(
            f_min >= 0.5 * a.nominal_dither_hz,
            &k("freq_offset_hz"),
            a.freq_offset_hz,
            "offset, drift and random-walk bound together must keep the true \
             frequency above half the nominal one",
        )?;
        C::non_negative(&k("dither_peak_rate_dps"), a.dither_peak_rate_dps)?;
        C::unit_interval(&k("amp_jitter"), a.amp_jitter)?;
        if let Some(p) = a.dither_phase0_rad {
            C::finite(&k("dither_phase0_rad"), p)?;
        }
        C::positive(&k("rlg_pulse_arcsec"), a.rlg_pulse_arcsec)?;
        C::unit_interval(&k("c0_rlg"), a.c0_rlg)?;
        C::positive(&k("vf_pulse_arcsec"), a.vf_pulse_arcsec)?;
        C::positive(&k("vf_gain"), a.vf_gain)?;
        C::ok(
            a.gain_drift.is_finite() && a.gain_drift > -0.5 && a.gain_drift < 1.0,
            &k("gain_drift"),
            a.gain_drift,
            "must lie in (-0.5, 1)",
        )?;
        C::positive(&k("gain_drift_tau_s"), a.gain_drift_tau_s)?;
        C::ok(
            (0.0..90.0).contains(&a.vf_phase_lag_deg),
            &k("vf_phase_lag_deg"),
            a.vf_phase_lag_deg,
            "must lie in [0, 90)",
        )?;
        C::finite(&k("offset_initial_dps"), a.offset_initial_dps)?;
        C::finite(&k("offset_final_dps"), a.offset_final_dps)?;
        C::positive(&k("offset_warmup_tau_s"), a.offset_warmup_tau_s)?;
        C::non_negative(&k("offset_rw_dps_per_sqrt_s"), a.offset_rw_dps_per_sqrt_s)?;
        C::unit_interval(&k("c0_vf"), a.c0_vf)?;
        if let Some(t) = a.vf_stop_s {
            C::non_negative(&k("vf_stop_s"), t)?;
        }
        if let Some(t) = a.dither_stop_s {
            C::non_negative(&k("dither_stop_s"), t)?;
        }
        C::non_negative(&k("lock_in_dps"), a.lock_in_dps)?;
        C::ok(
            !(a.amp_step && a.amp_law == AmplitudeLaw::StepPerHalfCycle),
            &k("amp_step"),
            1.0,
            "amp_step = true means amp_law = step-per-cycle: conflicts with step-per-half-cycle",
        )?;
        C::ok(
            (0.0..=100.0).contains(&a.phase_noise_deg_per_sqrt_s),
            &k("phase_noise_deg_per_sqrt_s"),
            a.phase_noise_deg_per_sqrt_s,
            "must lie in [0, 100]",
        )?;
        if let Some(t) = a.dither_start_s {
            C::non_negative(&k("dither_start_s"), t)?;
        }
        C::ok(
            (1e-3..=1e6).contains(&a.dither_build_s),
            &k("dither_build_s"),
            a.dither_build_s,
            "must lie in [0.001, 1e6]",
        )?;
        if let Some(t) = a.sag_start_s {
            C::non_negative(&k("sag_start_s"), t)?;
        }
        C::ok(
            (1e-3..=1e9).contains(&a.sag_duration_s),
            &k("sag_duration_s"),
            a.sag_duration_s,
            "must lie in [0.001, 1e9]",
        )?;
        match a.sag_shape {
            SagShape::Linear => C::ok(
                (0.0..=1.0).contains(&a.sag_fraction),
                &k("sag_fraction"),
                a.sag_fraction,
                "must lie in [0, 1]",
            )?,
            SagShape::Exponential => C::ok(
                a.sag_fraction > 0.0 && a.sag_fraction <= 1.0,
                &k("sag_fraction"),
                a.sag_fraction,
                "must lie in (0, 1] for an exponential sag",
            )?,
        }
        if let Some(t) = a.ring_down_s {
            C::non_negative(&k("ring_down_s"), t)?;
        }
        C::ok(
            (0.01..=1e6).contains(&a.ring_down_tau_s),
            &k("ring_down_tau_s"),
            a.ring_down_tau_s,
            "must lie in [0.01, 1e6]",
        )?;
        C::ok(
            (0.0..=1.0).contains(&a.vf_white_noise_dps_per_sqrt_hz),
            &k("vf_white_noise_dps_per_sqrt_hz"),
            a.vf_white_noise_dps_per_sqrt_hz,
            "must lie in [0, 1]",
        )?;
        C::ok(
            (0.0..=1.0).contains(&a.vf_flicker_dps),
            &k("vf_flicker_dps"),
            a.vf_flicker_dps,
            "must lie in [0, 1]",
        )?;
        C::ok(
            (-0.1..=0.1).contains(&a.vf_cubic),
            &k("vf_cubic"),
            a.vf_cubic,
            "must lie in [-0.1, 0.1]",
        )?;
        let skew_max = (0.25 / self.rate_hz).min(1e-3);
        C::ok(
            (-skew_max..=skew_max).contains(&a.vf_latch_skew_s),
            &k("vf_latch_skew_s"),
            a.vf_latch_skew_s,
            "|skew| must be at most min(1 ms, 0.25 / rate_hz)",
        )?;
        for (j, c) in a.dither_coupling.iter().enumerate() {
            let key = k(&format!("dither_coupling[{j}]"));
            if j == i {
                C::ok(*c == 0.0, &key, *c, "an axis' coupling to itself must be 0")?;
            } else {
                C::ok(
                    (-0.1..=0.1).contains(c),
                    &key,
                    *c,
                    "must lie in [-0.1, 0.1] (-20 dB)",
                )?;
            }
        }
        // Counts per sample must fit comfortably in i32.
        let coupled: f64 = a.dither_coupling.iter().map(|c| c.abs()).sum();
        let dither_rate =
            a.dither_peak_rate_dps.to_radians() * (1.0 + a.amp_jitter) * 1.5 * (1.0 + coupled);
        let w_min = a.rlg_pulse_arcsec.min(a.vf_pulse_arcsec) / 3600.0;
        let offset = a
            .offset_initial_dps
            .abs()
            .max(a.offset_final_dps.abs())
            .to_radians();
        let counts = (dither_rate + case_rate + offset) * 2.0 / (self.rate_hz * w_min.to_radians());
        C::ok(
            counts < 1.0e9,
            &k("rlg_pulse_arcsec"),
            a.rlg_pulse_arcsec,
            "pulse increments per sample could overflow i32",
        )?;
        Ok(())
    }
}
