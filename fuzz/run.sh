#!/usr/bin/env bash
# Runs every fuzz target for a bounded time: fuzz/run.sh [SECONDS] [TARGET...]
#
# libFuzzer (libfuzzer-sys) on the *stable* toolchain: cargo-fuzz needs
# nightly (-Zsanitizer), but the coverage instrumentation libFuzzer needs is
# stable rustc (-Cpasses=sancov-module + -Cllvm-args). No sanitizer: the
# crates under test forbid unsafe code, so what can be found is panics,
# arithmetic overflow (overflow checks on), debug assertions, hangs
# (-timeout) and runaway memory (-rss_limit_mb).
#
# SECONDS per target (default 120). Corpus in fuzz/corpus/<target> (seeded
# from fuzz/seeds/<target>), crashes in fuzz/artifacts/<target>/. Exits 1
# if any target found a crash. Not part of `cargo test`.
set -euo pipefail
secs="${1:-120}"
shift || true
here="$(cd "$(dirname "$0")" && pwd)"
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(candump frames raw_csv config)
triple="$(rustc -vV | sed -n 's/^host: //p')"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
# the flags go to the target only (--target): build scripts stay uninstrumented
export RUSTFLAGS="--cfg fuzzing -Cpasses=sancov-module \
 -Cllvm-args=-sanitizer-coverage-level=4 \
 -Cllvm-args=-sanitizer-coverage-inline-8bit-counters \
 -Cllvm-args=-sanitizer-coverage-pc-table \
 -Cllvm-args=-sanitizer-coverage-trace-compares \
 -Cdebug-assertions -Coverflow-checks"
(cd "$here" && cargo build --release --target "$triple" --bins)
bin="$CARGO_TARGET_DIR/$triple/release"
status=0
summary=()
for t in "${targets[@]}"; do
  corpus="$here/corpus/$t"
  art="$here/artifacts/$t"
  mkdir -p "$corpus" "$art"
  log="$art/last-run.log"
  echo "== $t: ${secs} s"
  set +e
  "$bin/$t" "$corpus" "$here/seeds/$t" \
    -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -max_len=4096 \
    -print_final_stats=1 -artifact_prefix="$art/" >"$log" 2>&1
  rc=$?
  set -e
  runs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
  cov="$(grep -o 'cov: [0-9]*' "$log" | tail -1 || true)"
  crashes="$(find "$art" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l)"
  summary+=("$t: ${runs:-?} executions in ${secs} s, ${cov:-cov: ?}, exit $rc, artifacts $crashes")
  if [ "$rc" -ne 0 ]; then
    status=1
    grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -20 || true
  fi
done
echo "== summary"
printf '%s\n' "${summary[@]}"
exit "$status"
