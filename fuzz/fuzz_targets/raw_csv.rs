//! The raw CSV reader (ICD §3) on arbitrary bytes, strict and lenient:
//! never panics, always ends, and every sample it gives follows the last
//! good one with `missing = seq jump - 1` and `GAP` exactly when rows are
//! missing.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rlg_source::{CsvSource, SampleSource};
use rlg_types::SampleFlags;

fuzz_target!(|data: &[u8]| {
    for lenient in [false, true] {
        let Ok(mut src) = CsvSource::new(data, "fuzz.csv", lenient) else {
            return;
        };
        let mut prev: Option<u64> = None;
        let mut errors = 0u64;
        while let Some(r) = src.next_sample() {
            let s = match r {
                Ok(s) => s,
                Err(_) => {
                    errors += 1;
                    continue;
                }
            };
            assert!(s.t_s.is_finite());
            assert_eq!(s.span, 1);
            if let Some(p) = prev {
                assert!(s.seq > p);
                assert_eq!(u64::from(s.missing), s.seq - p - 1);
            }
            assert_eq!(s.flags.intersects(SampleFlags::GAP), s.missing > 0);
            prev = Some(s.seq);
        }
        // strict: the first error ends the stream; lenient: only a read
        // error does (none from a byte slice)
        assert!(
            errors <= u64::from(!lenient),
            "{errors} errors (lenient {lenient})"
        );
    }
});
