//! Named presets and the nominal rlgd configuration of a simulated gyro.

use std::fmt;

use rand::Rng;

use crate::config::{
    AmplitudeLaw, AxisPhysics, CounterFaults, MotionProfile, SimConfig, StreamFaults, Turns,
    Vibration,
};
use crate::rng::{rng, Stream};
use crate::SimError;

/// Named simulator presets (`paper`, `maneuver`, `vibration`, `static`,
/// `demo`, `random`, `realistic`, `realistic-maneuver`). All run at 2 kHz
/// except `random`.
///
/// The gyro of every preset but `random` is the "paper" gyro
/// ([`Scenario::paper_axes`]):
///
/// | axis | nominal / true offset / drift (Hz) | V/F gain, drift | lag (deg) | V/F offset (deg/s), warm-up tau | RLG / V/F pulse (arcsec) |
/// |---|---|---|---|---|---|
/// | x | 412 / +1.7 / -0.5 | 1.07, +1.5 % | 1.8 | +0.25 -> +0.15, 300 s | 1.5 / 1.2 |
/// | y | 523 / -1.2 / -0.5 | 0.93, -1.2 % | 0.7 | -0.08 -> -0.18, 500 s | 1.5 / 1.2 |
/// | z | 617 / +1.5 / +0.5 | 1.09, +1.8 % | 1.3 | +0.12 -> +0.30, 400 s | 1.2 / 1.0 |
///
/// plus a frequency random walk of 0.003 Hz/sqrt(s) bounded at 0.1 Hz, an
/// offset random walk of 2-3e-4 deg/s/sqrt(s), 100 deg/s peak dither rate and
/// 20 % amplitude jitter. Drifts are totals over the preset's duration
/// (`drift_horizon_s` is set to it), so shorter presets drift faster, and a
/// preset run shortened by changing `duration_s` is an exact prefix of the
/// full run.
///
/// The `realistic` presets add every behaviour of a real gyro
/// ([`Scenario::realistic_axes`], latch jitter 1 us rms) and none of the
/// faults (no ring-down, sag, cold start, lost frames or flips: a test
/// adds those as knobs):
///
/// | knob | x | y | z |
/// |---|---|---|---|
/// | `amp_law`, `amp_jitter` | step-per-half-cycle, 20 % | same | same |
/// | `phase_noise_deg_per_sqrt_s` | 3 | 3 | 3 |
/// | `vf_white_noise_dps_per_sqrt_hz` | 5e-6 | 5e-6 | 5e-6 |
/// | `vf_flicker_dps` | 1e-5 | 1e-5 | 1e-5 |
/// | `vf_cubic` | 0.5 % | 0.3 % | 0.8 % |
/// | `vf_latch_skew_s` | +20 us | -5 us | +12 us |
/// | V/F phase lag, `vf_phase_lag_deg` - 360 f skew | 1.8 - 2.98 = -1.18 deg (a lead) | 0.7 + 0.94 = 1.64 deg | 1.3 - 2.67 = -1.37 deg (a lead) |
/// | `dither_coupling` from x, y, z | 0, -40 dB, -44 dB | -40 dB, 0, -42 dB | -43 dB, -40 dB, 0 |
///
/// The skews differ in sign so that the preset has a V/F that leads the
/// RLG (latched later than its phase lag) and one that lags; with the
/// pulsed drive, larger net lags or leads cost any causal stripping more
/// (a two-tap phase correction with the truth: 2.1-2.8 pulses at these
/// skews, 4-6.5 with -5/-12/-20 us).
///
/// `random` draws its three nominal dither frequencies at least 20 Hz
/// apart (rejection sampling, with 310/340/370 Hz as the fallback), so no
/// two axes' dithers share a window fit's frequency bin; real IMUs space
/// their gyros' dithers similarly to keep the mechanical coupling off
/// resonance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// 2000 s static (earth rate + micro-motion): the paper's test.
    Paper,
    /// 60 s: 90 deg turns in 0.8 s on each axis in turn, plus 6-9 Hz
    /// vibration of 2-3 deg.
    Maneuver,
    /// 120 s of 5-10 Hz vibration of 2-4 deg.
    Vibration,
    /// 60 s static.
    Static,
    /// 24 h of moderate motion (turns every 10 s, 0.5 deg vibration): for the daemon.
    Demo,
    /// 120 s of combined motion with a gyro drawn from the seed within the
    /// ICD ranges (dither 300-800 Hz, nominal frequencies >= 20 Hz apart,
    /// offsets +-2 Hz, gain +-10 %, lag 0.5-2 deg, V/F offset 0.05-0.3
    /// deg/s, rate 1-4 kHz).
    Random,
    /// 120 s static with the realistic gyro (table above).
    Realistic,
    /// 120 s of turns and vibration ([`MotionProfile::combined`]) with the
    /// realistic gyro.
    RealisticManeuver,
}

impl Scenario {
    /// Every preset, in [`Scenario::names`] order.
    pub const ALL: [Scenario; 8] = [
        Scenario::Paper,
        Scenario::Maneuver,
        Scenario::Vibration,
        Scenario::Static,
        Scenario::Demo,
        Scenario::Random,
        Scenario::Realistic,
        Scenario::RealisticManeuver,
    ];

    /// The preset names.
    pub fn names() -> &'static [&'static str] {
        &[
            "paper",
            "maneuver",
            "vibration",
            "static",
            "demo",
            "random",
            "realistic",
            "realistic-maneuver",
        ]
    }

    /// This preset's name.
    pub fn name(&self) -> &'static str {
        match self {
            Scenario::Paper => "paper",
            Scenario::Maneuver => "maneuver",
            Scenario::Vibration => "vibration",
            Scenario::Static => "static",
            Scenario::Demo => "demo",
            Scenario::Random => "random",
            Scenario::Realistic => "realistic",
            Scenario::RealisticManeuver => "realistic-maneuver",
        }
    }

    /// Looks a preset up by name (ASCII case-insensitive).
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        Self::ALL
            .iter()
            .copied()
            .find(|s| s.name().eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| SimError::UnknownScenario {
                name: name.to_string(),
                known: Self::names().join(", "),
            })
    }

    /// The "paper" gyro of the presets (table above).
    pub fn paper_axes() -> [AxisPhysics; 3] {
        let base = AxisPhysics {
            freq_rw_hz_per_sqrt_s: 0.003,
            freq_rw_bound_hz: 0.1,
            dither_peak_rate_dps: 100.0,
            amp_jitter: 0.2,
            gain_drift_tau_s: 600.0,
            ..AxisPhysics::default()
        };
        [
            AxisPhysics {
                nominal_dither_hz: 412.0,
                freq_offset_hz: 1.7,
                freq_drift_hz: -0.5,
                vf_gain: 1.07,
                gain_drift: 0.015,
                vf_phase_lag_deg: 1.8,
                offset_initial_dps: 0.25,
                offset_final_dps: 0.15,
                offset_warmup_tau_s: 300.0,
                offset_rw_dps_per_sqrt_s: 2.0e-4,
                rlg_pulse_arcsec: 1.5,
                vf_pulse_arcsec: 1.2,
                ..base.clone()
            },
            AxisPhysics {
                nominal_dither_hz: 523.0,
                freq_offset_hz: -1.2,
                freq_drift_hz: -0.5,
                vf_gain: 0.93,
                gain_drift: -0.012,
                vf_phase_lag_deg: 0.7,
                offset_initial_dps: -0.08,
                offset_final_dps: -0.18,
                offset_warmup_tau_s: 500.0,
                offset_rw_dps_per_sqrt_s: 3.0e-4,
                rlg_pulse_arcsec: 1.5,
                vf_pulse_arcsec: 1.2,
                ..base.clone()
            },
            AxisPhysics {
                nominal_dither_hz: 617.0,
                freq_offset_hz: 1.5,
                freq_drift_hz: 0.5,
                vf_gain: 1.09,
                gain_drift: 0.018,
                vf_phase_lag_deg: 1.3,
                offset_initial_dps: 0.12,
                offset_final_dps: 0.30,
                offset_warmup_tau_s: 400.0,
                offset_rw_dps_per_sqrt_s: 2.5e-4,
                rlg_pulse_arcsec: 1.2,
                vf_pulse_arcsec: 1.0,
                ..base
            },
        ]
    }

    /// The paper gyro ([`Scenario::paper_axes`]) with every real-gyro
    /// behaviour at a realistic level and no fault (table above).
    pub fn realistic_axes() -> [AxisPhysics; 3] {
        let skew_s = [20e-6, -5e-6, 12e-6];
        let cubic = [0.005, 0.003, 0.008];
        let coupling = [[0.0, 0.01, 0.006], [0.01, 0.0, 0.008], [0.007, 0.01, 0.0]];
        let mut axes = Self::paper_axes();
        for (i, a) in axes.iter_mut().enumerate() {
            a.amp_law = AmplitudeLaw::StepPerHalfCycle;
            a.amp_jitter = 0.2;
            a.phase_noise_deg_per_sqrt_s = 3.0;
            a.vf_white_noise_dps_per_sqrt_hz = 5e-6;
            a.vf_flicker_dps = 1e-5;
            a.vf_cubic = cubic[i];
            a.vf_latch_skew_s = skew_s[i];
            a.dither_coupling = coupling[i];
        }
        axes
    }

    /// The preset's configuration with the given seed.
    pub fn config(&self, seed: u64) -> SimConfig {
        let base = SimConfig {
            rate_hz: 2000.0,
            duration_s: 60.0,
            seed,
            motion: MotionProfile::stationary(),
            axes: Self::paper_axes(),
            drift_horizon_s: None,
            faults: StreamFaults::default(),
            latch_jitter_s: 0.0,
            counter_faults: CounterFaults::default(),
        };
        let mut cfg = match self {
            Scenario::Paper => SimConfig {
                duration_s: 2000.0,
                ..base
            },
            Scenario::Static => base,
            Scenario::Maneuver => SimConfig {
                motion: MotionProfile::combined(),
                ..base
            },
            Scenario::Vibration => SimConfig {
                duration_s: 120.0,
                motion: MotionProfile {
                    vibration: Some(Vibration {
                        amplitude_deg: [3.0, 2.0, 4.0],
                        freq_hz: [5.0, 7.5, 10.0],
                        phase_rad: None,
                    }),
                    ..MotionProfile::stationary()
                },
                ..base
            },
            Scenario::Demo => SimConfig {
                duration_s: 86_400.0,
                motion: MotionProfile {
                    turns: Some(Turns {
                        rest_s: 10.0,
                        start_s: 5.0,
                        ..Turns::default()
                    }),
                    vibration: Some(Vibration {
                        amplitude_deg: [0.5, 0.4, 0.6],
                        freq_hz: [6.0, 7.0, 8.0],
                        phase_rad: None,
                    }),
                    ..MotionProfile::stationary()
                },
                ..base
            },
            Scenario::Random => random_config(seed),
            Scenario::Realistic => SimConfig {
                duration_s: 120.0,
                axes: Self::realistic_axes(),
                latch_jitter_s: 1e-6,
                ..base
            },
            Scenario::RealisticManeuver => SimConfig {
                duration_s: 120.0,
                motion: MotionProfile::combined(),
                axes: Self::realistic_axes(),
                latch_jitter_s: 1e-6,
                ..base
            },
        };
        cfg.drift_horizon_s = Some(cfg.duration_s);
        cfg
    }
}

/// Draws a gyro within the ICD ranges.
fn random_config(seed: u64) -> SimConfig {
    let mut r = rng(seed, Stream::Scenario, 0);
    let rate_hz: f64 = [1000.0, 2000.0, 2000.0, 3000.0, 4000.0][r.random_range(0..5usize)];
    let f_hi = (0.4 * rate_hz).min(800.0);
    // Three nominal frequencies at least 20 Hz apart (rejection sampling
    // with a deterministic fallback).
    let mut f = [0.0f64; 3];
    'draw: for _ in 0..1000 {
        for fi in f.iter_mut() {
            *fi = (r.random_range(300.0..f_hi) as f64).round();
        }
        if (f[0] - f[1]).abs() >= 20.0 && (f[0] - f[2]).abs() >= 20.0 && (f[1] - f[2]).abs() >= 20.0
        {
            break 'draw;
        }
        f = [310.0, 340.0, 370.0];
    }
    let pulses = [1.0, 1.2, 1.5, 2.0];
    let axes = f.map(|nominal| {
        let sign = |r: &mut rand_pcg::Pcg64| if r.random::<bool>() { 1.0 } else { -1.0 };
        let off_i: f64 = sign(&mut r) * r.random_range(0.05..0.3);
        let off_f: f64 = (off_i + r.random_range(-0.1..0.1)).clamp(-0.3, 0.3);
        AxisPhysics {
            nominal_dither_hz: nominal,
            freq_offset_hz: r.random_range(-1.8..1.8),
            freq_drift_hz: r.random_range(-0.2..0.2),
            freq_rw_hz_per_sqrt_s: r.random_range(0.0..0.005),
            freq_rw_bound_hz: 0.1,
            dither_peak_rate_dps: r.random_range(70.0..130.0),
            amp_jitter: r.random_range(0.1..0.25),
            rlg_pulse_arcsec: pulses[r.random_range(0..pulses.len())],
            vf_pulse_arcsec: pulses[r.random_range(0..pulses.len())],
            vf_gain: r.random_range(0.9..1.1),
            gain_drift: r.random_range(-0.02..0.02),
            gain_drift_tau_s: r.random_range(100.0..1000.0),
            vf_phase_lag_deg: r.random_range(0.5..2.0),
            offset_initial_dps: off_i,
            offset_final_dps: off_f,
            offset_warmup_tau_s: r.random_range(100.0..600.0),
            offset_rw_dps_per_sqrt_s: r.random_range(0.0..5.0e-4),
            c0_rlg: r.random_range(0.0..1.0),
            c0_vf: r.random_range(0.0..1.0),
            ..AxisPhysics::default()
        }
    });
    SimConfig {
        rate_hz,
        duration_s: 120.0,
        seed,
        motion: MotionProfile::combined(),
        axes,
        drift_horizon_s: None,
        faults: StreamFaults::default(),
        latch_jitter_s: 0.0,
        counter_faults: CounterFaults::default(),
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scenario {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s)
    }
}

/// The rlgd configuration (ICD §2) a user of this gyro would have: the
/// sample rate and, per axis, the NOMINAL dither frequency and the nominal
/// pulse weights. None of the true errors (frequency offset, gain, bias,
/// lag) appear in it.
pub fn nominal_config_toml(cfg: &SimConfig) -> String {
    let axis = |a: &AxisPhysics| NominalAxis {
        dither_hz: a.nominal_dither_hz,
        rlg_pulse_arcsec: a.rlg_pulse_arcsec,
        vf_pulse_arcsec: a.vf_pulse_arcsec,
    };
    let doc = NominalConfig {
        sampling: NominalSampling {
            rate_hz: cfg.rate_hz,
        },
        axis: NominalAxes {
            x: axis(&cfg.axes[0]),
            y: axis(&cfg.axes[1]),
            z: axis(&cfg.axes[2]),
        },
    };
    // tables of numbers: nothing a TOML serializer refuses
    let body = toml::to_string(&doc).expect("tables of floats serialize");
    format!(
        "# rlgd configuration of a simulated gyro (nominal values; seed {})\n{body}",
        cfg.seed
    )
}

/// [`nominal_config_toml`]'s document: rlgd's `[sampling]` and `[axis.*]`.
#[derive(serde::Serialize)]
struct NominalConfig {
    sampling: NominalSampling,
    axis: NominalAxes,
}

#[derive(serde::Serialize)]
struct NominalSampling {
    rate_hz: f64,
}

#[derive(serde::Serialize)]
struct NominalAxes {
    x: NominalAxis,
    y: NominalAxis,
    z: NominalAxis,
}

#[derive(serde::Serialize)]
struct NominalAxis {
    dither_hz: f64,
    rlg_pulse_arcsec: f64,
    vf_pulse_arcsec: f64,
}
