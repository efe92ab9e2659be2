//! rlg-client's integration tests, one binary: the C header against the
//! Rust types (`c_header`), and a real `rlg/rate` publisher in this process
//! (`roundtrip`).

mod c_header;
mod roundtrip;
