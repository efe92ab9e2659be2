//! Opening a recording: a raw CSV (ICD §3) or a candump log (ICD §6) as a
//! [`SampleSource`], with the plausibility rule (`[can] max_rate_dps`)
//! applied to both, exactly as `rlgd strip`, `rlgd report` and the daemon's
//! replaying driver read it.

use std::path::{Path, PathBuf};

use rlg_wire::FrameLayout;
use thiserror::Error;

use crate::{AssemblerConfig, CandumpSource, CsvSource, SampleSource, SourceError};

/// Format of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum InputFormat {
    /// Raw sample CSV (ICD §3).
    Csv,
    /// `candump -l` log of the CAN frames (ICD §6).
    Candump,
}

impl InputFormat {
    /// From the file extension: `.csv` or `.log` (any case).
    pub fn from_path(p: &Path) -> Option<Self> {
        match p.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("csv") => Some(Self::Csv),
            Some(e) if e.eq_ignore_ascii_case("log") => Some(Self::Candump),
            _ => None,
        }
    }
}

/// How to read a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordingOptions {
    /// The format; `None`: from the extension.
    pub format: Option<InputFormat>,
    /// The CAN frame layout (candump).
    pub layout: FrameLayout,
    /// The largest counter increment one sample period can physically
    /// carry (`[can] max_rate_dps` / pulse weight / sample rate, dither
    /// included): a larger one is flagged implausible.
    pub max_counts_per_period: u32,
    /// Count and skip malformed candump lines and CSV rows instead of
    /// stopping (a skipped CSV row is a gap).
    pub lenient: bool,
}

/// The frame assembler's settings of rlgd (recordings and the bus alike):
/// the physical maximum rate, `max_counts_per_period`, bounds every counter
/// increment, so a gap too long to unwrap and a counter jump beyond that
/// rate are both flagged as a counter ambiguity.
pub fn checked_assembler(max_counts_per_period: u32) -> AssemblerConfig {
    let mut ac = AssemblerConfig::new(max_counts_per_period);
    ac.flag_implausible = true;
    ac
}

/// A recording that cannot be opened.
#[derive(Debug, Error)]
pub enum OpenError {
    /// Neither `--format` nor the extension tells the format.
    #[error("{}: cannot tell the format from the extension (use .csv or .log, or --format csv|candump)", .path.display())]
    UnknownFormat {
        /// The recording.
        path: PathBuf,
    },
    /// The source could not open it (its message names the file).
    #[error(transparent)]
    Source(#[from] SourceError),
}

/// Opens the recording at `path` as a sample source.
pub fn open_recording(
    path: &Path,
    o: &RecordingOptions,
) -> Result<Box<dyn SampleSource + Send>, OpenError> {
    let format = o
        .format
        .or_else(|| InputFormat::from_path(path))
        .ok_or_else(|| OpenError::UnknownFormat {
            path: path.to_owned(),
        })?;
    Ok(match format {
        InputFormat::Csv => {
            Box::new(CsvSource::open(path, o.lenient)?.with_plausibility(o.max_counts_per_period))
        }
        InputFormat::Candump => Box::new(CandumpSource::open(
            path,
            o.layout,
            checked_assembler(o.max_counts_per_period),
            o.lenient,
        )?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_comes_from_the_extension_or_is_refused_naming_the_file() {
        assert_eq!(
            InputFormat::from_path(Path::new("a/raw.CSV")),
            Some(InputFormat::Csv)
        );
        assert_eq!(
            InputFormat::from_path(Path::new("raw.log")),
            Some(InputFormat::Candump)
        );
        let o = RecordingOptions {
            format: None,
            layout: FrameLayout::default_layout(),
            max_counts_per_period: 100,
            lenient: false,
        };
        let e = open_recording(Path::new("rec.bin"), &o)
            .err()
            .expect("refused");
        assert!(matches!(e, OpenError::UnknownFormat { .. }));
        assert!(
            e.to_string().starts_with("rec.bin: cannot tell the format"),
            "{e}"
        );
    }
}
