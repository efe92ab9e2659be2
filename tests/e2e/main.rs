//! The root package's integration tests, one binary (one link, one
//! monomorphisation of iceoryx2): `cargo test --release --test e2e`, or one
//! module of it, e.g. `cargo test --release --test e2e -- pipeline::`.
//!
//! The tests that start `rlgd` processes or open iceoryx2 take
//! their turn first ([`common::turn`], at most [`common::TURNS`] at once):
//! they share 2 cores with each other's real-time stages. Each uses a prefix of its own, passed
//! to its nodes in an `rlg_ipc::IpcContext` and to its children in `RLGD_IOX2_PREFIX`.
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
mod stop;
