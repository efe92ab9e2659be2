//! The candump log parser on arbitrary bytes: never panics, every record is
//! well-formed, and a data frame written back by `CandumpWriter` reads back
//! with the same id and payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rlg_wire::{CandumpReader, CandumpWriter, EncodedFrame, RecordFrame};

fuzz_target!(|data: &[u8]| {
    let rdr = CandumpReader::new(data);
    let mut last_line = 0;
    for r in rdr {
        let rec = match r {
            Ok(rec) => rec,
            Err(e) => {
                assert!(e.line() > last_line, "line numbers increase: {e}");
                last_line = e.line();
                continue;
            }
        };
        assert!(rec.line > last_line);
        last_line = rec.line;
        assert!(rec.len <= 64 && rec.data().len() == rec.len);
        assert!(rec.buf[rec.len..].iter().all(|&b| b == 0));
        if matches!(rec.frame, RecordFrame::Data | RecordFrame::Fd) {
            let f = EncodedFrame {
                id: rec.id,
                len: rec.len,
                buf: rec.buf,
            };
            let mut out = Vec::new();
            // 0 s: the timestamp's round trip through f64 is not the point here
            CandumpWriter::new(&mut out, "can0")
                .expect("iface")
                .write_frame(0.0, &f)
                .expect("write");
            let back = CandumpReader::new(&out[..])
                .next()
                .expect("a line")
                .expect("the writer's line parses");
            assert_eq!((back.id, back.data()), (rec.id, rec.data()));
        }
    }
});
