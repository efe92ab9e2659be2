//! Plain-text forms of a [`Snapshot`]: the one-line log record of
//! `--watch` (and of `--once` without `--json`), and number formatting
//! shared with the dashboard.

use std::fmt::Write as _;

use crate::model::{Daemon, Snapshot};

/// `v` with `d` decimals and a sign, or `-` when undefined.
pub fn signed(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:+.d$}")).unwrap_or_else(|| "-".into())
}

/// `v` with `d` decimals, or `-` when undefined.
pub fn fixed(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "-".into())
}

/// UTC `YYYY-MM-DDTHH:MM:SSZ` of `unix_s` seconds since 1970.
pub fn utc(unix_s: u64) -> String {
    // Howard Hinnant's civil_from_days (proleptic Gregorian calendar)
    let days = (unix_s / 86_400) as i64;
    let sod = unix_s % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        sod / 60 % 60,
        sod % 60
    )
}

/// The wall clock now, as [`utc`].
pub fn utc_now() -> String {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    utc(s)
}

/// One log line: time, verdict, the pipeline's figures, each axis' state,
/// K, bias and frequency, then the problems.
///
/// ```text
/// 2026-05-01T10:00:00Z OK seq 24000 rate 2000 Hz lat 38/410/2900 us | x converged ok K 0.800031 b +0.01234 (+29.6 deg/h) f 412.02 | ...
/// ```
pub fn line(s: &Snapshot, wall: &str) -> String {
    let mut l = format!("{wall} {}", s.status.word());
    match (&s.pipeline, &s.axes) {
        (Some(p), Some(axes)) => {
            let _ = write!(
                l,
                " seq {} rate {:.0} Hz lat {}/{}/{} us errors {} (+{} in {:.0} s) stand-ins {} restarts {}",
                p.seq,
                p.rate_hz,
                fixed(p.latency_us.p50, 0),
                fixed(p.latency_us.p99, 0),
                fixed(p.latency_us.max, 0),
                p.errors,
                p.errors_in_window,
                p.window_s,
                p.stand_ins,
                p.restarts
            );
            for a in axes {
                let _ = write!(
                    l,
                    " | {} {} {} K {} b {} ({} deg/h) f {}",
                    a.axis,
                    a.state,
                    a.reason,
                    fixed(a.k_gain, 6),
                    signed(a.bias_counts, 5),
                    signed(a.bias_deg_h, 1),
                    fixed(a.freq_hz, 2)
                );
            }
        }
        _ => {
            let what = match s.daemon {
                Daemon::NoDaemon => "NO DAEMON",
                Daemon::Stale => "STALE",
                Daemon::Waiting => "WAITING",
                Daemon::Running => "RUNNING",
            };
            let _ = write!(l, " {what}");
            if let Some(ls) = &s.last_seen {
                let _ = write!(l, " (last seq {}, {:.1} s ago)", ls.seq, ls.age_s);
            }
        }
    }
    if !s.problems.is_empty() {
        let texts: Vec<&str> = s.problems.iter().map(|p| p.text.as_str()).collect();
        let _ = write!(l, " | {}", texts.join("; "));
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_formats_known_instants() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_700_000_000), "2023-11-14T22:13:20Z");
    }

    #[test]
    fn numbers_show_a_dash_when_undefined() {
        assert_eq!(signed(Some(0.5), 2), "+0.50");
        assert_eq!(fixed(None, 2), "-");
    }
}
