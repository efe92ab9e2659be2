//! rlg-estimator's integration tests, one binary (`tests/alloc.rs` stays
//! apart: its counting global allocator would count every other test's
//! allocations). One module of it: `cargo test --release -p rlg-estimator
//! --test integration -- scenarios::`.
#![allow(clippy::needless_range_loop)]

mod common;

mod invariants;
mod longspan;
mod oracle;
mod real_gyro;
mod scenarios;
mod standin;
