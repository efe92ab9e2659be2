//! rlgd's interface types, with no I/O and no codec: what every crate of
//! the pipeline exchanges (the contract is docs/icd.md; "ICD §N" below is
//! its section N).
//!
//! * [`RawSample`] ([`SampleFlags`]): one INS-rate latch of the three RLG
//!   and three V/F counter increments, as every source produces it and the
//!   estimator consumes it;
//! * [`StrippedRow`]: one stripped output row (ICD §4); [`RateFlags`]: the
//!   flags of its `rlg/rate` twin (ICD §7); [`TruthRow`]: one row of a
//!   simulation's truth;
//! * [`SourceStats`]: a source's event counters (an iceoryx2 payload with
//!   the `iox2` feature);
//! * [`Axis`]: x, y, z, the index of every `[T; 3]`;
//! * [`State`] / [`Reason`]: an axis estimator's state and why, with their
//!   stable wire codes.
//!
//! Features: `serde` (Serialize/Deserialize for the counters, flags, axes
//! and codes), `iox2` (`SourceStats` as an iceoryx2 payload). The codecs
//! (CSV, candump, DBC) are in `rlg-wire`.
//!
//! ```
//! use rlg_types::{Axis, RawSample, SampleFlags};
//!
//! let mut s = RawSample { seq: 7, span: 1, rlg: [40_000, 3, 0], ..Default::default() };
//! assert!(s.flag_implausible(10_000)); // 40 000 counts in one period: impossible
//! assert!(s.flags.contains(SampleFlags::IMPLAUSIBLE_RLG_X | SampleFlags::COUNTER_AMBIGUITY));
//! assert_eq!(s.untrusted(Axis::X), (true, false));
//! assert_eq!(s.untrusted(Axis::Y), (false, false));
//! ```
#![warn(missing_docs)]
#![deny(unsafe_code)]

mod axis;
mod health;
mod sample;
mod stats;

pub use axis::{Axis, UnknownAxis};
pub use health::{Reason, State};
pub use sample::{RateFlags, RawSample, SampleFlags, StrippedRow, TruthRow};
pub use stats::SourceStats;
