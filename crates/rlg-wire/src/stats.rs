//! Event counters of a sample source.
#![allow(unsafe_code)] // the ZeroCopySend derive (feature `iox2`) is an `unsafe impl`

#[cfg(feature = "iox2")]
use iceoryx2::prelude::ZeroCopySend;

/// Event counters of a source (all cumulative).
///
/// `repr(C)` of `u64`s: with the `iox2` feature it is an iceoryx2 payload
/// (rlgd's driver publishes it on `rlg/source`); with `serde` it serialises
/// as an object of its counters (rlgmon's JSON).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "iox2", derive(ZeroCopySend), type_name("RlgdSourceStats"))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[repr(C)]
pub struct SourceStats {
    /// Samples delivered.
    pub samples: u64,
    /// Samples flagged [`crate::sample_flags::GAP`] (pulses missing before them).
    pub gaps: u64,
    /// Sample periods whose pulses are missing (sum of `missing`).
    pub missing: u64,
    /// Samples covering `span > 1` periods (lost CAN frames).
    pub spans: u64,
    /// CAN frames seen (candump records / socket frames of any id).
    pub frames: u64,
    /// Frames whose partner never arrived.
    pub lost_frames: u64,
    /// Frames arriving after their sample was already resolved.
    pub late_frames: u64,
    /// Frames with an id not in the layout.
    pub unknown_ids: u64,
    /// Frames of a layout id with the wrong payload length.
    pub bad_dlc: u64,
    /// Remote and error frames (skipped).
    pub other_frames: u64,
    /// Duplicated frames (ignored).
    pub duplicates: u64,
    /// Frames that arrived after a frame of a newer sample (still paired).
    pub reordered: u64,
    /// Samples flagged [`crate::sample_flags::COUNTER_AMBIGUITY`].
    pub ambiguous: u64,
    /// Resynchronisations (sender restarted, `seq` went back).
    pub resyncs: u64,
    /// Malformed lines skipped in lenient mode.
    pub malformed_lines: u64,
    /// Frames dropped because the consumer fell behind (live sources).
    pub dropped_frames: u64,
}
