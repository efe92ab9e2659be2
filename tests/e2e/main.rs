//! The root package's integration tests, one binary (one link, one
//! monomorphisation of iceoryx2): `cargo test --release --test e2e`, or one
//! module of it, e.g. `cargo test --release --test e2e -- pipeline::`.
//!
//! The tests that start `rlgd` processes or open iceoryx2 take
//! their turn first ([`common::serial`]): they set `RLGD_IOX2_PREFIX` for this process
//! and would otherwise share 2 cores with each other's real-time stages.
//! `tests/alloc_stages.rs` stays a binary of its own (its counting global
//! allocator would count every other test's allocations).
#![allow(clippy::needless_range_loop)]

mod common;

mod bad_input;
mod c_client;
mod can_utils;
mod cli;
mod consumers;
mod deploy;
mod fusion_faults;
mod golden;
mod pipeline;
mod report;
mod rlgmon;
