//! The simulator's truth CSV (`truth.csv` of `rlgd sim`): the case angle
//! and the true parameters per sample, the reference of `rlgd report`.

use std::fmt::Write as _;
use std::fs::File;
use std::path::Path;

use rlg_types::TruthRow;

/// Columns of `truth.csv`: case angle (rad, cumulative from t = 0, what the
/// summed stripped output should reproduce), true gain K (RLG counts per V/F
/// count), true V/F bias of the interval (V/F counts), true dither frequency
/// (Hz) and V/F phase lag (rad), per axis.
pub const TRUTH_HEADER: &str = "seq,t_s,theta_x,theta_y,theta_z,k_x,k_y,k_z,bias_x,bias_y,bias_z,\
dither_hz_x,dither_hz_y,dither_hz_z,lag_x,lag_y,lag_z";

/// Formats `t` as one line of `truth.csv` into `buf` (cleared first): the
/// angles exact (shortest round trip), the slowly varying parameters to 10
/// significant digits.
pub fn truth_line(buf: &mut String, t: &TruthRow) {
    buf.clear();
    let _ = write!(buf, "{},{}", t.seq, t.t_s);
    // angles exact (shortest round trip, exponent form keeps them short);
    // the slowly varying parameters to 10 significant digits
    for v in &t.theta_rad {
        let _ = write!(buf, ",{v:e}");
    }
    for v in
        t.k.iter()
            .chain(&t.bias_counts)
            .chain(&t.dither_hz)
            .chain(&t.lag_rad)
    {
        let _ = write!(buf, ",{v:.9e}");
    }
    buf.push('\n');
}

/// Error reading a truth CSV: names the file and line.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// The file could not be opened.
    #[error("{file}: cannot open")]
    Open {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Malformed content.
    #[error("{file}:{line}: {message}")]
    Malformed {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// What is wrong.
        message: String,
    },
}

/// Reads `truth.csv` as written by `rlgd sim` (columns found by header name).
pub struct TruthReader<R: std::io::Read> {
    rdr: csv::Reader<R>,
    rec: csv::ByteRecord,
    cols: [usize; 17],
    file: String,
}

impl TruthReader<std::io::BufReader<File>> {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<Self, TruthError> {
        let file = path.display().to_string();
        let f = File::open(path).map_err(|source| TruthError::Open {
            file: file.clone(),
            source,
        })?;
        Self::new(std::io::BufReader::with_capacity(1 << 16, f), file)
    }
}

impl<R: std::io::Read> TruthReader<R> {
    /// Reads the header of `rdr` (`file` names it in errors).
    pub fn new(rdr: R, file: String) -> Result<Self, TruthError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .from_reader(rdr);
        let malformed = |line: u64, message: String| TruthError::Malformed {
            file: file.clone(),
            line,
            message,
        };
        let header = rdr
            .byte_headers()
            .map_err(|e| malformed(1, e.to_string()))?
            .clone();
        let mut cols = [0usize; 17];
        for (c, name) in cols.iter_mut().zip(TRUTH_HEADER.split(',')) {
            *c = header
                .iter()
                .position(|h| h == name.as_bytes())
                .ok_or_else(|| malformed(1, format!("header has no column `{name}`")))?;
        }
        Ok(Self {
            rdr,
            rec: csv::ByteRecord::new(),
            cols,
            file,
        })
    }

    /// The next row; `Ok(None)` at the end.
    pub fn read_row(&mut self) -> Result<Option<TruthRow>, TruthError> {
        let err = |line: u64, message: String| TruthError::Malformed {
            file: self.file.clone(),
            line,
            message,
        };
        match self.rdr.read_byte_record(&mut self.rec) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                return Err(err(line, e.to_string()));
            }
        }
        let line = self.rec.position().map_or(0, |p| p.line());
        let mut v = [0.0f64; 17];
        for (i, (x, &c)) in v.iter_mut().zip(&self.cols).enumerate() {
            let field = self.rec.get(c).unwrap_or_default();
            let parsed = std::str::from_utf8(field)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite());
            *x = parsed.ok_or_else(|| {
                let name = TRUTH_HEADER.split(',').nth(i).unwrap_or("?");
                err(
                    line,
                    format!(
                        "column `{name}`: not a finite number: `{}`",
                        String::from_utf8_lossy(&field[..field.len().min(40)])
                    ),
                )
            })?;
        }
        let seq = self.rec.get(self.cols[0]).unwrap_or_default();
        let seq = std::str::from_utf8(seq)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
            .ok_or_else(|| err(line, "column `seq`: not an unsigned integer".into()))?;
        let three = |i: usize| [v[i], v[i + 1], v[i + 2]];
        Ok(Some(TruthRow {
            seq,
            t_s: v[1],
            theta_rad: three(2),
            k: three(5),
            bias_counts: three(8),
            dither_hz: three(11),
            lag_rad: three(14),
        }))
    }
}
