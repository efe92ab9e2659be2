//! rlgd sample sources: everything that turns recordings, the live bus and
//! the simulated gyro into a stream of [`RawSample`]s, with no estimation
//! and no pacing (when a sample is published is the caller's: the daemon's
//! driver runs one loop over any [`SampleSource`]).
//!
//! * [`SampleSource`]: the trait every source implements, with
//!   [`SourceStats`] counters.
//! * [`CsvSource`]: raw sample CSV (ICD §3) via [`rlg_wire::RawCsvReader`].
//! * [`CandumpSource`]: `candump -l` logs (ICD §6) via
//!   [`rlg_wire::CandumpReader`], [`rlg_wire::FrameLayout::decode`] and
//!   [`CounterAssembler`].
//! * [`SocketCanSource`]: live SocketCAN bus (ICD §6), receive thread +
//!   [`CounterAssembler`].
//! * [`SimSource`]: the simulated gyro ([`gyro_sim::Simulator`]) on a
//!   [`SimTimebase`], resumable after a restart (the periods latched while
//!   no driver ran come out as one sample covering them).
//! * [`CounterAssembler`]: pure frame pairing and counter unwrapping,
//!   shared with the live SocketCAN source.
//!
//! ```
//! use rlg_source::{AssemblerConfig, CandumpSource, SampleSource};
//! use rlg_wire::FrameLayout;
//!
//! let log = "(1.000000) can0 100#0000000000000000\n(1.000000) can0 101#0000000000000000\n\
//!            (1.000500) can0 100#0100760012000C00\n(1.000500) can0 101#0100750012000C00\n";
//! let mut src = CandumpSource::new(log.as_bytes(), "demo.log", FrameLayout::default_layout(),
//!                                  AssemblerConfig::new(400), false);
//! let s = src.next_sample().unwrap().unwrap(); // the first pair only set the baseline
//! assert_eq!((s.seq, s.span, s.rlg, s.vf), (1, 1, [0x76, 0x12, 0x0C], [0x75, 0x12, 0x0C]));
//! assert!(src.next_sample().is_none());
//! ```
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod assembler;
mod recording;
mod sim;
pub mod socketcan;
mod sources;

pub use assembler::{AssemblerConfig, CounterAssembler};
pub use recording::{checked_assembler, open_recording, InputFormat, OpenError, RecordingOptions};
pub use rlg_types::{RawSample, SourceStats};
pub use sim::{SimSource, SimTimebase};
pub use socketcan::SocketCanSource;
pub use sources::{CandumpSource, CsvSource};

use thiserror::Error;

/// Error of a sample source. The message names the input; the error it
/// wraps (its `source()`, naming the line) is not repeated in it, so that a
/// printed chain says each fact once.
#[derive(Debug, Error)]
pub enum SourceError {
    /// The input could not be opened.
    #[error("{name}: cannot open")]
    Open {
        /// Input name (file path).
        name: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Malformed raw CSV.
    #[error("{name}")]
    Csv {
        /// Input name (file path).
        name: String,
        /// The error, naming line and column.
        source: rlg_wire::CsvError,
    },
    /// Malformed candump log.
    #[error("{name}")]
    Candump {
        /// Input name (file path).
        name: String,
        /// The error, naming the line.
        source: rlg_wire::CandumpError,
    },
    /// SocketCAN interface error (open, or a fatal receive error).
    #[error("CAN interface {iface}: {reason}")]
    Can {
        /// Interface name (e.g. `can0`).
        iface: String,
        /// What failed.
        reason: String,
    },
}

/// A source of raw samples (file, bus or simulator).
pub trait SampleSource {
    /// The next sample; `None` at end of input (and after a fatal error).
    fn next_sample(&mut self) -> Option<Result<RawSample, SourceError>>;

    /// Counters so far.
    fn stats(&self) -> &SourceStats;
}
