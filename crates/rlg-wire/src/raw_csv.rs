//! Raw sample CSV (ICD §3): `seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z`.

use std::io::{Read, Write};

use csv::ByteRecord;

use crate::csv_util::{
    field_error, find_column, map_csv_error, parse_f64, parse_i32, parse_u64, push_f64, push_i64,
    push_u64, CsvError, CsvWriteError, LineFilter,
};
use rlg_types::{RawSample, SampleFlags};

/// Column names of the raw CSV, in the order the writer emits them.
pub const RAW_COLUMNS: [&str; 8] = [
    "seq", "t_s", "rlg_x", "rlg_y", "rlg_z", "vf_x", "vf_y", "vf_z",
];

/// Reads raw sample CSV into [`RawSample`]s.
///
/// * A header line is required; columns are found by name, extra columns
///   are ignored, a missing column is an error.
/// * Lines starting with `#` are comments; blank lines carry nothing and
///   are skipped.
/// * Each row gets `span = 1`; after a `seq` jump `missing = jump - 1` and
///   [`SampleFlags::GAP`] (the pulses of the missing rows are not there).
/// * `seq` not increasing, a wrong number of fields, a bad integer, an
///   integer outside `i32`, a NaN/infinite `t_s` are [`CsvError`]s naming the
///   line and column. After such a line error the next call goes on with
///   the next line (the bad row is not taken: `seq` counts on from the last
///   good row, so the next row after it shows the gap); after a read error
///   the reader returns `None`. Strict callers stop at the first error.
pub struct RawCsvReader<R: Read> {
    rdr: csv::Reader<LineFilter<R>>,
    rec: ByteRecord,
    cols: [usize; 8],
    prev_seq: Option<u64>,
    line: u64,
    done: bool,
}

impl<R: Read> RawCsvReader<R> {
    /// Reads the header; errors if a required column is missing.
    pub fn new(rdr: R) -> Result<Self, CsvError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .buffer_capacity(1 << 16)
            .from_reader(LineFilter::new(rdr));
        let header = match rdr.byte_headers() {
            Ok(h) => h.clone(),
            Err(e) => {
                let line = rdr.get_ref().lines_read().max(1);
                return Err(map_csv_error(e, line, rdr.get_ref()));
            }
        };
        let line = rdr
            .get_ref()
            .source_line(header.position().map_or(1, |p| p.line()));
        let mut cols = [0usize; 8];
        for (c, name) in cols.iter_mut().zip(RAW_COLUMNS) {
            *c = find_column(&header, name, line)?;
        }
        Ok(Self {
            rdr,
            rec: ByteRecord::new(),
            cols,
            prev_seq: None,
            line,
            done: false,
        })
    }

    /// Line number of the last row read (or of the header).
    pub fn line(&self) -> u64 {
        self.line
    }

    /// Reads the next sample; `Ok(None)` at end of input.
    pub fn read_sample(&mut self) -> Result<Option<RawSample>, CsvError> {
        if self.done {
            return Ok(None);
        }
        let r = self.read_inner();
        match &r {
            Ok(Some(_)) => {}
            Err(e) if e.is_line_error() => {}
            _ => self.done = true,
        }
        r
    }

    fn read_inner(&mut self) -> Result<Option<RawSample>, CsvError> {
        match self.rdr.read_byte_record(&mut self.rec) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => {
                let lines = self.rdr.get_ref();
                return Err(map_csv_error(
                    e,
                    lines.lines_read().max(self.line + 1),
                    lines,
                ));
            }
        }
        let lines = self.rdr.get_ref();
        let line = self
            .rec
            .position()
            .map_or(self.line + 1, |p| lines.source_line(p.line()));
        self.line = line;
        let rec = &self.rec;
        let get = |i: usize| rec.get(self.cols[i]).unwrap_or(b"");

        let seq_txt = get(0);
        let seq = parse_u64(seq_txt)
            .ok_or_else(|| field_error(line, "seq", seq_txt, "not an unsigned integer"))?;
        let t_txt = get(1);
        let t_s =
            parse_f64(t_txt).ok_or_else(|| field_error(line, "t_s", t_txt, "not a number"))?;
        if !t_s.is_finite() {
            return Err(field_error(line, "t_s", t_txt, "not finite"));
        }
        let mut counts = [0i32; 6];
        for (k, c) in counts.iter_mut().enumerate() {
            let txt = get(2 + k);
            *c = parse_i32(txt).ok_or_else(|| {
                field_error(line, RAW_COLUMNS[2 + k], txt, "not an integer in i32 range")
            })?;
        }

        let (missing, flags) = match self.prev_seq {
            None => (0, SampleFlags::empty()),
            Some(prev) if seq <= prev => {
                return Err(CsvError::SeqNotIncreasing { line, seq, prev })
            }
            Some(prev) => {
                let jump = seq - prev;
                if jump == 1 {
                    (0, SampleFlags::empty())
                } else {
                    let missing = u32::try_from(jump - 1).map_err(|_| CsvError::SeqJump {
                        line,
                        seq,
                        prev,
                    })?;
                    (missing, SampleFlags::GAP)
                }
            }
        };
        self.prev_seq = Some(seq);
        Ok(Some(RawSample {
            seq,
            t_s,
            span: 1,
            missing,
            rlg: [counts[0], counts[1], counts[2]],
            vf: [counts[3], counts[4], counts[5]],
            flags,
        }))
    }
}

impl<R: Read> Iterator for RawCsvReader<R> {
    type Item = Result<RawSample, CsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.read_sample().transpose()
    }
}

/// Writes raw sample CSV (header, then one row per sample; `t_s` in
/// shortest round-trip form). Writes go straight to `W`: wrap files in a
/// `BufWriter`.
pub struct RawCsvWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
}

impl<W: Write> RawCsvWriter<W> {
    /// Writes the header line.
    pub fn new(mut out: W) -> Result<Self, CsvWriteError> {
        out.write_all(RAW_COLUMNS.join(",").as_bytes())?;
        out.write_all(b"\n")?;
        Ok(Self {
            out,
            buf: Vec::with_capacity(128),
        })
    }

    /// Writes one row. `span`, `missing` and `flags` are not in the format:
    /// gaps are expressed by the `seq` values themselves.
    pub fn write_sample(&mut self, s: &RawSample) -> Result<(), CsvWriteError> {
        if !s.t_s.is_finite() {
            return Err(CsvWriteError::NonFiniteTime {
                seq: s.seq,
                t_s: s.t_s,
            });
        }
        let b = &mut self.buf;
        b.clear();
        push_u64(b, s.seq);
        b.push(b',');
        push_f64(b, s.t_s);
        for &c in s.rlg.iter().chain(s.vf.iter()) {
            b.push(b',');
            push_i64(b, i64::from(c));
        }
        b.push(b'\n');
        self.out.write_all(&self.buf)?;
        Ok(())
    }

    /// Flushes the underlying writer.
    pub fn flush(&mut self) -> Result<(), CsvWriteError> {
        self.out.flush()?;
        Ok(())
    }

    /// Returns the underlying writer (not flushed).
    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_all(text: &str) -> Result<Vec<RawSample>, CsvError> {
        RawCsvReader::new(text.as_bytes())?.collect()
    }

    const H: &str = "seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n";

    #[test]
    fn icd_example_and_gap() {
        let text = format!(
            "{H}0,0.0005,118,-37,12,117,-36,12\n1,0.001,1,2,3,4,5,6\n4,0.0025,-1,-2,-3,-4,-5,-6\n"
        );
        let v = read_all(&text).unwrap();
        assert_eq!(v.len(), 3);
        assert_eq!(
            v[0],
            RawSample {
                seq: 0,
                t_s: 0.0005,
                span: 1,
                missing: 0,
                rlg: [118, -37, 12],
                vf: [117, -36, 12],
                flags: SampleFlags::empty()
            }
        );
        assert_eq!(v[1].flags, SampleFlags::empty());
        assert_eq!(v[2].missing, 2);
        assert_eq!(v[2].span, 1);
        assert_eq!(v[2].flags, SampleFlags::GAP);
    }

    #[test]
    fn comments_blank_lines_extra_columns_any_order() {
        let text = "# recorded by test\nvf_z,extra,seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y\n# mid comment\n6,hello,7,1.5,1,2,3,4,5\n\n8,x,8,2,0,0,0,0,0\n";
        let v = read_all(text).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].seq, 7);
        assert_eq!(v[0].vf, [4, 5, 6]);
        assert_eq!(v[1].t_s, 2.0);
    }

    fn err(text: &str) -> CsvError {
        match RawCsvReader::new(text.as_bytes()) {
            Err(e) => e,
            Ok(r) => r.into_iter().find_map(Result::err).expect("an error"),
        }
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = err(&format!("{H}0,0.0005,1,2,3,4,5,6\n1,0.001,1,2,x3,4,5,6\n"));
        assert_eq!(e.line(), 3);
        assert!(e.to_string().contains("column `rlg_z`"), "{e}");
        let e = err(&format!("{H}0,0.0005,1,2,3,4,5,6\n1,0.001,1,2,3,4,5\n"));
        assert!(
            matches!(
                e,
                CsvError::ColumnCount {
                    line: 3,
                    expected: 8,
                    got: 7
                }
            ),
            "{e}"
        );
        let e = err(&format!("{H}# c\n0,NaN,1,2,3,4,5,6\n"));
        assert_eq!(e.line(), 3);
        assert!(e.to_string().contains("`t_s`"), "{e}");
        let e = err(&format!("{H}0,inf,1,2,3,4,5,6\n"));
        assert!(e.to_string().contains("not finite"), "{e}");
        let e = err(&format!("{H}0,0,2147483648,2,3,4,5,6\n"));
        assert!(e.to_string().contains("line 2, column `rlg_x`"), "{e}");
        let e = err(&format!("{H}5,0,1,2,3,4,5,6\n5,0,1,2,3,4,5,6\n"));
        assert!(
            matches!(
                e,
                CsvError::SeqNotIncreasing {
                    line: 3,
                    seq: 5,
                    prev: 5
                }
            ),
            "{e}"
        );
        let e = err("0,0.0005,118,-37,12,117,-36,12\n1,0.001,1,2,3,4,5,6\n");
        assert!(
            matches!(
                e,
                CsvError::MissingColumn {
                    line: 1,
                    column: "seq"
                }
            ),
            "{e}"
        );
        let e = err("");
        assert!(matches!(e, CsvError::MissingColumn { .. }), "{e}");
        let e = err("seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y\n");
        assert!(e.to_string().contains("`vf_z`"), "{e}");
        let e = err(&format!("{H}0,0,1,2,3,4,5,6\n-1,0,1,2,3,4,5,6\n"));
        assert!(e.to_string().contains("line 3, column `seq`"), "{e}");
        let e = err(&format!(
            "{H}0,0,1,2,3,4,5,6\n9999999999999,0,1,2,3,4,5,6\n"
        ));
        assert!(matches!(e, CsvError::SeqJump { .. }), "{e}");
    }

    #[test]
    fn goes_on_after_a_line_error_and_the_next_row_shows_the_gap() {
        let text = format!(
            "{H}0,0,1,2,3,4,5,6\n1,0,x,2,3,4,5,6\n2,0,1,2\n\u{1}\u{ff}garbage\n3,0,1,2,3,4,5,6\n"
        );
        let v: Vec<_> = RawCsvReader::new(text.as_bytes()).unwrap().collect();
        assert_eq!(v.len(), 5, "{v:?}");
        for (k, line) in [(1, 3), (2, 4), (3, 5)] {
            let e = v[k].as_ref().unwrap_err();
            assert!(e.is_line_error(), "{e}");
            assert_eq!(e.line(), line, "{e}");
        }
        let last = v[4].as_ref().unwrap();
        assert_eq!(
            (last.seq, last.missing, last.flags),
            (3, 2, SampleFlags::GAP)
        );
    }

    #[test]
    fn write_read_round_trip() {
        let samples: Vec<RawSample> = (0..50u64)
            .map(|i| RawSample {
                seq: i * 2,
                t_s: i as f64 * 0.1 + 1e-9,
                span: 1,
                missing: u32::from(i > 0),
                rlg: [i as i32, -(i as i32), i32::MIN],
                vf: [i32::MAX, 0, -7],
                flags: if i > 0 {
                    SampleFlags::GAP
                } else {
                    SampleFlags::empty()
                },
            })
            .collect();
        let mut w = RawCsvWriter::new(Vec::new()).unwrap();
        for s in &samples {
            w.write_sample(s).unwrap();
        }
        let bytes = w.into_inner();
        let back: Vec<RawSample> = RawCsvReader::new(&bytes[..])
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back, samples);
        let mut w = RawCsvWriter::new(Vec::new()).unwrap();
        assert!(w
            .write_sample(&RawSample {
                t_s: f64::NAN,
                ..Default::default()
            })
            .is_err());
    }
}
