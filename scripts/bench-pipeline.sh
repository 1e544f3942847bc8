#!/usr/bin/env bash
# Pipeline overhead benchmark (issue: supervisor): the default scenario through the six
# supervised processes next to `smsnav estimate` in-process, same build, same machine, in one
# run, alternating, --repeats times each; then the per-hop latency (send → receive, from the
# processes' "input latency" log lines) of the as-fast-as-possible runs and of one paced run
# (real-time factor 1, --paced-s simulated seconds), where queueing does not hide it.
#
#   bash scripts/bench-pipeline.sh [--repeats N] [--paced-s S]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/smsnav-target}"
repeats=3
paced_s=30
while [ $# -gt 0 ]; do
  case "$1" in
    --repeats) repeats="$2"; shift 2 ;;
    --paced-s) paced_s="$2"; shift 2 ;;
    *) echo "usage: $0 [--repeats N] [--paced-s S]" >&2; exit 2 ;;
  esac
done
cargo build --release --workspace --all-targets --locked >/dev/null 2>&1 ||
  cargo build --release --workspace --all-targets --locked
bin="$CARGO_TARGET_DIR/release"
work=$(mktemp -d /tmp/smsnav-bench-pipeline.XXXXXX)
trap 'rm -rf "$work"' EXIT

wall() { # prints the wall time of "$@", s
  local t0 t1
  t0=$(date +%s.%N)
  "$@" >"$work/last.log" 2>&1 || { cat "$work/last.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  python3 -c "print(f'{$t1 - $t0:.2f}')"
}

echo "default scenario (600 s), as fast as possible, $repeats× each, alternating"
: >"$work/walls"
for k in $(seq 1 "$repeats"); do
  p=$(wall "$bin/smsnav-supervisor" configs/default.toml --output-dir "$work/runs" --run-id "bench-$k" --progress off)
  i=$(wall "$bin/smsnav" estimate configs/default.toml --out "$work/inproc-$k" --no-bound)
  echo "  pass $k: pipeline $p s, in-process $i s"
  echo "$p $i" >>"$work/walls"
done

# the shortened scenario lives in the work directory: its URDF path made absolute
sed -e "s/^duration_s = .*/duration_s = $paced_s.0/" \
  -e "s|^urdf = \"robots/|urdf = \"$PWD/configs/robots/|" configs/default.toml >"$work/paced.toml"
echo "paced run: $paced_s s simulated at real-time factor 1"
"$bin/smsnav-supervisor" "$work/paced.toml" --output-dir "$work/runs" --run-id bench-paced \
  --real-time-factor 1 --progress off >"$work/paced.log" 2>&1 || { cat "$work/paced.log" >&2; exit 1; }

python3 - "$work" "$repeats" <<'EOF'
import re, statistics, sys, pathlib
work, repeats = pathlib.Path(sys.argv[1]), int(sys.argv[2])
walls = [tuple(map(float, l.split())) for l in (work / "walls").read_text().split("\n") if l]
p = statistics.median(w[0] for w in walls)
i = statistics.median(w[1] for w in walls)
print(f"\nmedian wall: pipeline {p:.2f} s, in-process {i:.2f} s, ratio {p / i:.3f} "
      f"(acceptance ≤ 1.10, goal ≤ 1.05)")
line = re.compile(r'input latency stream="(\w+)" n=(\d+) p50_us=(\d+) p99_us=(\d+) max_us=(\d+)')
def hops(run):
    rows = []
    for log in sorted((work / "runs" / run / "logs").glob("*.log")):
        for m in line.finditer(log.read_text()):
            rows.append((m[1], log.stem, int(m[2]), int(m[3]), int(m[4]), int(m[5])))
    return rows
for title, run in [("as fast as possible (pass 1)", "bench-1"), ("paced, real-time factor 1", "bench-paced")]:
    print(f"\nper-hop latency, {title}: send → receive, µs")
    print(f"  {'stream':<12} {'consumer':<10} {'samples':>8} {'median':>8} {'p99':>8} {'max':>8}")
    for s, c, n, p50, p99, mx in hops(run):
        if s != "health":
            print(f"  {s:<12} {c:<10} {n:>8} {p50:>8} {p99:>8} {mx:>8}")
EOF
