//! Stripped CSV (ICD §4): `seq,t_s,dtheta_x,dtheta_y,dtheta_z,valid[,extra...]`.
//!
//! Floats are written as Rust's `{}` prints them (the shortest text that
//! parses back to the same `f64`, byte for byte; `csv_util::push_f64`), so
//! a write-read round trip is exact.

use std::io::{Read, Write};

use csv::ByteRecord;

use crate::csv_util::{
    field_error, find_column, map_csv_error, parse_f64, parse_u64, push_f64, push_u64, CsvError,
    CsvWriteError, LineFilter,
};
use rlg_types::StrippedRow;

/// The ICD §4 columns, in order.
pub const STRIPPED_COLUMNS: [&str; 6] = ["seq", "t_s", "dtheta_x", "dtheta_y", "dtheta_z", "valid"];

/// Writes stripped CSV: the ICD §4 columns plus optional extra `f64`
/// columns named at construction. Rows are formatted into one reused
/// buffer (no allocation per row); writes go straight to `W`: wrap files in
/// a `BufWriter`.
pub struct StrippedCsvWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
    n_extra: usize,
}

impl<W: Write> StrippedCsvWriter<W> {
    /// Writes the header. Extra names must be non-empty, unique, differ from
    /// the ICD columns and need no CSV quoting.
    pub fn new(mut out: W, extra: &[&str]) -> Result<Self, CsvWriteError> {
        for (i, name) in extra.iter().enumerate() {
            let bad = name.is_empty()
                || name
                    .bytes()
                    .any(|c| matches!(c, b',' | b'"' | b'\r' | b'\n'))
                || name.starts_with('#')
                || STRIPPED_COLUMNS.contains(name)
                || extra[..i].contains(name);
            if bad {
                return Err(CsvWriteError::BadColumnName((*name).to_owned()));
            }
        }
        let mut header = STRIPPED_COLUMNS.join(",");
        for name in extra {
            header.push(',');
            header.push_str(name);
        }
        header.push('\n');
        out.write_all(header.as_bytes())?;
        Ok(Self {
            out,
            buf: Vec::with_capacity(256),
            n_extra: extra.len(),
        })
    }

    /// Writes one row; `extra` must have one value per extra column.
    pub fn write_row(&mut self, row: &StrippedRow, extra: &[f64]) -> Result<(), CsvWriteError> {
        if extra.len() != self.n_extra {
            return Err(CsvWriteError::ExtraCount {
                expected: self.n_extra,
                got: extra.len(),
            });
        }
        let b = &mut self.buf;
        b.clear();
        push_u64(b, row.seq);
        b.push(b',');
        push_f64(b, row.t_s);
        for &d in &row.dtheta_rad {
            b.push(b',');
            push_f64(b, d);
        }
        b.push(b',');
        push_u64(b, u64::from(row.valid));
        for &v in extra {
            b.push(b',');
            push_f64(b, v);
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

/// One row read back from a stripped CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct StrippedRecord {
    /// The ICD §4 fields.
    pub row: StrippedRow,
    /// Values of the extra columns, in [`StrippedCsvReader::extra_names`] order.
    pub extra: Vec<f64>,
}

/// Reads stripped CSV by header names (for tests and reports). Every
/// column other than the ICD ones is an extra `f64` column. `valid` must be
/// in `0..=7`. Comment lines (`#`) are skipped. After the first error the
/// reader returns `None`.
pub struct StrippedCsvReader<R: Read> {
    rdr: csv::Reader<LineFilter<R>>,
    rec: ByteRecord,
    cols: [usize; 6],
    extra_cols: Vec<usize>,
    extra_names: Vec<String>,
    line: u64,
    done: bool,
}

impl<R: Read> StrippedCsvReader<R> {
    /// Reads the header; errors if an ICD column is missing.
    pub fn new(rdr: R) -> Result<Self, CsvError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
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
        let mut cols = [0usize; 6];
        for (c, name) in cols.iter_mut().zip(STRIPPED_COLUMNS) {
            *c = find_column(&header, name, line)?;
        }
        let mut extra_cols = Vec::new();
        let mut extra_names = Vec::new();
        for (i, f) in header.iter().enumerate() {
            if !cols.contains(&i) {
                extra_cols.push(i);
                extra_names.push(String::from_utf8_lossy(f).into_owned());
            }
        }
        Ok(Self {
            rdr,
            rec: ByteRecord::new(),
            cols,
            extra_cols,
            extra_names,
            line,
            done: false,
        })
    }

    /// Names of the extra columns, in file order.
    pub fn extra_names(&self) -> &[String] {
        &self.extra_names
    }

    /// Reads the next row; `Ok(None)` at end of input.
    pub fn read_record(&mut self) -> Result<Option<StrippedRecord>, CsvError> {
        if self.done {
            return Ok(None);
        }
        let r = self.read_inner();
        if !matches!(r, Ok(Some(_))) {
            self.done = true;
        }
        r
    }

    fn read_inner(&mut self) -> Result<Option<StrippedRecord>, CsvError> {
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
        let get = |i: usize| rec.get(i).unwrap_or(b"");
        let float = |i: usize, name: &str| {
            let t = get(i);
            parse_f64(t).ok_or_else(|| field_error(line, name, t, "not a number"))
        };
        let t = get(self.cols[0]);
        let seq =
            parse_u64(t).ok_or_else(|| field_error(line, "seq", t, "not an unsigned integer"))?;
        let t_s = float(self.cols[1], "t_s")?;
        let mut dtheta_rad = [0.0; 3];
        for (k, d) in dtheta_rad.iter_mut().enumerate() {
            *d = float(self.cols[2 + k], STRIPPED_COLUMNS[2 + k])?;
        }
        let t = get(self.cols[5]);
        let valid = parse_u64(t)
            .filter(|&v| v <= 7)
            .ok_or_else(|| field_error(line, "valid", t, "not a bit mask in 0..=7"))?
            as u8;
        let mut extra = Vec::with_capacity(self.extra_cols.len());
        for (&i, name) in self.extra_cols.iter().zip(&self.extra_names) {
            extra.push(float(i, name)?);
        }
        Ok(Some(StrippedRecord {
            row: StrippedRow {
                seq,
                t_s,
                dtheta_rad,
                valid,
            },
            extra,
        }))
    }
}

impl<R: Read> Iterator for StrippedCsvReader<R> {
    type Item = Result<StrippedRecord, CsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.read_record().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_round_trip_with_extras() {
        let mut w = StrippedCsvWriter::new(Vec::new(), &["k_x", "bias_x"]).unwrap();
        let rows = [
            StrippedRow {
                seq: 1,
                t_s: 0.0005,
                dtheta_rad: [1e-7, -0.1 + 0.2, 0.0],
                valid: 7,
            },
            StrippedRow {
                seq: 3,
                t_s: 1e21,
                dtheta_rad: [-0.0, 5e-324, f64::MAX],
                valid: 0,
            },
        ];
        w.write_row(&rows[0], &[1.0000000000000002, f64::MIN_POSITIVE])
            .unwrap();
        w.write_row(&rows[1], &[f64::NAN, -3.5]).unwrap();
        assert!(w.write_row(&rows[1], &[1.0]).is_err());
        let bytes = w.into_inner();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(
            text.starts_with(
                "seq,t_s,dtheta_x,dtheta_y,dtheta_z,valid,k_x,bias_x\n1,0.0005,0.0000001,"
            ),
            "{text}"
        );
        let mut r = StrippedCsvReader::new(&bytes[..]).unwrap();
        assert_eq!(r.extra_names(), ["k_x", "bias_x"]);
        let a = r.read_record().unwrap().unwrap();
        assert_eq!(a.row, rows[0]);
        assert_eq!(a.extra, [1.0000000000000002, f64::MIN_POSITIVE]);
        let b = r.read_record().unwrap().unwrap();
        assert_eq!(b.row, rows[1]);
        assert!(b.row.dtheta_rad[0].is_sign_negative());
        assert!(b.extra[0].is_nan());
        assert!(r.read_record().unwrap().is_none());
    }

    #[test]
    fn bad_names_and_fields() {
        assert!(StrippedCsvWriter::new(Vec::new(), &["a,b"]).is_err());
        assert!(StrippedCsvWriter::new(Vec::new(), &["valid"]).is_err());
        assert!(StrippedCsvWriter::new(Vec::new(), &["a", "a"]).is_err());
        let text = "seq,t_s,dtheta_x,dtheta_y,dtheta_z,valid\n1,0,0,0,0,8\n";
        let e = StrippedCsvReader::new(text.as_bytes())
            .unwrap()
            .find_map(Result::err)
            .unwrap();
        assert!(e.to_string().contains("line 2, column `valid`"), "{e}");
        let e = StrippedCsvReader::new("seq,t_s\n".as_bytes())
            .err()
            .unwrap();
        assert!(e.to_string().contains("dtheta_x"), "{e}");
    }
}
