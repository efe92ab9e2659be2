//! The clock of every `t_ns` in the payloads.

use nix::time::{clock_gettime, ClockId};

/// CLOCK_MONOTONIC now, ns: the clock of every `t_ns` in these messages
/// (comparable between processes of one machine), `tv_sec * 10^9 + tv_nsec`.
/// A system call through the vDSO; allocates nothing.
#[inline]
pub fn monotonic_ns() -> u64 {
    // CLOCK_MONOTONIC exists on every Linux (the only failure clock_gettime
    // has is EINVAL for an unknown clock): not input-derived, a bug if hit
    let ts = clock_gettime(ClockId::CLOCK_MONOTONIC).expect("CLOCK_MONOTONIC is always available");
    // monotonic time is never negative
    ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64
}
