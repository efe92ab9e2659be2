#!/usr/bin/env bash
# Soak of the daemon: benches/soak.sh [MINUTES] [RATE_HZ] [EVERY_S]
#   benches/soak.sh 60           # 1 hour at 2 kHz, a row a minute
#   benches/soak.sh 10 10000 60  # 10 minutes at the highest sustained rate here (benches/README.md)
# Runs `rlgd run` on its simulated gyro and prints, per interval, drops,
# latency percentiles, every stage's RSS, stand-ins and the integrated-angle
# error against the simulator's truth; then RSS start/end and a verdict
# (exit 1 on FAIL). See benches/soak.rs and benches/README.md ("soak").
# Run nothing else meanwhile (2 cores): latency is measured.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo bench --bench soak -- --minutes "${1:-60}" --rate-hz "${2:-2000}" --every "${3:-60}"
