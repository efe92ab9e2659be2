//! File sources: raw CSV and candump logs.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use rlg_types::{RawSample, SampleFlags};
use rlg_wire::{CandumpReader, FrameLayout, RawCsvReader, RecordFrame};

use crate::{AssemblerConfig, CounterAssembler, SampleSource, SourceError, SourceStats};

/// Raw sample CSV (ICD §3).
///
/// A malformed row is an error naming the line (ending the stream) unless
/// `lenient`, in which case it is counted in `malformed_lines` and skipped:
/// the next good row then follows a `seq` jump and carries
/// [`SampleFlags::GAP`] (the skipped row's pulses are not in the
/// recording, ICD §3). Header and read errors always end the stream.
pub struct CsvSource<R: Read> {
    rdr: RawCsvReader<R>,
    name: String,
    lenient: bool,
    failed: bool,
    max_counts_per_period: Option<u32>,
    stats: SourceStats,
}

impl CsvSource<File> {
    /// Opens a CSV file and reads its header.
    pub fn open(path: impl AsRef<Path>, lenient: bool) -> Result<Self, SourceError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let f = File::open(path).map_err(|source| SourceError::Open {
            name: name.clone(),
            source,
        })?;
        Self::new(f, name, lenient)
    }
}

impl<R: Read> CsvSource<R> {
    /// Wraps a reader; `name` labels errors (usually the file path).
    pub fn new(rdr: R, name: impl Into<String>, lenient: bool) -> Result<Self, SourceError> {
        let name = name.into();
        match RawCsvReader::new(rdr) {
            Ok(rdr) => Ok(Self {
                rdr,
                name,
                lenient,
                failed: false,
                max_counts_per_period: None,
                stats: SourceStats::default(),
            }),
            Err(source) => Err(SourceError::Csv { name, source }),
        }
    }

    /// Applies the plausibility rule ([`RawSample::flag_implausible`]) to
    /// every row: an axis whose increment exceeds `span *
    /// max_counts_per_period` is flagged (counted in `implausible` and
    /// `ambiguous`), and the estimator predicts it instead of trusting it.
    /// A CSV row carries increments, so a corrupted value does not return
    /// with the next row as a latched counter would: its pulses are lost.
    pub fn with_plausibility(mut self, max_counts_per_period: u32) -> Self {
        self.max_counts_per_period = Some(max_counts_per_period);
        self
    }
}

impl<R: Read> SampleSource for CsvSource<R> {
    fn next_sample(&mut self) -> Option<Result<RawSample, SourceError>> {
        if self.failed {
            return None;
        }
        loop {
            return match self.rdr.read_sample() {
                Ok(Some(mut s)) => {
                    self.stats.samples += 1;
                    if let Some(max) = self.max_counts_per_period {
                        if s.flag_implausible(max) {
                            self.stats.implausible += 1;
                            self.stats.ambiguous += 1;
                        }
                    }
                    if s.flags.intersects(SampleFlags::GAP) {
                        self.stats.gaps += 1;
                        self.stats.missing += u64::from(s.missing);
                    }
                    Some(Ok(s))
                }
                Ok(None) => None,
                Err(e) if self.lenient && e.is_line_error() => {
                    self.stats.malformed_lines += 1;
                    continue;
                }
                Err(source) => {
                    // the stream ends with the error
                    self.failed = true;
                    Some(Err(SourceError::Csv {
                        name: self.name.clone(),
                        source,
                    }))
                }
            };
        }
    }

    fn stats(&self) -> &SourceStats {
        &self.stats
    }
}

/// Candump log (ICD §6): lines → frames → [`CounterAssembler`] → samples.
///
/// Unknown ids, wrong payload lengths, remote/error frames, duplicates
/// and lost frames are counted, not fatal. A malformed line is an error
/// naming the line (ending the stream) unless `lenient`, in which case it
/// is counted in `malformed_lines` and skipped. Read errors always end
/// the stream.
pub struct CandumpSource<R: Read> {
    rdr: CandumpReader<R>,
    asm: CounterAssembler,
    name: String,
    lenient: bool,
    eof: bool,
}

impl CandumpSource<File> {
    /// Opens a candump log file.
    pub fn open(
        path: impl AsRef<Path>,
        layout: FrameLayout,
        cfg: AssemblerConfig,
        lenient: bool,
    ) -> Result<Self, SourceError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let f = File::open(path).map_err(|source| SourceError::Open {
            name: name.clone(),
            source,
        })?;
        Ok(Self::new(f, name, layout, cfg, lenient))
    }
}

impl<R: Read> CandumpSource<R> {
    /// Wraps a reader; `name` labels errors (usually the file path).
    pub fn new(
        rdr: R,
        name: impl Into<String>,
        layout: FrameLayout,
        cfg: AssemblerConfig,
        lenient: bool,
    ) -> Self {
        Self {
            rdr: CandumpReader::new(rdr),
            asm: CounterAssembler::new(layout, cfg),
            name: name.into(),
            lenient,
            eof: false,
        }
    }

    /// The assembler (configuration, layout).
    pub fn assembler(&self) -> &CounterAssembler {
        &self.asm
    }
}

impl<R: Read> SampleSource for CandumpSource<R> {
    fn next_sample(&mut self) -> Option<Result<RawSample, SourceError>> {
        loop {
            if let Some(s) = self.asm.pop() {
                return Some(Ok(s));
            }
            if self.eof {
                return None;
            }
            match self.rdr.read_record() {
                Ok(Some(rec)) => match rec.frame {
                    RecordFrame::Data | RecordFrame::Fd => {
                        self.asm.push_can(rec.t_s, rec.id, rec.data())
                    }
                    RecordFrame::Remote | RecordFrame::Error => {
                        let st = self.asm.stats_mut();
                        st.frames += 1;
                        st.other_frames += 1;
                    }
                },
                Ok(None) => {
                    self.eof = true;
                    self.asm.finish();
                }
                Err(e) if self.lenient && e.is_line_error() => {
                    self.asm.stats_mut().malformed_lines += 1;
                }
                Err(source) => {
                    self.eof = true;
                    // Samples already assembled before the error are dropped:
                    // the stream ends with the error.
                    while self.asm.pop().is_some() {}
                    return Some(Err(SourceError::Candump {
                        name: self.name.clone(),
                        source,
                    }));
                }
            }
        }
    }

    fn stats(&self) -> &SourceStats {
        self.asm.stats()
    }
}
