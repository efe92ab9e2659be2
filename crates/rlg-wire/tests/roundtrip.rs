//! Property tests: exact float round trip, no panics on arbitrary input.

use proptest::prelude::*;
use rlg_types::{RawSample, StrippedRow};
use rlg_wire::{CandumpReader, RawCsvReader, RawCsvWriter, StrippedCsvReader, StrippedCsvWriter};

/// Bit-identical, or both NaN.
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

proptest! {
    #[test]
    fn stripped_floats_round_trip_exactly(rows in proptest::collection::vec(
        (any::<u64>(), any::<f64>(), any::<[f64; 3]>(), 0u8..8, any::<f64>()), 1..50)) {
        let mut w = StrippedCsvWriter::new(Vec::new(), &["extra"]).unwrap();
        for (seq, t_s, d, valid, e) in &rows {
            w.write_row(&StrippedRow { seq: *seq, t_s: *t_s, dtheta_rad: *d, valid: *valid }, &[*e]).unwrap();
        }
        let bytes = w.into_inner();
        let back: Vec<_> = StrippedCsvReader::new(&bytes[..]).unwrap().collect::<Result<_, _>>().unwrap();
        prop_assert_eq!(back.len(), rows.len());
        for (b, (seq, t_s, d, valid, e)) in back.iter().zip(&rows) {
            prop_assert_eq!(b.row.seq, *seq);
            prop_assert_eq!(b.row.valid, *valid);
            prop_assert!(same(b.row.t_s, *t_s));
            for (x, y) in b.row.dtheta_rad.iter().zip(d) { prop_assert!(same(*x, *y), "{} != {}", x, y); }
            prop_assert!(same(b.extra[0], *e));
        }
    }

    #[test]
    fn raw_round_trip(t in proptest::collection::vec((0.0f64..1e9, any::<[i32; 6]>()), 1..50)) {
        let mut w = RawCsvWriter::new(Vec::new()).unwrap();
        let samples: Vec<RawSample> = t.iter().enumerate().map(|(i, (t_s, c))| RawSample {
            seq: i as u64, t_s: *t_s, span: 1, missing: 0, rlg: [c[0], c[1], c[2]], vf: [c[3], c[4], c[5]], flags: rlg_types::SampleFlags::empty(),
        }).collect();
        for s in &samples { w.write_sample(s).unwrap(); }
        let bytes = w.into_inner();
        let back: Vec<_> = RawCsvReader::new(&bytes[..]).unwrap().collect::<Result<_, _>>().unwrap();
        prop_assert_eq!(back, samples);
    }

    #[test]
    fn readers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400), prefix in any::<bool>()) {
        let mut input = if prefix { b"seq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\n".to_vec() } else { Vec::new() };
        input.extend_from_slice(&bytes);
        if let Ok(r) = RawCsvReader::new(&input[..]) { for x in r { let _ = x; } }
        if let Ok(r) = StrippedCsvReader::new(&input[..]) { for x in r { let _ = x; } }
        for x in CandumpReader::new(&bytes[..]) { let _ = x; }
    }

    #[test]
    fn csv_line_numbers_count_comments_blank_lines_and_crlf(comments in proptest::collection::vec(0u8..3, 0..20), bad in 0usize..20) {
        let mut text = String::from("# head\r\nseq,t_s,rlg_x,rlg_y,rlg_z,vf_x,vf_y,vf_z\r\n");
        let mut line = 2u64;
        let mut bad_line = 0;
        for (i, c) in comments.iter().enumerate() {
            match c { 0 => text.push_str("# c, \"quoted\r\n"), 1 => text.push_str("\r\n"), _ => {} }
            if *c < 2 { line += 1; }
            line += 1;
            if i == bad { text.push_str(&format!("{i},0,1,2,x,4,5,6\r\n")); bad_line = line; }
            else { text.push_str(&format!("{i},0,1,2,3,4,5,6\r\n")); }
        }
        let r: Result<Vec<_>, _> = RawCsvReader::new(text.as_bytes()).unwrap().collect();
        match r {
            Ok(_) => prop_assert!(bad >= comments.len()),
            Err(e) => prop_assert_eq!(e.line(), bad_line),
        }
    }
}
