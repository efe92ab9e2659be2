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
    /// Samples flagged [`SampleFlags::GAP`](crate::SampleFlags::GAP) (pulses missing before them).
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
    /// Samples flagged [`SampleFlags::COUNTER_AMBIGUITY`](crate::SampleFlags::COUNTER_AMBIGUITY) (a gap
    /// too long to unwrap the counters, or an implausible increment).
    pub ambiguous: u64,
    /// Resynchronisations (sender restarted, `seq` went back).
    pub resyncs: u64,
    /// Malformed lines skipped in lenient mode.
    pub malformed_lines: u64,
    /// Frames dropped because the consumer fell behind (live sources).
    pub dropped_frames: u64,
    /// Samples with a counter increment beyond what the physical maximum
    /// rate allows over their span (a counter jump: also counted in
    /// `ambiguous`).
    pub implausible: u64,
}

impl SourceStats {
    /// Every counter with its field name, in declaration order (for
    /// summaries and reports).
    pub fn counters(&self) -> [(&'static str, u64); 17] {
        [
            ("samples", self.samples),
            ("gaps", self.gaps),
            ("missing", self.missing),
            ("spans", self.spans),
            ("frames", self.frames),
            ("lost_frames", self.lost_frames),
            ("late_frames", self.late_frames),
            ("unknown_ids", self.unknown_ids),
            ("bad_dlc", self.bad_dlc),
            ("other_frames", self.other_frames),
            ("duplicates", self.duplicates),
            ("reordered", self.reordered),
            ("ambiguous", self.ambiguous),
            ("resyncs", self.resyncs),
            ("malformed_lines", self.malformed_lines),
            ("dropped_frames", self.dropped_frames),
            ("implausible", self.implausible),
        ]
    }
}

/// `name value` for every non-zero counter, comma-separated (`samples 0`
/// when all are zero).
impl std::fmt::Display for SourceStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut first = true;
        for (name, v) in self.counters() {
            if v != 0 {
                if !first {
                    f.write_str(", ")?;
                }
                write!(f, "{name} {v}")?;
                first = false;
            }
        }
        if first {
            f.write_str("samples 0")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_lists_the_nonzero_counters_by_name() {
        assert_eq!(SourceStats::default().to_string(), "samples 0");
        let s = SourceStats {
            samples: 7,
            bad_dlc: 1,
            implausible: 2,
            ..Default::default()
        };
        assert_eq!(s.to_string(), "samples 7, bad_dlc 1, implausible 2");
        // every field is listed: the array covers the struct's size
        assert_eq!(s.counters().len() * 8, std::mem::size_of::<SourceStats>());
    }
}
