//! Candump log files (`candump -l`): reading and writing (ICD §6).
//!
//! Lines look like `(1700000000.000500) can0 100#0100760012000C00`. Parsing
//! is done by the `socketcan` crate's `dump` module (the can-utils grammar:
//! exactly six fractional digits, 3-digit standard or 8-digit extended ids,
//! classic `#`, CAN FD `##`, remote `#R` and error frames, optional `R`/`T`
//! direction field); [`CandumpReader`] adds line numbers, timestamps in
//! seconds and nanoseconds and a flat, allocation-free record type.

use std::io::{self, BufReader, Read, Write};

use socketcan::dump::{ParseError, Reader};
use socketcan::{CanAnyFrame, EmbeddedFrame, Frame};
use thiserror::Error;

use crate::dbc::{EncodedFrame, FrameKind, FrameLayout, CAN_EFF_FLAG};

/// Error reading a candump log.
#[derive(Debug, Error)]
pub enum CandumpError {
    /// A line is not a valid candump record (truncated, garbled, bad
    /// timestamp, ...). Reading can go on with the next line.
    #[error("line {line}: malformed candump record: {reason}")]
    Malformed {
        /// 1-based line number.
        line: u64,
        /// What the parser rejected.
        reason: String,
    },
    /// Reading the input failed; reading cannot go on.
    #[error("line {line}: read error")]
    Io {
        /// 1-based line number being read.
        line: u64,
        /// The I/O error.
        source: io::Error,
    },
}

impl CandumpError {
    /// Line number the error refers to.
    pub fn line(&self) -> u64 {
        match self {
            Self::Malformed { line, .. } | Self::Io { line, .. } => *line,
        }
    }

    /// Whether the error concerns one line only (the reader can go on).
    pub fn is_line_error(&self) -> bool {
        matches!(self, Self::Malformed { .. })
    }
}

/// What kind of CAN frame a record carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordFrame {
    /// Classic data frame.
    Data,
    /// CAN FD data frame.
    Fd,
    /// Remote (RTR) frame; no payload.
    Remote,
    /// Error frame; payload is the error-class bytes.
    Error,
}

/// One parsed candump line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandumpRecord {
    /// 1-based line number in the log.
    pub line: u64,
    /// Receive timestamp, nanoseconds (microsecond resolution).
    pub t_ns: u64,
    /// Receive timestamp, seconds.
    pub t_s: f64,
    /// CAN id ([`CAN_EFF_FLAG`] set for extended ids).
    pub id: u32,
    /// Frame type.
    pub frame: RecordFrame,
    /// Payload length.
    pub len: usize,
    /// Payload buffer; bytes `len..` are zero.
    pub buf: [u8; 64],
}

impl CandumpRecord {
    /// The payload bytes.
    pub fn data(&self) -> &[u8] {
        &self.buf[..self.len.min(64)]
    }
}

/// Reads candump `-l` log lines as [`CandumpRecord`]s.
///
/// Every line must be a record (no comments or blank lines: candump writes
/// none). After a [`CandumpError::Malformed`] the next call goes on with the
/// next line; after [`CandumpError::Io`] the reader returns `None`.
pub struct CandumpReader<R: Read> {
    inner: Reader<BufReader<R>>,
    line: u64,
    done: bool,
}

impl<R: Read> CandumpReader<R> {
    /// Wraps a byte source (buffered internally).
    pub fn new(rdr: R) -> Self {
        Self {
            inner: Reader::from_reader(rdr),
            line: 0,
            done: false,
        }
    }

    /// Number of lines read so far.
    pub fn line(&self) -> u64 {
        self.line
    }

    /// Reads the next record; `Ok(None)` at end of input.
    pub fn read_record(&mut self) -> Result<Option<CandumpRecord>, CandumpError> {
        if self.done {
            return Ok(None);
        }
        self.line += 1;
        let line = self.line;
        let rec = match self.inner.next_record() {
            Ok(Some(rec)) => rec,
            Ok(None) => {
                self.done = true;
                return Ok(None);
            }
            Err(ParseError::Io(e)) if e.kind() == io::ErrorKind::InvalidData => {
                return Err(CandumpError::Malformed {
                    line,
                    reason: "not valid UTF-8".into(),
                })
            }
            Err(ParseError::Io(source)) => {
                self.done = true;
                return Err(CandumpError::Io { line, source });
            }
            Err(e) => {
                return Err(CandumpError::Malformed {
                    line,
                    reason: e.to_string().to_lowercase(),
                })
            }
        };
        let t_ns = rec
            .t_us
            .checked_mul(1000)
            .ok_or_else(|| CandumpError::Malformed {
                line,
                reason: "timestamp out of range".into(),
            })?;
        let t_s = rec.t_us as f64 / 1e6;
        let (frame, raw_id, extended, data): (RecordFrame, u32, bool, &[u8]) = match &rec.frame {
            CanAnyFrame::Normal(f) => (RecordFrame::Data, f.raw_id(), f.is_extended(), f.data()),
            CanAnyFrame::Fd(f) => (RecordFrame::Fd, f.raw_id(), f.is_extended(), f.data()),
            CanAnyFrame::Remote(f) => (RecordFrame::Remote, f.raw_id(), f.is_extended(), &[]),
            CanAnyFrame::Error(f) => (RecordFrame::Error, f.error_bits(), false, f.data()),
        };
        let id = if extended {
            raw_id | CAN_EFF_FLAG
        } else {
            raw_id
        };
        let mut buf = [0u8; 64];
        let len = data.len().min(64);
        buf[..len].copy_from_slice(&data[..len]);
        Ok(Some(CandumpRecord {
            line,
            t_ns,
            t_s,
            id,
            frame,
            len,
            buf,
        }))
    }
}

impl<R: Read> Iterator for CandumpReader<R> {
    type Item = Result<CandumpRecord, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.read_record().transpose()
    }
}

/// Error writing a candump log.
#[derive(Debug, Error)]
pub enum CandumpWriteError {
    /// The timestamp is negative, NaN or too large.
    #[error("candump write: timestamp {0} s is not a finite non-negative time")]
    BadTime(f64),
    /// The interface name is empty or contains whitespace.
    #[error("candump write: bad interface name `{0}`")]
    BadInterface(String),
    /// Writing failed.
    #[error("candump write")]
    Io(#[from] io::Error),
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Writes frames in candump `-l` format (standard ids as 3 hex digits,
/// extended as 8, data in uppercase hex, CAN FD as `##0` + data).
pub struct CandumpWriter<W: Write> {
    out: W,
    iface: String,
    buf: Vec<u8>,
}

impl<W: Write> CandumpWriter<W> {
    /// Creates a writer logging frames as received on `iface` (e.g. `can0`).
    pub fn new(out: W, iface: &str) -> Result<Self, CandumpWriteError> {
        if iface.is_empty() || iface.chars().any(|c| c.is_whitespace() || c == '#') {
            return Err(CandumpWriteError::BadInterface(iface.to_owned()));
        }
        Ok(Self {
            out,
            iface: iface.to_owned(),
            buf: Vec::with_capacity(256),
        })
    }

    /// Writes one frame received at `t_s` seconds (rounded to microseconds).
    pub fn write_frame(&mut self, t_s: f64, frame: &EncodedFrame) -> Result<(), CandumpWriteError> {
        let t_us = time_us(t_s)?;
        self.buf.clear();
        let b = &mut self.buf;
        // `write!` into a Vec cannot fail.
        let _ = write!(
            b,
            "({}.{:06}) {} ",
            t_us / 1_000_000,
            t_us % 1_000_000,
            self.iface
        );
        let id = frame.id;
        if id & CAN_EFF_FLAG != 0 {
            let _ = write!(b, "{:08X}", id & 0x1FFF_FFFF);
        } else {
            let _ = write!(b, "{:03X}", id & 0x7FF);
        }
        b.extend_from_slice(if frame.is_fd() { b"##0" } else { b"#" });
        for &byte in frame.data() {
            b.push(HEX[usize::from(byte >> 4)]);
            b.push(HEX[usize::from(byte & 15)]);
        }
        b.push(b'\n');
        self.out.write_all(&self.buf)?;
        Ok(())
    }

    /// Writes the two frames of one sample, `RLG_COUNTERS` then
    /// `VF_COUNTERS`, both stamped `t_s`, from latched counter values.
    pub fn write_sample(
        &mut self,
        layout: &FrameLayout,
        t_s: f64,
        seq: u32,
        rlg: [u32; 3],
        vf: [u32; 3],
    ) -> Result<(), CandumpWriteError> {
        self.write_frame(t_s, &layout.encode(FrameKind::Rlg, seq, rlg))?;
        self.write_frame(t_s, &layout.encode(FrameKind::Vf, seq, vf))
    }

    /// Flushes the underlying writer.
    pub fn flush(&mut self) -> Result<(), CandumpWriteError> {
        self.out.flush()?;
        Ok(())
    }

    /// Returns the underlying writer (not flushed).
    pub fn into_inner(self) -> W {
        self.out
    }
}

fn time_us(t_s: f64) -> Result<u64, CandumpWriteError> {
    let us = (t_s * 1e6).round();
    if t_s.is_finite() && (0.0..1.8e19).contains(&us) {
        Ok(us as u64)
    } else {
        Err(CandumpWriteError::BadTime(t_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_icd_example() {
        let text = "(1700000000.000500) can0 100#0100760012000C00\n";
        let mut r = CandumpReader::new(text.as_bytes());
        let rec = r.read_record().unwrap().unwrap();
        assert_eq!(rec.line, 1);
        assert_eq!(rec.t_ns, 1_700_000_000_000_500_000);
        assert_eq!(rec.t_s, 1_700_000_000.000_5);
        assert_eq!(rec.id, 0x100);
        assert_eq!(rec.frame, RecordFrame::Data);
        assert_eq!(rec.data(), &[1, 0, 0x76, 0, 0x12, 0, 0x0C, 0]);
        assert!(r.read_record().unwrap().is_none());
    }

    #[test]
    fn errors_name_line_and_reader_goes_on() {
        let text = "(1.000000) can0 100#0100\n(1.0000) can0 100#00\n(2.000000) can0 100#01\n(3.000000) can0 10\n\
                    (3.000000) can0 100#0\n\n";
        let mut r = CandumpReader::new(text.as_bytes());
        assert_eq!(r.read_record().unwrap().unwrap().line, 1);
        let e = r.read_record().unwrap_err();
        assert_eq!(e.line(), 2);
        assert!(e.is_line_error());
        assert!(e.to_string().starts_with("line 2: "), "{e}");
        assert_eq!(r.read_record().unwrap().unwrap().line, 3);
        assert_eq!(r.read_record().unwrap_err().line(), 4);
        assert_eq!(r.read_record().unwrap_err().line(), 5);
        assert_eq!(r.read_record().unwrap_err().line(), 6);
        assert!(r.read_record().unwrap().is_none());
    }

    #[test]
    fn writer_round_trips() {
        let layout = FrameLayout::default_layout();
        let mut w = CandumpWriter::new(Vec::new(), "can0").unwrap();
        w.write_sample(
            &layout,
            1_700_000_000.000_5,
            1,
            [0x76, 0x12, 0x0C],
            [0xFFFF, 0, 1],
        )
        .unwrap();
        let text = String::from_utf8(w.into_inner()).unwrap();
        assert_eq!(
            text,
            "(1700000000.000500) can0 100#0100760012000C00\n(1700000000.000500) can0 101#0100FFFF00000100\n"
        );
        let recs: Vec<_> = CandumpReader::new(text.as_bytes())
            .collect::<Result<_, _>>()
            .unwrap();
        let d = layout.decode(recs[1].id, recs[1].data()).unwrap().unwrap();
        assert_eq!(d.counters, [0xFFFF, 0, 1]);
        assert!(CandumpWriter::new(Vec::new(), "can 0").is_err());
        let mut w = CandumpWriter::new(Vec::new(), "can0").unwrap();
        assert!(w
            .write_frame(f64::NAN, &layout.encode(FrameKind::Rlg, 0, [0; 3]))
            .is_err());
        assert!(w
            .write_frame(-1.0, &layout.encode(FrameKind::Rlg, 0, [0; 3]))
            .is_err());
    }

    #[test]
    fn other_frame_types() {
        let text =
            "(0.000001) can0 123#R\n(0.000002) can0 12345678#AA\n(0.000003) can0 123##5AABB\n";
        let recs: Vec<_> = CandumpReader::new(text.as_bytes())
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(recs[0].frame, RecordFrame::Remote);
        assert_eq!(recs[1].id, 0x1234_5678 | CAN_EFF_FLAG);
        assert_eq!(recs[2].frame, RecordFrame::Fd);
        assert_eq!(recs[2].data(), &[0xAA, 0xBB]);
    }

    #[test]
    fn never_panics_on_garbage() {
        let bytes: Vec<u8> = (0..4000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for chunk in bytes.chunks(37) {
            for r in CandumpReader::new(chunk) {
                let _ = r;
            }
        }
        let lines = [
            "()",
            "(.) a b",
            "(1.000000)",
            "(1.000000) c",
            "(1.000000) c #",
            "(1.000000) c 1#",
            "(1.000000) c 100##",
            "(1.000000) c 100#R99",
            "(99999999999999999999.000000) c 100#",
            "(1.000000) c 100#0011 X",
        ];
        for l in lines {
            let _ = CandumpReader::new(l.as_bytes()).collect::<Vec<_>>();
        }
    }
}
