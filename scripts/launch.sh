#!/usr/bin/env bash
# smsnav launch command (the README's first command): runs a scenario through the whole
# pipeline under the supervisor, as fast as possible, and says where the recording and the
# summary are and how to open them.
#
#   scripts/launch.sh [SCENARIO] [--seed N] [--real-time-factor X] [--run-id ID]
#
# On a fresh machine it installs what it needs (a Rust toolchain via rustup if cargo is
# missing), builds the release binaries into $CARGO_TARGET_DIR (default /var/tmp/smsnav-target,
# shared with the test command), then runs smsnav-supervisor. Exit codes: those of the
# supervisor (0 complete, 1 the run could not complete, 2 bad input).
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
  exit "${1:-0}"
}

scenario=configs/default.toml
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage 0 ;;
    --seed|--real-time-factor|--run-id)
      [ $# -ge 2 ] || { echo "error: $1 needs a value" >&2; usage 2; }
      args+=("$1" "$2"); shift 2 ;;
    -*) echo "error: unknown option $1" >&2; usage 2 ;;
    *) scenario="$1"; shift ;;
  esac
done
[ -f "$scenario" ] || { echo "error: scenario $scenario not found" >&2; exit 2; }

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/smsnav-target}"
if ! command -v cargo >/dev/null 2>&1; then
  if [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
  else
    echo "installing the Rust toolchain (rustup)…" >&2
    curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal
    export PATH="$HOME/.cargo/bin:$PATH"
  fi
fi
echo "building (release; the first build takes a while)…" >&2
# the same feature set as the test command's build, so the two share one build
cargo build --release --workspace --all-targets --locked --quiet
exec "$CARGO_TARGET_DIR/release/smsnav-supervisor" "$scenario" "${args[@]}"
