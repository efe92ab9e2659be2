#!/usr/bin/env bash
# Instruction-count budget of the estimator's per-sample work (benches/icount.rs,
# benches/README.md), run by .ci/run.
#
#   benches/icount.sh                   measure, compare with benches/icount-budget.toml
#   benches/icount.sh --update          re-baseline: write the measured counts as the budget
#   benches/icount.sh --case update,fit only these cases
#
# Counts instructions under valgrind's callgrind (no timing). Builds the bench
# in the bench profile, whose settings equal release: after `cargo test
# --workspace --release` only the bench binary itself is compiled.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v valgrind >/dev/null 2>&1; then
    echo "icount: valgrind not found (apt-get install -y valgrind)" >&2
    exit 1
fi
# --workspace: the same feature resolution as `cargo test --workspace`, so the
# dependencies built there are reused
exec cargo bench --workspace --bench icount -- "$@"
