//! [`CounterAssembler`]: pairs RLG and V/F counter frames into samples and
//! turns latched counters into increments (ICD §6).

use rlg_types::{RawSample, SampleFlags};
use rlg_wire::{DecodedFrame, FrameError, FrameKind, FrameLayout};

use crate::SourceStats;

/// Slots of the pairing window (the reorder window is at most `SLOTS - 1`).
const SLOTS: usize = 16;
/// Capacity of the output queue; one push releases at most `SLOTS + 1` samples.
const OUT_CAP: usize = 2 * SLOTS;

/// Tuning of a [`CounterAssembler`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AssemblerConfig {
    /// Largest counter increment one sample period can physically carry
    /// (e.g. max rate / pulse weight / sample rate, dither included). A
    /// sample whose `span * max_counts_per_period` could exceed the signed
    /// half-range of a counter (32767 for 16 bits) gets
    /// [`SampleFlags::COUNTER_AMBIGUITY`].
    pub max_counts_per_period: u32,
    /// How many sample periods a sample waits for a missing partner frame
    /// while newer samples complete (frames reordered within this window
    /// are still paired). 0 = emit at once, never wait. Clamped to 15.
    pub reorder_window: u32,
    /// A frame whose `seq` lies more than this many periods behind the
    /// newest one means the sender restarted: once a complete pair at the
    /// new `seq` arrives the assembler resynchronises. Clamped to
    /// `[reorder_window + 1, 2^(seq_bits - 1)]`.
    pub resync_threshold: u32,
    /// Check every sample against the plausibility rule: an increment on
    /// any counter beyond `span * max_counts_per_period` (a counter jump
    /// beyond the physical maximum rate) is counted in `implausible`. A
    /// corrupted frame returns its counter to the truth with the next one,
    /// so such a sample is held and latched onto the next complete one
    /// (one sample covering both periods, exactly as if the frame had
    /// been lost: latched counters keep every pulse). If the latched pair
    /// is still implausible (a counter that reset or jumped for good), it
    /// is emitted with [`SampleFlags::COUNTER_AMBIGUITY`] and the
    /// per-counter implausible bits ([`RawSample::flag_implausible`]), counted in `ambiguous` too, and
    /// the estimator predicts those axes instead of trusting them.
    /// Off in [`new`](Self::new), for synthetic streams with arbitrary
    /// increments; rlgd turns it on.
    pub flag_implausible: bool,
}

impl AssemblerConfig {
    /// Defaults for a given `max_counts_per_period`: reorder window 4,
    /// resync threshold 1024 periods, implausible increments not flagged.
    pub fn new(max_counts_per_period: u32) -> Self {
        Self {
            max_counts_per_period,
            reorder_window: 4,
            resync_threshold: 1024,
            flag_implausible: false,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Half {
    t_s: f64,
    counters: [u32; 3],
    bits: [u8; 3],
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    used: bool,
    seq: u64,
    rlg: Option<Half>,
    vf: Option<Half>,
    /// Time of the later-arriving frame of the pair.
    t_s: f64,
    /// Already emitted / used as baseline.
    done: bool,
}

impl Slot {
    fn complete(&self) -> bool {
        self.rlg.is_some() && self.vf.is_some()
    }

    fn halves(&self) -> u64 {
        u64::from(self.rlg.is_some()) + u64::from(self.vf.is_some())
    }

    fn half_mut(&mut self, kind: FrameKind) -> &mut Option<Half> {
        match kind {
            FrameKind::Rlg => &mut self.rlg,
            FrameKind::Vf => &mut self.vf,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Baseline {
    seq: u64,
    rlg: Half,
    vf: Half,
}

/// Pending restart candidate: frames far behind the newest `seq`.
#[derive(Debug, Clone, Copy, Default)]
struct Candidate {
    raw: u32,
    slot: Slot,
}

/// Pairs `RLG_COUNTERS` / `VF_COUNTERS` frames by `seq` and emits
/// [`RawSample`]s of counter increments. Pure (no I/O), allocation-free,
/// shared by the candump and live SocketCAN sources.
///
/// * `seq` (wrapping, `seq_bits` wide) is unwrapped into `u64` starting
///   from the first frame's value.
/// * A sample's time is the timestamp of the later-arriving frame of its
///   pair.
/// * The first complete sample only sets the counter baseline; each later
///   one emits increments `(now - prev) mod 2^bits` read as signed, with
///   `span` = `seq` distance to the previous complete sample (`span > 1`:
///   [`SampleFlags::SPAN`]; latched counters keep every pulse).
/// * Duplicated frames are counted and ignored; frames reordered within
///   the reorder window are paired; a frame whose partner never arrives is
///   counted in `lost_frames`; `seq` going back further than the resync
///   threshold starts a new baseline, and the next sample carries
///   [`SampleFlags::RESYNC`] | [`SampleFlags::GAP`] with `missing` = the
///   periods whose pulses are unknown. The unwrapped `seq` stays monotonic
///   across a resync.
///
/// Feed frames with [`push`](Self::push) or [`push_can`](Self::push_can),
/// take samples with [`pop`](Self::pop), call [`finish`](Self::finish) at end
/// of input.
#[derive(Debug, Clone)]
pub struct CounterAssembler {
    layout: FrameLayout,
    cfg: AssemblerConfig,
    seq_bits: u8,
    seq_mask: u32,
    /// Newest (unwrapped, raw) seq seen.
    head: Option<(u64, u32)>,
    /// Lowest seq not yet resolved.
    next_emit: u64,
    slots: [Slot; SLOTS],
    baseline: Option<Baseline>,
    /// An implausible sample was held (its frames are not the baseline):
    /// the next complete sample latches onto it.
    held: Option<RawSample>,
    /// `missing` for the next emitted sample after a resync.
    resync_missing: Option<u64>,
    candidate: Option<Candidate>,
    out: [RawSample; OUT_CAP],
    out_head: usize,
    out_len: usize,
    stats: SourceStats,
}

impl CounterAssembler {
    /// Creates an assembler for frames of `layout`.
    pub fn new(layout: FrameLayout, cfg: AssemblerConfig) -> Self {
        let seq_bits = layout.seq_bits().clamp(1, 32);
        let half = 1u64 << (seq_bits - 1);
        let mut cfg = cfg;
        cfg.reorder_window = cfg.reorder_window.min(SLOTS as u32 - 1);
        let lo = u64::from(cfg.reorder_window) + 1;
        cfg.resync_threshold = u64::from(cfg.resync_threshold).clamp(lo.min(half), half) as u32;
        Self {
            layout,
            cfg,
            seq_bits,
            seq_mask: mask(seq_bits),
            head: None,
            next_emit: 0,
            slots: [Slot::default(); SLOTS],
            baseline: None,
            held: None,
            resync_missing: None,
            candidate: None,
            out: [RawSample::default(); OUT_CAP],
            out_head: 0,
            out_len: 0,
            stats: SourceStats::default(),
        }
    }

    /// The effective configuration (after clamping).
    pub fn config(&self) -> &AssemblerConfig {
        &self.cfg
    }

    /// The frame layout.
    pub fn layout(&self) -> &FrameLayout {
        &self.layout
    }

    /// Counters so far.
    pub fn stats(&self) -> &SourceStats {
        &self.stats
    }

    /// Counters, for the owning source to add line- or socket-level events.
    pub fn stats_mut(&mut self) -> &mut SourceStats {
        &mut self.stats
    }

    /// Decodes a raw CAN frame with the layout and pushes it; unknown ids
    /// and wrong payload lengths are counted and skipped.
    pub fn push_can(&mut self, t_s: f64, id: u32, data: &[u8]) {
        self.stats.frames += 1;
        match self.layout.decode(id, data) {
            Ok(Some(f)) => self.push_frame(t_s, &f),
            Ok(None) => self.stats.unknown_ids += 1,
            Err(FrameError::WrongDlc { .. }) => self.stats.bad_dlc += 1,
        }
    }

    /// Pushes one decoded frame received at `t_s`.
    pub fn push(&mut self, t_s: f64, frame: &DecodedFrame) {
        self.stats.frames += 1;
        self.push_frame(t_s, frame);
    }

    fn push_frame(&mut self, t_s: f64, f: &DecodedFrame) {
        let raw = f.seq & self.seq_mask;
        let half = Half {
            t_s,
            counters: f.counters,
            bits: f.bits.map(|b| b.min(32)),
        };
        let Some((head, head_raw)) = self.head else {
            self.head = Some((u64::from(raw), raw));
            self.next_emit = u64::from(raw);
            self.insert(u64::from(raw), f.kind, half);
            return;
        };
        let diff = self.signed_seq(raw.wrapping_sub(head_raw));
        if diff < 0 && diff.unsigned_abs() > u64::from(self.cfg.resync_threshold) {
            self.push_candidate(raw, f.kind, half);
            return;
        }
        if let Some(c) = self.candidate.take() {
            self.stats.lost_frames += c.slot.halves();
        }
        if diff > 0 {
            let s = head + diff as u64;
            let limit = s.saturating_sub(u64::from(self.cfg.reorder_window));
            self.resolve_until(limit);
            self.head = Some((s, raw));
            self.insert(s, f.kind, half);
        } else {
            match head.checked_sub(diff.unsigned_abs()) {
                Some(s) if s >= self.next_emit => {
                    if s < head {
                        self.stats.reordered += 1;
                    }
                    self.insert(s, f.kind, half);
                }
                Some(s) => self.late(s, f.kind),
                None => self.stats.late_frames += 1,
            }
        }
        self.drain_ready();
    }

    /// A frame for a sample already resolved: duplicate or too late.
    fn late(&mut self, s: u64, kind: FrameKind) {
        let slot = &mut self.slots[(s % SLOTS as u64) as usize];
        if slot.used && slot.seq == s && slot.half_mut(kind).is_some() {
            self.stats.duplicates += 1;
        } else {
            self.stats.late_frames += 1;
        }
    }

    fn insert(&mut self, s: u64, kind: FrameKind, half: Half) {
        let slot = &mut self.slots[(s % SLOTS as u64) as usize];
        if !slot.used || slot.seq != s {
            *slot = Slot {
                used: true,
                seq: s,
                ..Slot::default()
            };
        }
        let h = slot.half_mut(kind);
        if h.is_some() {
            self.stats.duplicates += 1;
            return;
        }
        *h = Some(half);
        if slot.complete() {
            slot.t_s = half.t_s;
        }
    }

    /// Emits complete samples from `next_emit` on, in order.
    fn drain_ready(&mut self) {
        while let Some((head, _)) = self.head {
            if self.next_emit > head {
                break;
            }
            let i = (self.next_emit % SLOTS as u64) as usize;
            let slot = self.slots[i];
            if !(slot.used && slot.seq == self.next_emit && slot.complete()) {
                break;
            }
            self.slots[i].done = true;
            self.emit(&slot);
            self.next_emit += 1;
        }
    }

    /// Resolves every seq below `limit`: emits complete samples, counts
    /// partial ones as lost frames.
    fn resolve_until(&mut self, limit: u64) {
        // Used slots lie in [next_emit, head]; jump over empty stretches.
        let end = limit.min(self.next_emit.saturating_add(SLOTS as u64));
        while self.next_emit < end {
            let i = (self.next_emit % SLOTS as u64) as usize;
            let slot = self.slots[i];
            if slot.used && slot.seq == self.next_emit && !slot.done {
                if slot.complete() {
                    self.slots[i].done = true;
                    self.emit(&slot);
                } else {
                    self.stats.lost_frames += slot.halves();
                    self.slots[i].done = true;
                }
            }
            self.next_emit += 1;
        }
        self.next_emit = self.next_emit.max(limit);
    }

    fn push_candidate(&mut self, raw: u32, kind: FrameKind, half: Half) {
        let mut c = match self.candidate.take() {
            Some(c) if c.raw == raw => c,
            Some(c) => {
                self.stats.lost_frames += c.slot.halves();
                Candidate {
                    raw,
                    slot: Slot {
                        used: true,
                        ..Slot::default()
                    },
                }
            }
            None => Candidate {
                raw,
                slot: Slot {
                    used: true,
                    ..Slot::default()
                },
            },
        };
        let h = c.slot.half_mut(kind);
        if h.is_some() {
            self.stats.duplicates += 1;
        } else {
            *h = Some(half);
        }
        if !c.slot.complete() {
            self.candidate = Some(c);
            return;
        }
        c.slot.t_s = half.t_s;
        // Restart: flush what is pending, then take the pair as new baseline.
        let head = self.head.map_or(0, |h| h.0);
        self.resolve_until(head.saturating_add(1));
        let new_seq = head.saturating_add(1);
        self.stats.resyncs += 1;
        // periods since the last emitted sample: a resync before any sample
        // came out of the previous one carries that one's missing periods
        let carried = self.resync_missing.take().unwrap_or(0);
        self.resync_missing = self
            .baseline
            .map(|b| carried.saturating_add(new_seq - b.seq.min(new_seq)));
        // a held sample's periods are among the missing ones now
        self.held = None;
        c.slot.seq = new_seq;
        c.slot.done = true;
        if let (Some(rlg), Some(vf)) = (c.slot.rlg, c.slot.vf) {
            self.baseline = Some(Baseline {
                seq: new_seq,
                rlg,
                vf,
            });
        }
        self.head = Some((new_seq, raw));
        self.next_emit = new_seq.saturating_add(1);
        self.slots[(new_seq % SLOTS as u64) as usize] = c.slot;
    }

    /// End of input: emits every complete pending sample; partial ones
    /// count as lost frames.
    pub fn finish(&mut self) {
        if let Some(c) = self.candidate.take() {
            self.stats.lost_frames += c.slot.halves();
        }
        if let Some((head, _)) = self.head {
            self.resolve_until(head.saturating_add(1));
        }
        if let Some(h) = self.held.take() {
            // no later frame came to correct it: pass it on, flagged
            self.stats.ambiguous += 1;
            self.stats.samples += 1;
            if h.span > 1 {
                self.stats.spans += 1;
            }
            self.push_out(h);
        }
    }

    /// Takes the next assembled sample.
    pub fn pop(&mut self) -> Option<RawSample> {
        if self.out_len == 0 {
            return None;
        }
        let s = self.out[self.out_head];
        self.out_head = (self.out_head + 1) % OUT_CAP;
        self.out_len -= 1;
        Some(s)
    }

    /// Number of samples waiting in [`pop`](Self::pop).
    pub fn pending(&self) -> usize {
        self.out_len
    }

    fn emit(&mut self, slot: &Slot) {
        let (Some(rlg), Some(vf)) = (slot.rlg, slot.vf) else {
            return;
        };
        let now = Baseline {
            seq: slot.seq,
            rlg,
            vf,
        };
        let Some(prev) = self.baseline.replace(now) else {
            return;
        };
        let span64 = slot.seq.saturating_sub(prev.seq).max(1);
        let span = u32::try_from(span64).unwrap_or(u32::MAX);
        let mut flags = SampleFlags::empty();
        if span64 > 1 {
            flags |= SampleFlags::SPAN;
        }
        let mut min_bits = 32u8;
        let mut inc = |a: &Half, b: &Half| -> [i32; 3] {
            min_bits = a.bits.iter().fold(min_bits, |m, &b| m.min(b));
            std::array::from_fn(|k| wrap_diff(a.counters[k], b.counters[k], a.bits[k]))
        };
        let rlg_inc = inc(&now.rlg, &prev.rlg);
        let vf_inc = inc(&now.vf, &prev.vf);
        let half_range = if min_bits == 0 {
            0
        } else {
            (1u64 << (min_bits - 1)) - 1
        };
        let max_inc = span64.saturating_mul(u64::from(self.cfg.max_counts_per_period));
        let mut probe = RawSample {
            span,
            rlg: rlg_inc,
            vf: vf_inc,
            ..RawSample::default()
        };
        let held = self.held.take().is_some();
        if max_inc > half_range {
            flags |= SampleFlags::COUNTER_AMBIGUITY;
            self.stats.ambiguous += 1;
        } else if self.cfg.flag_implausible
            && probe.flag_implausible(self.cfg.max_counts_per_period)
        {
            if !held {
                // a corrupted frame: wait for the next one, which returns
                // the counter; keep the old baseline
                self.stats.implausible += 1;
                self.baseline = Some(prev);
                probe.seq = slot.seq;
                probe.t_s = slot.t_s;
                probe.flags |= flags;
                self.held = Some(probe);
                return;
            }
            flags |= probe.flags;
            self.stats.ambiguous += 1;
        }
        let mut missing = 0u32;
        if let Some(m) = self.resync_missing.take() {
            flags |= SampleFlags::RESYNC;
            missing = u32::try_from(m).unwrap_or(u32::MAX);
            if missing > 0 {
                flags |= SampleFlags::GAP;
                self.stats.gaps += 1;
                self.stats.missing += u64::from(missing);
            }
        }
        if span64 > 1 {
            self.stats.spans += 1;
        }
        let sample = RawSample {
            seq: slot.seq,
            t_s: slot.t_s,
            span,
            missing,
            rlg: rlg_inc,
            vf: vf_inc,
            flags,
        };
        self.stats.samples += 1;
        self.push_out(sample);
    }

    fn push_out(&mut self, sample: RawSample) {
        if self.out_len == OUT_CAP {
            // Cannot happen with SLOTS-bounded releases; keep the newest.
            self.out_head = (self.out_head + 1) % OUT_CAP;
            self.out_len -= 1;
        }
        let tail = (self.out_head + self.out_len) % OUT_CAP;
        self.out[tail] = sample;
        self.out_len += 1;
    }

    /// `v` (a `seq_bits`-wide difference) read as signed.
    fn signed_seq(&self, v: u32) -> i64 {
        let v = u64::from(v & self.seq_mask);
        let bits = self.seq_bits;
        if v >> (bits - 1) != 0 {
            v as i64 - (1i64 << bits)
        } else {
            v as i64
        }
    }
}

fn mask(bits: u8) -> u32 {
    if bits >= 32 {
        u32::MAX
    } else {
        (1u32 << bits) - 1
    }
}

/// `(now - prev) mod 2^bits` read as a signed `bits`-wide number.
fn wrap_diff(now: u32, prev: u32, bits: u8) -> i32 {
    if bits == 0 {
        return 0;
    }
    let bits = bits.min(32);
    let d = u64::from(now.wrapping_sub(prev) & mask(bits));
    let v = if d >> (bits - 1) != 0 {
        d as i64 - (1i64 << bits)
    } else {
        d as i64
    };
    v as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_pair(a: &mut CounterAssembler, seq: u32, rlg: [u32; 3], vf: [u32; 3]) {
        let layout = *a.layout();
        for (kind, c) in [(FrameKind::Rlg, rlg), (FrameKind::Vf, vf)] {
            let e = layout.encode(kind, seq, c);
            a.push_can(f64::from(seq) * 1e-3, e.id, e.data());
        }
    }

    #[test]
    fn a_counter_jump_beyond_the_physical_maximum_is_flagged_once() {
        let mut cfg = AssemblerConfig::new(100);
        cfg.flag_implausible = true;
        let mut sut = CounterAssembler::new(FrameLayout::default_layout(), cfg);
        // 90 counts per period: plausible; then the x RLG counter jumps by
        // 5000 and stays offset; then a 3-period gap carrying 250 counts
        let mut c = 1000u32;
        for seq in 0..6u32 {
            let jump = if seq >= 3 { 5000 } else { 0 };
            sample_pair(&mut sut, seq, [c + jump, c, c], [c, c, c]);
            c += 90;
        }
        sample_pair(&mut sut, 8, [c + 5000 + 160, c + 160, c], [c, c, c]);
        sut.finish();
        let out: Vec<RawSample> = std::iter::from_fn(|| sut.pop()).collect();
        let flags: Vec<(u64, SampleFlags)> = out.iter().map(|s| (s.seq, s.flags)).collect();
        // seq 3 is held for a returning counter; latched onto seq 4 it is
        // still 5180 counts in two periods: flagged, x only
        assert_eq!(
            flags,
            [
                (1, SampleFlags::empty()),
                (2, SampleFlags::empty()),
                (
                    4,
                    SampleFlags::SPAN
                        | SampleFlags::COUNTER_AMBIGUITY
                        | SampleFlags::IMPLAUSIBLE_RLG_X
                ),
                (5, SampleFlags::empty()),
                (8, SampleFlags::SPAN)
            ]
        );
        assert_eq!(out[2].rlg[0], 5180, "the increments are passed on");
        assert_eq!(out[2].span, 2);
        assert_eq!(out[4].rlg[0], 250);
        let st = sut.stats();
        assert_eq!((st.implausible, st.ambiguous, st.spans), (1, 1, 2));
        // off by default
        let mut sut =
            CounterAssembler::new(FrameLayout::default_layout(), AssemblerConfig::new(100));
        sample_pair(&mut sut, 0, [0; 3], [0; 3]);
        sample_pair(&mut sut, 1, [5000, 0, 0], [0; 3]);
        assert_eq!(sut.pop().map(|s| s.flags), Some(SampleFlags::empty()));
        assert_eq!(sut.stats().implausible, 0);
    }

    #[test]
    fn a_corrupted_frame_is_latched_onto_the_next_and_loses_nothing() {
        let mut cfg = AssemblerConfig::new(100);
        cfg.flag_implausible = true;
        let mut sut = CounterAssembler::new(FrameLayout::default_layout(), cfg);
        // bit 12 of the V/F y counter flipped in the frame of seq 3 only
        let mut c = 1000u32;
        for seq in 0..7u32 {
            let flip = if seq == 3 { 1 << 12 } else { 0 };
            sample_pair(&mut sut, seq, [c; 3], [c, c ^ flip, c]);
            c += 90;
        }
        sut.finish();
        let out: Vec<RawSample> = std::iter::from_fn(|| sut.pop()).collect();
        let got: Vec<(u64, u32, SampleFlags, i32)> = out
            .iter()
            .map(|s| (s.seq, s.span, s.flags, s.vf[1]))
            .collect();
        assert_eq!(
            got,
            [
                (1, 1, SampleFlags::empty(), 90),
                (2, 1, SampleFlags::empty(), 90),
                (4, 2, SampleFlags::SPAN, 180),
                (5, 1, SampleFlags::empty(), 90),
                (6, 1, SampleFlags::empty(), 90)
            ]
        );
        let st = sut.stats();
        assert_eq!((st.implausible, st.ambiguous, st.spans), (1, 0, 1));
    }

    #[test]
    fn a_held_sample_at_the_end_of_input_is_passed_on_flagged() {
        let mut cfg = AssemblerConfig::new(100);
        cfg.flag_implausible = true;
        let mut sut = CounterAssembler::new(FrameLayout::default_layout(), cfg);
        sample_pair(&mut sut, 0, [0; 3], [0; 3]);
        sample_pair(&mut sut, 1, [10; 3], [10; 3]);
        sample_pair(&mut sut, 2, [10; 3], [10, 10, 9000]);
        sut.finish();
        let out: Vec<RawSample> = std::iter::from_fn(|| sut.pop()).collect();
        assert_eq!(out.len(), 2);
        assert_eq!(
            out[1].flags,
            SampleFlags::COUNTER_AMBIGUITY | SampleFlags::IMPLAUSIBLE_VF_Z
        );
        assert_eq!(out[1].vf[2], 8990);
    }

    /// Found by `fuzz/run.sh` (target `frames`): a second resync before
    /// any sample of the first came out dropped the first one's missing
    /// periods, breaking `seq == prev.seq + missing + span`.
    #[test]
    fn two_resyncs_without_a_sample_between_carry_every_missing_period() {
        let mut sut =
            CounterAssembler::new(FrameLayout::default_layout(), AssemblerConfig::new(1000));
        let c = [1000, 2000, 3000];
        sample_pair(&mut sut, 0, c, c);
        sample_pair(&mut sut, 1, c, c);
        let layout = *sut.layout();
        // a lone frame far ahead, then the sender restarts at seq 7 ...
        let e = layout.encode(FrameKind::Rlg, 3090, c);
        sut.push_can(0.1, e.id, e.data());
        sample_pair(&mut sut, 7, c, c);
        // ... runs ahead again and restarts again at seq 1, before any sample
        let e = layout.encode(FrameKind::Rlg, 2170, c);
        sut.push_can(0.2, e.id, e.data());
        sample_pair(&mut sut, 1, c, c);
        sample_pair(&mut sut, 2, c, c);
        sut.finish();
        let out: Vec<RawSample> = std::iter::from_fn(|| sut.pop()).collect();
        assert_eq!(out.len(), 2, "{out:?}");
        let (a, b) = (out[0], out[1]);
        assert_eq!(a.seq, 1);
        assert_eq!(
            b.seq,
            a.seq + u64::from(b.missing) + u64::from(b.span),
            "{b:?}"
        );
        assert_eq!(b.flags, SampleFlags::RESYNC | SampleFlags::GAP);
        let st = sut.stats();
        assert_eq!(
            (st.resyncs, st.gaps, st.missing),
            (2, 1, u64::from(b.missing))
        );
    }

    #[test]
    fn wrap_diff_edges() {
        assert_eq!(wrap_diff(1, 0xFFFF, 16), 2);
        assert_eq!(wrap_diff(0xFFFF, 1, 16), -2);
        assert_eq!(wrap_diff(0x8000, 0, 16), -32768);
        assert_eq!(wrap_diff(0x7FFF, 0, 16), 32767);
        assert_eq!(wrap_diff(0, u32::MAX, 32), 1);
        assert_eq!(wrap_diff(0x8000_0000, 0, 32), i32::MIN);
        assert_eq!(wrap_diff(5, 3, 0), 0);
    }
}
