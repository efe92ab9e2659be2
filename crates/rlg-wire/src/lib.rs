//! The codecs of rlgd's interface types (`rlg-types`): the files and frames
//! they travel in, with no logic beyond encoding.
//!
//! * [`FrameLayout`] ([`dbc`]): the CAN frame layout of `RLG_COUNTERS` /
//!   `VF_COUNTERS` read from a DBC file (default: embedded
//!   `config/rlg.dbc`), decoding to [`DecodedFrame`] and encoding to
//!   [`EncodedFrame`].
//! * [`CandumpReader`] / [`CandumpWriter`] ([`candump`]): `candump -l` logs.
//! * [`RawCsvReader`] / [`RawCsvWriter`] ([`raw_csv`], ICD §3) and
//!   [`StrippedCsvWriter`] / [`StrippedCsvReader`] ([`stripped_csv`], ICD §4).
//! * [`TruthReader`] / [`truth_line`] ([`truth_csv`]): a simulation's
//!   `truth.csv`.
//!
//! Every reader reports malformed input as an error naming the line (and
//! column or key) and never panics on input.
//!
//! ```
//! use rlg_wire::{CandumpReader, FrameKind, FrameLayout, RawCsvReader};
//!
//! let layout = FrameLayout::default_layout();
//! let log = "(1700000000.000500) can0 100#0100760012000C00\n";
//! let rec = CandumpReader::new(log.as_bytes()).next().unwrap().unwrap();
//! let frame = layout.decode(rec.id, rec.data()).unwrap().unwrap();
//! assert_eq!((frame.kind, frame.seq, frame.counters), (FrameKind::Rlg, 1, [0x76, 0x12, 0x0C]));
//!
//! let csv = "seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n0,0.0005,118,-37,12,117,-36,12\n";
//! let s = RawCsvReader::new(csv.as_bytes()).unwrap().next().unwrap().unwrap();
//! assert_eq!((s.seq, s.rlg, s.vf), (0, [118, -37, 12], [117, -36, 12]));
//! ```
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod candump;
mod csv_util;
pub mod dbc;
pub mod raw_csv;
pub mod stripped_csv;
pub mod truth_csv;

pub use candump::{
    CandumpError, CandumpReader, CandumpRecord, CandumpWriteError, CandumpWriter, RecordFrame,
};
pub use csv_util::{CsvError, CsvWriteError};
pub use dbc::{
    DbcError, DecodedFrame, EncodedFrame, FrameError, FrameKind, FrameLayout, MessageLayout,
    SignalLayout, SignalOrder, CAN_EFF_FLAG, DEFAULT_DBC,
};
pub use raw_csv::{RawCsvReader, RawCsvWriter, RAW_COLUMNS};
pub use stripped_csv::{StrippedCsvReader, StrippedCsvWriter, StrippedRecord, STRIPPED_COLUMNS};
pub use truth_csv::{truth_line, TruthError, TruthReader, TRUTH_HEADER};
