//! Shared pieces of the CSV codecs: errors and strict number parsing.

use std::io::{self, BufRead, BufReader, Read};

use thiserror::Error;

/// Error reading a raw (ICD §3) or stripped (ICD §4) CSV file.
#[derive(Debug, Error)]
pub enum CsvError {
    /// Reading the input failed.
    #[error("line {line}: read error: {message}")]
    Io {
        /// 1-based line number.
        line: u64,
        /// The I/O error's text.
        message: String,
    },
    /// The header lacks a required column (also: no header line at all).
    #[error("line {line}: header has no column `{column}` (a header line naming the columns is required)")]
    MissingColumn {
        /// Line of the header.
        line: u64,
        /// Column name.
        column: &'static str,
    },
    /// A required column appears twice in the header.
    #[error("line {line}: header names column `{column}` twice")]
    DuplicateColumn {
        /// Line of the header.
        line: u64,
        /// Column name.
        column: String,
    },
    /// A row has a different number of fields than the header.
    #[error("line {line}: {got} fields, header has {expected}")]
    ColumnCount {
        /// 1-based line number.
        line: u64,
        /// Fields in the header.
        expected: u64,
        /// Fields in this row.
        got: u64,
    },
    /// A field is not a valid value for its column.
    #[error("line {line}, column `{column}`: {reason}: `{value}`")]
    Field {
        /// 1-based line number.
        line: u64,
        /// Column name.
        column: String,
        /// The offending text (truncated to 40 bytes).
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// `seq` did not increase.
    #[error("line {line}, column `seq`: {seq} does not increase on the previous row's {prev}")]
    SeqNotIncreasing {
        /// 1-based line number.
        line: u64,
        /// This row's seq.
        seq: u64,
        /// Previous row's seq.
        prev: u64,
    },
    /// `seq` jumped by more than `u32::MAX` rows.
    #[error("line {line}, column `seq`: jump from {prev} to {seq} is too large")]
    SeqJump {
        /// 1-based line number.
        line: u64,
        /// This row's seq.
        seq: u64,
        /// Previous row's seq.
        prev: u64,
    },
    /// Any other CSV syntax error.
    #[error("line {line}: {message}")]
    Syntax {
        /// 1-based line number.
        line: u64,
        /// The parser's message.
        message: String,
    },
}

impl CsvError {
    /// Line number the error refers to.
    pub fn line(&self) -> u64 {
        match self {
            Self::Io { line, .. }
            | Self::MissingColumn { line, .. }
            | Self::DuplicateColumn { line, .. }
            | Self::ColumnCount { line, .. }
            | Self::Field { line, .. }
            | Self::SeqNotIncreasing { line, .. }
            | Self::SeqJump { line, .. }
            | Self::Syntax { line, .. } => *line,
        }
    }

    /// Whether the error concerns one row only (a reader can go on with
    /// the next line); header and read errors are not.
    pub fn is_line_error(&self) -> bool {
        matches!(
            self,
            Self::ColumnCount { .. }
                | Self::Field { .. }
                | Self::SeqNotIncreasing { .. }
                | Self::SeqJump { .. }
                | Self::Syntax { .. }
        )
    }
}

/// Error writing a raw or stripped CSV file.
#[derive(Debug, Error)]
pub enum CsvWriteError {
    /// Writing failed.
    #[error("CSV write")]
    Io(#[from] io::Error),
    /// An extra column name is empty, repeats a name or needs quoting.
    #[error("CSV write: bad extra column name `{0}`")]
    BadColumnName(String),
    /// A row gave a different number of extra values than the header has.
    #[error("CSV write: row has {got} extra values, header has {expected}")]
    ExtraCount {
        /// Extra columns in the header.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// `t_s` of a raw sample is NaN or infinite (the reader would reject it).
    #[error("CSV write: seq {seq}: t_s {t_s} is not finite")]
    NonFiniteTime {
        /// Sample index.
        seq: u64,
        /// The time.
        t_s: f64,
    },
}

/// Maps a `csv` crate error to a [`CsvError`]; `line` is the fallback
/// (source) line, `lines` maps the csv crate's line numbers to source lines.
pub(crate) fn map_csv_error<R: Read>(e: csv::Error, line: u64, lines: &LineFilter<R>) -> CsvError {
    let pos_line = e
        .position()
        .map(|p| lines.source_line(p.line()))
        .unwrap_or(line);
    match e.into_kind() {
        csv::ErrorKind::Io(io) => CsvError::Io {
            line,
            message: io.to_string(),
        },
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => CsvError::ColumnCount {
            line: pos.map(|p| lines.source_line(p.line())).unwrap_or(pos_line),
            expected: expected_len,
            got: len,
        },
        other => CsvError::Syntax {
            line: pos_line,
            message: format!("{other:?}"),
        },
    }
}

pub(crate) fn field_error(line: u64, column: &str, value: &[u8], reason: &'static str) -> CsvError {
    let shown = &value[..value.len().min(40)];
    CsvError::Field {
        line,
        column: column.to_owned(),
        value: String::from_utf8_lossy(shown).into_owned(),
        reason,
    }
}

/// Strict unsigned decimal integer: digits only, no sign, no spaces.
pub(crate) fn parse_u64(b: &[u8]) -> Option<u64> {
    if b.is_empty() || b.len() > 20 {
        return None;
    }
    let mut v: u64 = 0;
    for &c in b {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(u64::from(d))?;
    }
    Some(v)
}

/// Strict signed decimal integer in `i32` range: optional `-`/`+`, digits.
pub(crate) fn parse_i32(b: &[u8]) -> Option<i32> {
    let (neg, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    if digits.is_empty() || digits.len() > 10 {
        return None;
    }
    let mut v: i64 = 0;
    for &c in digits {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + i64::from(d);
    }
    i32::try_from(if neg { -v } else { v }).ok()
}

/// Decimal float as Rust's `str::parse::<f64>` reads it (shortest
/// round-trip text parses back exactly). NaN and infinities are accepted
/// here; callers that forbid them check `is_finite`.
pub(crate) fn parse_f64(b: &[u8]) -> Option<f64> {
    std::str::from_utf8(b).ok()?.parse::<f64>().ok()
}

/// Appends the `{}` (Display) form of `v` without going through `io::Write`.
pub(crate) fn push_display<T: std::fmt::Display>(buf: &mut Vec<u8>, v: T) {
    struct VecFmt<'a>(&'a mut Vec<u8>);
    impl std::fmt::Write for VecFmt<'_> {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            self.0.extend_from_slice(s.as_bytes());
            Ok(())
        }
    }
    use std::fmt::Write as _;
    // Writing into a Vec cannot fail.
    let _ = write!(VecFmt(buf), "{v}");
}

/// Appends `v` exactly as Rust's `{}` prints an `f64` (ICD §4): the
/// shortest digits that parse back to `v`, laid out without an exponent.
///
/// The digits are zmij's (`zmij::Buffer::format_finite`, Schubfach: the
/// same shortest round-trip digits as std's, at ~45 % of ryu's cost), in
/// std's layout. zmij writes `|v|` in `[1e-5, 1e16)` as std does, but for
/// the `.0` it gives an integer, and outside that range as `d.ddde-7` or
/// `de+30`; with the digits `d_1..d_n` and the exponent `x` of that form,
/// std writes
///
/// ```text
/// x < 0:   0.(-x - 1 zeros)d_1..d_n
/// x >= 16: d_1..d_n(x + 1 - n zeros)
/// ```
///
/// Both pick, of the shortest digits that round-trip, those closest to `v`;
/// they may differ only where two are equally close, `v` exactly halfway
/// (`3969282355703.78125`: zmij rounds to even, `...7812`, std up,
/// `...7813`). Such a `v` has a decimal expansion of at most 18
/// significant digits ([`may_be_a_tie`]): those, NaN and the infinities
/// go to `{}` itself. The stripped CSV's increments (a full mantissa times
/// about `2^-72`, for a few microradians) and times never are.
pub(crate) fn push_f64(buf: &mut Vec<u8>, v: f64) {
    if v == 0.0 {
        buf.extend_from_slice(if v.is_sign_negative() { b"-0" } else { b"0" });
        return;
    }
    if !v.is_finite() || may_be_a_tie(v) {
        return push_display(buf, v);
    }
    let mut z = zmij::Buffer::new();
    let text = z.format_finite(v).as_bytes();
    // zmij's exponent, `e-7` to `e-324` or `e+16` to `e+308`, begins 3 to 5
    // bytes from the end
    let n = text.len();
    let e = (3..=5)
        .map(|k| n.wrapping_sub(k))
        .find(|&i| text.get(i) == Some(&b'e'));
    let Some(e) = e else {
        // std's layout already; an integer without zmij's `.0`
        let text = text.strip_suffix(b".0").unwrap_or(text);
        buf.extend_from_slice(text);
        return;
    };
    let (mantissa, x) = (&text[..e], decimal_exponent(&text[e + 1..]));
    let (neg, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    // `d` or `d.ddd`: the first digit and the rest (at most 16)
    let (first, rest) = match mantissa {
        [d, b'.', rest @ ..] => (*d, rest),
        [d, ..] => (*d, &[][..]),
        [] => return push_display(buf, v),
    };
    // laid out in place, on a run of zeros long enough for any of them; a
    // run longer than it allows (|v| < 1e-40 or >= 1e40) goes to `{}`
    let zeros = if x < 0 { -x - 1 } else { x - rest.len() as i64 };
    if !(0..=40).contains(&zeros) || rest.len() > 16 {
        return push_display(buf, v);
    }
    let zeros = zeros as usize;
    let at = buf.len();
    buf.extend_from_slice(&[b'0'; 64]);
    let out = &mut buf[at..];
    if neg {
        out[0] = b'-';
    }
    let mut i = usize::from(neg);
    if x < 0 {
        out[i + 1] = b'.';
        i += 2 + zeros;
    }
    out[i] = first;
    out[i + 1..i + 1 + rest.len()].copy_from_slice(rest);
    i += 1 + rest.len();
    if x >= 0 {
        i += zeros;
    }
    buf.truncate(at + i);
}

/// Whether the finite, nonzero `v` may lie exactly halfway between two
/// shortest-digit candidates: `v = M 2^E` (`M` odd) is then `(10c + 5)
/// 10^j` with at most 18 significant digits.
///
/// * `E >= 0`: `v`'s 2-adic valuation `E` is `j`, so `5^(E+1)` divides `M`
///   (`< 2^53`: only for `E <= 21`).
/// * `E < 0`: `v = M 5^(-E) / 10^(-E)`, whose significant digits are those
///   of `M 5^(-E)`: fewer than 19 only for `-E <= 26`.
#[inline]
fn may_be_a_tie(v: f64) -> bool {
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i64;
    let frac = bits & ((1u64 << 52) - 1);
    let (m, e) = if biased == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    let tz = m.trailing_zeros();
    let (m, e) = (m >> tz, e + i64::from(tz));
    if e < -26 {
        false
    } else if e < 0 {
        u128::from(m) * 5u128.pow((-e) as u32) < 10u128.pow(18)
    } else {
        e <= 21 && m % 5u64.pow(e as u32 + 1) == 0
    }
}

/// The exponent of an `e` notation (`-7`, `+30`, `30`).
fn decimal_exponent(b: &[u8]) -> i64 {
    let (neg, digits) = match b.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, b),
    };
    let e = digits
        .iter()
        .fold(0i64, |e, &c| e * 10 + i64::from(c.wrapping_sub(b'0')));
    if neg {
        -e
    } else {
        e
    }
}

/// Appends an unsigned integer in decimal (itoa's digits: two at a time).
pub(crate) fn push_u64(buf: &mut Vec<u8>, v: u64) {
    buf.extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
}

/// Appends a signed integer in decimal.
pub(crate) fn push_i64(buf: &mut Vec<u8>, v: i64) {
    buf.extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
}

/// Finds a required column by name in a header; errors if absent or repeated.
pub(crate) fn find_column(
    header: &csv::ByteRecord,
    name: &'static str,
    line: u64,
) -> Result<usize, CsvError> {
    let mut found = None;
    for (i, f) in header.iter().enumerate() {
        if f == name.as_bytes() {
            if found.is_some() {
                return Err(CsvError::DuplicateColumn {
                    line,
                    column: name.to_owned(),
                });
            }
            found = Some(i);
        }
    }
    found.ok_or(CsvError::MissingColumn { line, column: name })
}

/// Byte stream filter in front of the `csv` crate: drops comment lines
/// (`#` first) and blank lines and turns CRLF into LF, so that the crate's
/// line numbers count exactly the data lines; [`LineFilter::source_line`]
/// maps them back to line numbers of the original input. (The crate itself
/// numbers a record by the line after the previous record, which is wrong
/// after comments, blank lines and with CRLF.)
pub(crate) struct LineFilter<R: Read> {
    inner: BufReader<R>,
    line: Vec<u8>,
    pos: usize,
    src_line: u64,
    out_line: u64,
    /// `(first output line, source - output offset)` at each discontinuity.
    jumps: Vec<(u64, u64)>,
}

impl<R: Read> LineFilter<R> {
    pub(crate) fn new(r: R) -> Self {
        Self {
            inner: BufReader::with_capacity(1 << 16, r),
            line: Vec::with_capacity(256),
            pos: 0,
            src_line: 0,
            out_line: 0,
            jumps: Vec::new(),
        }
    }

    /// Source line number of csv line number `out` (1-based).
    pub(crate) fn source_line(&self, out: u64) -> u64 {
        let i = self.jumps.partition_point(|&(start, _)| start <= out);
        let offset = if i == 0 { 0 } else { self.jumps[i - 1].1 };
        out + offset
    }

    /// Source lines read so far.
    pub(crate) fn lines_read(&self) -> u64 {
        self.src_line
    }

    fn next_line(&mut self) -> io::Result<bool> {
        loop {
            self.line.clear();
            self.pos = 0;
            if self.inner.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(false);
            }
            self.src_line += 1;
            let body = self.line.strip_suffix(b"\n").unwrap_or(&self.line);
            let body = body.strip_suffix(b"\r").unwrap_or(body);
            if body.first() == Some(&b'#') || body.iter().all(|c| c.is_ascii_whitespace()) {
                continue;
            }
            let n = body.len();
            self.line.truncate(n);
            self.line.push(b'\n');
            self.out_line += 1;
            let offset = self.src_line - self.out_line;
            if self.jumps.last().map_or(0, |j| j.1) != offset {
                self.jumps.push((self.out_line, offset));
            }
            return Ok(true);
        }
    }
}

impl<R: Read> Read for LineFilter<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // Fill as much of `buf` as possible: one call serves many lines.
        let mut filled = 0;
        while filled < buf.len() {
            if self.pos >= self.line.len() && !self.next_line()? {
                break;
            }
            let n = (buf.len() - filled).min(self.line.len() - self.pos);
            buf[filled..filled + n].copy_from_slice(&self.line[self.pos..self.pos + n]);
            self.pos += n;
            filled += n;
        }
        Ok(filled)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers() {
        assert_eq!(parse_u64(b"0"), Some(0));
        assert_eq!(parse_u64(b"18446744073709551615"), Some(u64::MAX));
        assert_eq!(parse_u64(b"18446744073709551616"), None);
        assert_eq!(parse_u64(b""), None);
        assert_eq!(parse_u64(b"-1"), None);
        assert_eq!(parse_u64(b" 1"), None);
        assert_eq!(parse_i32(b"-2147483648"), Some(i32::MIN));
        assert_eq!(parse_i32(b"2147483647"), Some(i32::MAX));
        assert_eq!(parse_i32(b"2147483648"), None);
        assert_eq!(parse_i32(b"-"), None);
        assert_eq!(parse_i32(b"+5"), Some(5));
        assert_eq!(parse_i32(b"1.0"), None);
        assert_eq!(parse_i32(b"99999999999"), None);
        let mut b = Vec::new();
        push_i64(&mut b, i64::MIN);
        push_u64(&mut b, 0);
        assert_eq!(b, b"-92233720368547758080");
    }

    fn assert_as_display(v: f64) {
        let mut b = Vec::new();
        push_f64(&mut b, v);
        assert_eq!(
            std::str::from_utf8(&b).ok(),
            Some(format!("{v}").as_str()),
            "bits {:#018x}",
            v.to_bits()
        );
    }

    /// Every decade from the smallest subnormal to the largest double, each
    /// with neighbours and mantissas of one to seventeen digits, both signs;
    /// the special values; integers around 2^53.
    #[test]
    fn floats_print_as_display_does() {
        let mut specials = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            1.0 / 3.0,
            0.1,
            0.2 + 0.1,
            9007199254740992.0,
            9007199254740993.0,
            123456789012345680.0,
        ];
        for e in -324..=308 {
            for m in [1.0, 1.5, 2.5, 9.999999999999999, 1.2345678901234567, 7.0] {
                let v = m * 10f64.powi(e);
                specials.extend([v, v.next_up(), v.next_down()]);
            }
        }
        for v in specials {
            assert_as_display(v);
            assert_as_display(-v);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]
        /// Random bit patterns: every exponent, every mantissa.
        #[test]
        fn random_doubles_print_as_display_does(bits: u64) {
            assert_as_display(f64::from_bits(bits));
        }

        /// The magnitudes of the stripped CSV's columns: increments of a
        /// few pulses in rad, times in s.
        #[test]
        fn stripped_csv_values_print_as_display_does(v in -1e-2f64..1e-2, t in 0.0f64..1e6) {
            assert_as_display(v);
            assert_as_display(t);
        }
    }
}
