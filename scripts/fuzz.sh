#!/usr/bin/env bash
# Runs every fuzz target (tests/fuzz.rs: the scenario parser and validator, the URDF loader,
# every shared-memory sample validator) with many cases, bounded in time, and reports the
# executions and findings (a finding is a failing case, shrunk by proptest and printed).
#   scripts/fuzz.sh [CASES_PER_TARGET] [TIME_LIMIT_S]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/smsnav-target}"
cases="${1:-20000}"
limit="${2:-900}"
start=$(date +%s)
set +e
SMSNAV_FUZZ_CASES="$cases" timeout "$limit" cargo test --release --locked --test fuzz -- --test-threads 2 2>&1 | tee /tmp/smsnav-fuzz.log
rc=${PIPESTATUS[0]}
set -e
wall=$(( $(date +%s) - start ))
passed=$(grep -c '\.\.\. ok' /tmp/smsnav-fuzz.log || true)
failed=$(grep -c '\.\.\. FAILED' /tmp/smsnav-fuzz.log || true)
echo "fuzz: 3 targets × $cases cases, ${wall} s; targets without findings: $passed, with findings: $failed (exit $rc)"
exit "$rc"
