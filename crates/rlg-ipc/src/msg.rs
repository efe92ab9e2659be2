//! The payloads: [`StrippedRate`] (ICD §7, `rlg/rate`) and the internal
//! stage messages. Every one is `#[repr(C)]` with an explicit iceoryx2
//! `type_name`, so that its layout and name are what other processes (and
//! `include/rlg_rate.h`) were built against; padding fields are zero.
//!
//! The `ZeroCopySend` derive is this crate's only unsafe code (it promises
//! that the type is self-contained and position-independent: plain numbers
//! and arrays of them).
#![allow(unsafe_code)]

use iceoryx2::prelude::ZeroCopySend;
pub use rlg_types::RateFlags;

/// ICD §7 navigation output: one message per INS sample on `rlg/rate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("StrippedRate")]
#[repr(C)]
pub struct StrippedRate {
    /// Sample index at the end of the interval.
    pub seq: u64,
    /// Latch time of that sample, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Stripped angle increment since the previous message, rad.
    pub dtheta_rad: [f64; 3],
    /// `dtheta_rad` / interval length, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Sample periods covered (1; more after lost samples).
    pub span: u32,
    /// Bit i: axis i converged and healthy ([`valid_bits`]).
    pub valid: u16,
    /// [`RateFlags`] bits (read them with [`StrippedRate::rate_flags`]).
    pub flags: u16,
}

impl StrippedRate {
    /// [`flags`](Self::flags) as [`RateFlags`] (every bit kept, known or not).
    #[inline]
    pub const fn rate_flags(&self) -> RateFlags {
        RateFlags::from_bits_retain(self.flags)
    }

    /// Sets the bits of `flags` in [`flags`](Self::flags).
    #[inline]
    pub fn insert_flags(&mut self, flags: RateFlags) {
        self.flags |= flags.bits();
    }
}

/// The iceoryx2 payload type name of [`StrippedRate`] (its
/// `#[type_name]`, ICD §7): what every subscriber registers.
pub const STRIPPED_RATE_TYPE_NAME: &str = "StrippedRate";

/// Bits of [`StrippedRate::valid`]: bit i set = axis i converged and healthy.
pub mod valid_bits {
    /// The x axis.
    pub const X: u16 = 1 << 0;
    /// The y axis.
    pub const Y: u16 = 1 << 1;
    /// The z axis.
    pub const Z: u16 = 1 << 2;
    /// All three.
    pub const ALL: u16 = X | Y | Z;
}

/// Samples a restarted fusion publishes again before its predecessor's last
/// one (flag [`RateFlags::REPEAT`]): a killed publisher's samples that a
/// subscriber had not read yet vanish from its buffer with the publisher's
/// shared memory. 64 (32 ms at 2 kHz) covers a subscriber that lags the
/// supervisor by up to that much, and leaves room in a 256-sample buffer for
/// the backlog published with them (the periods while no fusion ran, ~100
/// samples): all 256 again would overflow that buffer and lose what they
/// were to save.
pub const REPUBLISH: u64 = 64;

/// A raw sample from the driver (internal, `rlg/raw`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdRaw")]
#[repr(C)]
pub struct RawMsg {
    /// Unwrapped sample index.
    pub seq: u64,
    /// Latch time, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Source time, s (recordings: their `t_s`).
    pub t_s: f64,
    /// Periods covered.
    pub span: u32,
    /// Periods missing before (pulses lost).
    pub missing: u32,
    /// RLG increments.
    pub rlg: [i32; 3],
    /// V/F increments.
    pub vf: [i32; 3],
    /// `rlg_types::SampleFlags` bits.
    pub flags: u16,
    /// Padding (zero).
    pub pad: [u8; 6],
}

impl RawMsg {
    /// From a source sample and its monotonic latch time.
    pub fn from_sample(s: &rlg_types::RawSample, t_ns: u64) -> Self {
        Self {
            seq: s.seq,
            t_ns,
            t_s: s.t_s,
            span: s.span,
            missing: s.missing,
            rlg: s.rlg,
            vf: s.vf,
            flags: s.flags.bits(),
            pad: [0; 6],
        }
    }

    /// Back to a source sample.
    pub fn sample(&self) -> rlg_types::RawSample {
        rlg_types::RawSample {
            seq: self.seq,
            t_s: self.t_s,
            span: self.span,
            missing: self.missing,
            rlg: self.rlg,
            vf: self.vf,
            flags: rlg_types::SampleFlags::from_bits_retain(self.flags),
        }
    }
}

/// One axis' stripped sample and estimator state (internal, `rlg/axis/{x,y,z}`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdAxisCounts")]
#[repr(C)]
pub struct AxisMsg {
    /// Sample index.
    pub seq: u64,
    /// Latch time, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Stripped increment, RLG counts (the estimator's `dtheta_counts`; its
    /// `dtheta_rad` is `dtheta_counts * rlg_pulse_rad`, the one product
    /// fusion makes when it writes `rlg/rate`).
    pub dtheta_counts: f64,
    /// Gain K, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag, rad.
    pub phase_rad: f64,
    /// V/F fit residual RMS, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude, counts.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude, counts.
    pub amp_rlg_counts: f64,
    /// Periods covered.
    pub span: u32,
    /// Axis 0, 1, 2.
    pub axis: u8,
    /// 0 warming, 1 converged, 2 degraded.
    pub state: u8,
    /// Reason code (`rlg_estimator::Reason` order).
    pub reason: u8,
    /// Converged and healthy.
    pub valid: u8,
    /// First sample after a (re)start.
    pub restarted: u8,
    /// Padding (zero).
    pub pad: [u8; 7],
}

/// One axis in a [`HealthMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdAxisHealth")]
#[repr(C)]
pub struct AxisHealth {
    /// Gain K, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag, rad.
    pub phase_rad: f64,
    /// V/F fit residual RMS, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude, counts per sample.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude, counts per sample.
    pub amp_rlg_counts: f64,
    /// Sample index of the axis' last message.
    pub last_seq: u64,
    /// 0 warming, 1 converged, 2 degraded.
    pub state: u8,
    /// Reason code (`rlg_estimator::Reason` order: ok, window-filling,
    /// settling, dither-lost, vf-lost, gain-out-of-range, frequency-at-limit,
    /// ill-conditioned, gap).
    pub reason: u8,
    /// Converged and healthy.
    pub valid: u8,
    /// Fusion strips this axis itself now (worker late or dead).
    pub stand_in: u8,
    /// `|integrity_pulses|` is above [`INTEGRITY_ALARM_PULSES`].
    pub integrity_alarm: u8,
    /// Padding (zero).
    pub pad: [u8; 3],
    /// Samples of this axis fusion stripped with frozen parameters, since it started.
    pub stand_in_samples: u64,
    /// Stripped minus trapped integrated angle at whole dither cycles, smoothed
    /// over 1 s, since its reference (NaN before), RLG pulses.
    pub integrity_pulses: f64,
    /// Largest `|integrity_pulses|` since the reference, RLG pulses.
    pub integrity_worst_pulses: f64,
    /// Dither cycles the integrity check has seen (stalls when dither or V/F stops).
    pub dither_cycles: u64,
}

/// `|stripped - trapped|` (RLG pulses) above which an axis' integrity alarm is raised.
pub const INTEGRITY_ALARM_PULSES: f64 = 3.0;

impl From<&AxisMsg> for AxisHealth {
    /// The health view of an axis' last message.
    fn from(m: &AxisMsg) -> Self {
        Self {
            k_gain: m.k_gain,
            bias_counts: m.bias_counts,
            freq_hz: m.freq_hz,
            phase_rad: m.phase_rad,
            residual_counts: m.residual_counts,
            amp_vf_counts: m.amp_vf_counts,
            amp_rlg_counts: m.amp_rlg_counts,
            last_seq: m.seq,
            state: m.state,
            reason: m.reason,
            valid: m.valid,
            ..Default::default()
        }
    }
}

/// The pipeline's health, published by fusion at ~10 Hz on `rlg/health`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdHealth")]
#[repr(C)]
pub struct HealthMsg {
    /// When it was made, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Last sample index published on `rlg/rate`.
    pub seq: u64,
    /// Messages published on `rlg/rate` since fusion started.
    pub published: u64,
    /// Of those, with an axis stood in for (late or dead worker).
    pub stand_ins: u64,
    /// Axis (re)starts seen.
    pub restarts: u64,
    /// Published message rate over the last period, Hz.
    pub rate_hz: f64,
    /// Latch-to-publish latency over the last period: p50, p99, max, us.
    pub latency_us: [f64; 3],
    /// Per axis x, y, z.
    pub axes: [AxisHealth; 3],
    /// The driver's source counters (its latest [`SourceHealth`]).
    pub source: SourceHealth,
    /// Raw samples fusion lost itself (its input buffer overflowed): their
    /// pulses are missing from `rlg/rate`.
    pub fusion_dropped: u64,
    /// Samples published with pulses missing before them (`GAP`).
    pub gap_samples: u64,
}

/// The driver's source counters (cumulative since the driver started),
/// published at ~10 Hz on `rlg/source` and carried in [`HealthMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdSourceHealth")]
#[repr(C)]
pub struct SourceHealth {
    /// When it was made, CLOCK_MONOTONIC ns (0: no driver seen).
    pub t_ns: u64,
    /// The counters.
    pub stats: rlg_types::SourceStats,
}

/// One stage process in a [`StagesMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdStageHealth")]
#[repr(C)]
pub struct StageHealth {
    /// CPU over the last period, % of one core.
    pub cpu_pct: f64,
    /// Resident memory, KiB.
    pub rss_kib: u64,
    /// Times the supervisor restarted it.
    pub restarts: u32,
    /// Process id (0: not running).
    pub pid: u32,
    /// Running now.
    pub up: u8,
    /// Padding (zero).
    pub pad: [u8; 7],
}

/// The supervisor's view of its stage processes, ~1 Hz on `rlg/stages`, in
/// the order of [`STAGE_NAMES`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdStages")]
#[repr(C)]
pub struct StagesMsg {
    /// When it was made, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// The supervisor's own CPU over the last period, % of one core.
    pub supervisor_cpu_pct: f64,
    /// Per stage.
    pub stages: [StageHealth; 5],
}

/// Stage names of [`StagesMsg::stages`], in order.
pub const STAGE_NAMES: [&str; 5] = [
    "fusion",
    "estimator-x",
    "estimator-y",
    "estimator-z",
    "driver",
];
