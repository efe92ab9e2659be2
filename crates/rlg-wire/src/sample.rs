//! The raw sample: one INS-rate latch of the three RLG and three V/F counters.

/// Bit flags of a [`RawSample`] (`RawSample::flags`).
pub mod sample_flags {
    /// Rows/samples are missing before this one (`RawSample::missing` > 0):
    /// their pulses are *not* in this sample (CSV semantics, ICD §3).
    pub const GAP: u16 = 1 << 0;
    /// A latched-counter source lost frames: this sample covers
    /// `span > 1` periods and carries all their pulses (ICD §6).
    pub const SPAN: u16 = 1 << 1;
    /// A counter increment across a gap was beyond +-32767 counts: the
    /// pulses of this sample are ambiguous modulo 2^16 (ICD §6).
    pub const COUNTER_AMBIGUITY: u16 = 1 << 2;
    /// The source re-synchronised (e.g. `seq` went backwards): the
    /// estimator should treat this as a fresh start of the phase model.
    pub const RESYNC: u16 = 1 << 3;
    /// Axis x's RLG counter in this sample is implausible: its increment
    /// exceeds `span` times the physical maximum per period (a corrupted or
    /// reset counter; [`RawSample::flag_implausible`]). Always set together
    /// with [`COUNTER_AMBIGUITY`]. The estimator predicts that counter's
    /// periods from its model instead of trusting it.
    pub const IMPLAUSIBLE_RLG_X: u16 = 1 << 4;
    /// Axis y's RLG counter is implausible (see [`IMPLAUSIBLE_RLG_X`]).
    pub const IMPLAUSIBLE_RLG_Y: u16 = 1 << 5;
    /// Axis z's RLG counter is implausible (see [`IMPLAUSIBLE_RLG_X`]).
    pub const IMPLAUSIBLE_RLG_Z: u16 = 1 << 6;
    /// Axis x's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`]).
    pub const IMPLAUSIBLE_VF_X: u16 = 1 << 7;
    /// Axis y's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`]).
    pub const IMPLAUSIBLE_VF_Y: u16 = 1 << 8;
    /// Axis z's V/F counter is implausible (see [`IMPLAUSIBLE_RLG_X`]).
    pub const IMPLAUSIBLE_VF_Z: u16 = 1 << 9;
    /// Any of the per-counter implausible bits.
    pub const IMPLAUSIBLE_ANY: u16 = IMPLAUSIBLE_RLG_X
        | IMPLAUSIBLE_RLG_Y
        | IMPLAUSIBLE_RLG_Z
        | IMPLAUSIBLE_VF_X
        | IMPLAUSIBLE_VF_Y
        | IMPLAUSIBLE_VF_Z;

    /// The implausible bit of axis `axis`' RLG counter (0, 1, 2; others: none).
    #[inline]
    pub const fn implausible_rlg(axis: usize) -> u16 {
        if axis < 3 {
            IMPLAUSIBLE_RLG_X << axis
        } else {
            0
        }
    }

    /// The implausible bit of axis `axis`' V/F counter (0, 1, 2; others: none).
    #[inline]
    pub const fn implausible_vf(axis: usize) -> u16 {
        if axis < 3 {
            IMPLAUSIBLE_VF_X << axis
        } else {
            0
        }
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
    /// [`sample_flags`] bits.
    pub flags: u16,
}

impl RawSample {
    /// Whether axis `axis`' (RLG, V/F) counts in this sample cannot be
    /// trusted: its per-counter [`sample_flags::implausible_rlg`] /
    /// [`sample_flags::implausible_vf`] bits, or both if the sample is a
    /// counter ambiguity without per-counter bits (a gap too long to
    /// unwrap: every counter).
    #[inline]
    pub fn untrusted(&self, axis: usize) -> (bool, bool) {
        use sample_flags::*;
        if self.flags & COUNTER_AMBIGUITY != 0 && self.flags & IMPLAUSIBLE_ANY == 0 {
            return (true, true);
        }
        (
            self.flags & implausible_rlg(axis) != 0,
            self.flags & implausible_vf(axis) != 0,
        )
    }

    /// The plausibility rule (ICD §6, `[can] max_rate_dps`): an axis whose
    /// RLG or V/F increment exceeds `span * max_counts_per_period` in
    /// magnitude moved faster than the gyro physically can; that counter's
    /// implausible bit and [`sample_flags::COUNTER_AMBIGUITY`] are set.
    /// Returns true if any counter was flagged.
    pub fn flag_implausible(&mut self, max_counts_per_period: u32) -> bool {
        let max = u64::from(self.span.max(1)).saturating_mul(u64::from(max_counts_per_period));
        let mut bits = 0;
        for a in 0..3 {
            if u64::from(self.rlg[a].unsigned_abs()) > max {
                bits |= sample_flags::implausible_rlg(a);
            }
            if u64::from(self.vf[a].unsigned_abs()) > max {
                bits |= sample_flags::implausible_vf(a);
            }
        }
        if bits != 0 {
            self.flags |= bits | sample_flags::COUNTER_AMBIGUITY;
        }
        bits != 0
    }

    /// Latches `later`, the next sample, onto this one: one sample covering
    /// both intervals, as latched counters deliver it after lost frames
    /// (ICD §6). Increments and `span` add up, `missing` too, `seq` and
    /// `t_s` are `later`'s, flags are or-ed and [`sample_flags::SPAN`] set.
    /// Keeps the invariant: if `later.seq == self.seq + later.missing +
    /// later.span`, the result follows this sample's predecessor as both did.
    /// An increment beyond `i32` saturates (it never wraps).
    pub fn latch(&mut self, later: &RawSample) {
        self.seq = later.seq;
        self.t_s = later.t_s;
        self.span += later.span;
        self.missing += later.missing;
        self.flags |= later.flags | sample_flags::SPAN;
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
