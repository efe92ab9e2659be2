//! The raw sample: one INS-rate latch of the three RLG and three V/F counters.

use crate::Axis;

bitflags::bitflags! {
    /// Flags of a [`RawSample`] (`RawSample::flags`); bit values are the
    /// ICD's (§3, §6) and rlgd's extensions (docs/icd.md, Extensions).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
    pub struct SampleFlags: u16 {
        /// Rows/samples are missing before this one (`RawSample::missing` > 0):
        /// their pulses are *not* in this sample (CSV semantics, ICD §3).
        const GAP = 1 << 0;
        /// A latched-counter source lost frames: this sample covers
        /// `span > 1` periods and carries all their pulses (ICD §6).
        const SPAN = 1 << 1;
        /// A counter increment across a gap was beyond +-32767 counts: the
        /// pulses of this sample are ambiguous modulo 2^16 (ICD §6).
        const COUNTER_AMBIGUITY = 1 << 2;
        /// The source re-synchronised (e.g. `seq` went backwards): the
        /// estimator should treat this as a fresh start of the phase model.
        const RESYNC = 1 << 3;
        /// Axis x's RLG counter in this sample is implausible: its increment
        /// exceeds `span` times the physical maximum per period (a corrupted or
        /// reset counter; [`RawSample::flag_implausible`]). Always set together
        /// with [`COUNTER_AMBIGUITY`](Self::COUNTER_AMBIGUITY). The estimator
        /// predicts that counter's periods from its model instead of trusting it.
        const IMPLAUSIBLE_RLG_X = 1 << 4;
        /// Axis y's RLG counter is implausible (see [`IMPLAUSIBLE_RLG_X`](Self::IMPLAUSIBLE_RLG_X)).
        const IMPLAUSIBLE_RLG_Y = 1 << 5;
        /// Axis z's RLG counter is implausible (see [`IMPLAUSIBLE_RLG_X`](Self::IMPLAUSIBLE_RLG_X)).
        const IMPLAUSIBLE_RLG_Z = 1 << 6;
        /// Axis x's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`](Self::IMPLAUSIBLE_RLG_X)).
        const IMPLAUSIBLE_VF_X = 1 << 7;
        /// Axis y's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`](Self::IMPLAUSIBLE_RLG_X)).
        const IMPLAUSIBLE_VF_Y = 1 << 8;
        /// Axis z's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`](Self::IMPLAUSIBLE_RLG_X)).
        const IMPLAUSIBLE_VF_Z = 1 << 9;
        /// Any of the per-counter implausible bits.
        const IMPLAUSIBLE_ANY = Self::IMPLAUSIBLE_RLG_X.bits()
            | Self::IMPLAUSIBLE_RLG_Y.bits()
            | Self::IMPLAUSIBLE_RLG_Z.bits()
            | Self::IMPLAUSIBLE_VF_X.bits()
            | Self::IMPLAUSIBLE_VF_Y.bits()
            | Self::IMPLAUSIBLE_VF_Z.bits();
    }
}

bitflags::bitflags! {
    /// Flags of a stripped rate message (`rlg_ipc::StrippedRate::flags`, a
    /// `u16` on the wire): bit 0 from ICD §7, the rest rlgd's (docs/icd.md
    /// §8.3). The bit values are the wire's and those of `RLG_RATE_FLAG_*`
    /// in `include/rlg_rate.h` and of the Python client: they never change.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
    pub struct RateFlags: u16 {
        /// An axis estimator (re)started.
        const RESTARTED = 1 << 0;
        /// An axis was stripped by fusion with frozen parameters (its
        /// worker was late or dead).
        const STAND_IN = 1 << 1;
        /// Pulses of earlier samples are missing (a CSV gap or a resync).
        const GAP = 1 << 2;
        /// A counter increment was ambiguous (CAN gap too long).
        const AMBIGUOUS = 1 << 3;
        /// Republished by a restarted fusion: this `seq` was published
        /// before, with the same increments (the predecessor's last
        /// `rlg_ipc::REPUBLISH` samples, which a subscriber that had not
        /// read them lost with the dead publisher's memory). Sum it only if
        /// this `seq` was never received; never a reset.
        const REPEAT = 1 << 4;
    }
}

impl SampleFlags {
    /// The implausible bit of `axis`' RLG counter.
    #[inline]
    pub const fn implausible_rlg(axis: Axis) -> Self {
        Self::from_bits_retain(Self::IMPLAUSIBLE_RLG_X.bits() << axis.index())
    }

    /// The implausible bit of `axis`' V/F counter.
    #[inline]
    pub const fn implausible_vf(axis: Axis) -> Self {
        Self::from_bits_retain(Self::IMPLAUSIBLE_VF_X.bits() << axis.index())
    }
}

/// One raw sample of all three axes, as produced by every source (CSV, candump,
/// SocketCAN, simulator) and consumed by the estimator.
///
/// Conventions (ICD §3, §6):
/// * `seq` is the unwrapped sample index at the *end* of the interval,
///   +1 per sample period.
/// * `rlg`, `vf` are signed pulse increments accumulated during the interval.
/// * `span` is the number of sample periods whose pulses this sample carries
///   (1 normally; more after lost CAN frames, where latched counters keep
///   every pulse).
/// * `missing` is the number of sample periods before this one whose pulses
///   are **not** carried anywhere (CSV rows missing after a `seq` jump).
///   Invariant: `seq == prev.seq + missing + span` for consecutive samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RawSample {
    /// Sample index at the end of the interval.
    pub seq: u64,
    /// Latch time at the end of the interval, seconds (source clock).
    pub t_s: f64,
    /// Sample periods covered by the increments (>= 1).
    pub span: u32,
    /// Sample periods before this sample whose pulses are lost.
    pub missing: u32,
    /// RLG pulse increments, axes x, y, z.
    pub rlg: [i32; 3],
    /// V/F pulse increments, axes x, y, z.
    pub vf: [i32; 3],
    /// What is special about this sample.
    pub flags: SampleFlags,
}

impl RawSample {
    /// Whether axis `axis`' (RLG, V/F) counts in this sample cannot be
    /// trusted: its per-counter [`SampleFlags::implausible_rlg`] /
    /// [`SampleFlags::implausible_vf`] bits, or both if the sample is a
    /// counter ambiguity without per-counter bits (a gap too long to
    /// unwrap: every counter).
    #[inline]
    pub fn untrusted(&self, axis: Axis) -> (bool, bool) {
        if self.flags.contains(SampleFlags::COUNTER_AMBIGUITY)
            && !self.flags.intersects(SampleFlags::IMPLAUSIBLE_ANY)
        {
            return (true, true);
        }
        (
            self.flags.contains(SampleFlags::implausible_rlg(axis)),
            self.flags.contains(SampleFlags::implausible_vf(axis)),
        )
    }

    /// The plausibility rule (ICD §6, `[can] max_rate_dps`): an axis whose
    /// RLG or V/F increment exceeds `span * max_counts_per_period` in
    /// magnitude moved faster than the gyro physically can; that counter's
    /// implausible bit and [`SampleFlags::COUNTER_AMBIGUITY`] are set.
    /// Returns true if any counter was flagged.
    pub fn flag_implausible(&mut self, max_counts_per_period: u32) -> bool {
        let max = u64::from(self.span.max(1)).saturating_mul(u64::from(max_counts_per_period));
        let mut bits = SampleFlags::empty();
        for a in Axis::ALL {
            if u64::from(self.rlg[a.index()].unsigned_abs()) > max {
                bits |= SampleFlags::implausible_rlg(a);
            }
            if u64::from(self.vf[a.index()].unsigned_abs()) > max {
                bits |= SampleFlags::implausible_vf(a);
            }
        }
        if !bits.is_empty() {
            self.flags |= bits | SampleFlags::COUNTER_AMBIGUITY;
        }
        !bits.is_empty()
    }

    /// Latches `later`, the next sample, onto this one: one sample covering
    /// both intervals, as latched counters deliver it after lost frames
    /// (ICD §6). Increments and `span` add up, `missing` too, `seq` and
    /// `t_s` are `later`'s, flags are or-ed and [`SampleFlags::SPAN`] set.
    /// Keeps the invariant: if `later.seq == self.seq + later.missing +
    /// later.span`, the result follows this sample's predecessor as both did.
    /// An increment beyond `i32` saturates (it never wraps).
    pub fn latch(&mut self, later: &RawSample) {
        self.seq = later.seq;
        self.t_s = later.t_s;
        self.span += later.span;
        self.missing += later.missing;
        self.flags |= later.flags | SampleFlags::SPAN;
        for a in 0..3 {
            self.rlg[a] = self.rlg[a].saturating_add(later.rlg[a]);
            self.vf[a] = self.vf[a].saturating_add(later.vf[a]);
        }
    }
}

/// One stripped output row (ICD §4), the offline twin of the `rlg/rate`
/// message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrippedRow {
    /// Sample index at the end of the interval.
    pub seq: u64,
    /// Latch time at the end of the interval, seconds.
    pub t_s: f64,
    /// Stripped angle increment, rad, per axis.
    pub dtheta_rad: [f64; 3],
    /// Bit i: axis i converged and healthy.
    pub valid: u8,
}

/// One row of a simulator's `truth.csv` (`rlg_wire::TRUTH_HEADER`), per
/// axis x, y, z: what the stripped output should reproduce.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthRow {
    /// Sample index.
    pub seq: u64,
    /// Latch time, s.
    pub t_s: f64,
    /// Case angle since t = 0, rad.
    pub theta_rad: [f64; 3],
    /// True gain K, RLG counts per V/F count.
    pub k: [f64; 3],
    /// True V/F bias of the interval, V/F counts.
    pub bias_counts: [f64; 3],
    /// True dither frequency, Hz.
    pub dither_hz: [f64; 3],
    /// True V/F phase lag, rad.
    pub lag_rad: [f64; 3],
}
