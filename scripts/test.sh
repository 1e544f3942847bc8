#!/usr/bin/env bash
# smsnav test entry point (the README's test command; .ci/run calls it).
# Installs what it needs, then: format check, clippy (-D warnings), release build of every
# target (binaries and tests in one feature set, so nextest and scripts/launch.sh reuse it),
# the Pinocchio and OpenCV oracles (Python, own virtual environment, which also holds the
# rerun-sdk that reads the recordings back), and every Rust test (unit, property, fuzz,
# multi-process) with cargo-nextest, release profile.
set -euo pipefail
cd "$(dirname "$0")/.."

# One persistent build directory outside the clone, so repeated runs reuse the build.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/smsnav-target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

need_component() {
  if ! cargo "$1" --version >/dev/null 2>&1; then
    rustup component add "$2"
  fi
}
need_component fmt rustfmt
need_component clippy clippy
if ! cargo nextest --version >/dev/null 2>&1; then
  cargo install --locked cargo-nextest
fi

step() { printf '\n== %s ==\n' "$*"; }

step "format"
cargo fmt --all -- --check
step "clippy"
cargo clippy --release --workspace --all-targets --locked -- -D warnings
step "build"
cargo build --release --workspace --all-targets --locked
step "oracles: multibody vs Pinocchio 4.1, camera vs OpenCV (their own virtual environment)"
python3 tests/oracle/pinocchio_oracle.py --smsnav "$CARGO_TARGET_DIR/release/smsnav"
python3 tests/oracle/opencv_oracle.py --smsnav "$CARGO_TARGET_DIR/release/smsnav"
step "figure: visible markers over the default scenario (the paper's Fig. 5)"
mkdir -p "$CARGO_TARGET_DIR/figures"
"$CARGO_TARGET_DIR/release/smsnav" visibility configs/default.toml > "$CARGO_TARGET_DIR/figures/visibility.csv"
python3 tests/oracle/plot_visibility.py --csv "$CARGO_TARGET_DIR/figures/visibility.csv" \
  --png "$CARGO_TARGET_DIR/figures/visible_markers.png"
step "figures: the estimator on the default scenario (the paper's Figs. 6 and 7)"
"$CARGO_TARGET_DIR/release/smsnav" estimate configs/default.toml --out "$CARGO_TARGET_DIR/figures/estimate"
python3 tests/oracle/plot_estimate.py --dir "$CARGO_TARGET_DIR/figures/estimate"
step "figures: a 20-run Monte-Carlo campaign of the default scenario (the paper's Fig. 8 shape)"
rm -rf "$CARGO_TARGET_DIR/figures/campaign"
"$CARGO_TARGET_DIR/release/smsnav" campaign run configs/default.toml --runs 20 --out "$CARGO_TARGET_DIR/figures/campaign"
python3 scripts/plot_campaign.py "$CARGO_TARGET_DIR/figures/campaign"
step "tests"
SMSNAV_BIN_DIR="$CARGO_TARGET_DIR/release" \
  cargo nextest run --release --workspace --locked --no-fail-fast
