#!/usr/bin/env bash
# Multibody benchmark, smsnav next to Pinocchio 4.1 in one run on this machine.
# Builds benches/pinocchio_bench.cpp against the `pin` wheel's own headers and libraries (in a
# virtual environment under the build directory), runs the criterion benchmark of
# shared/multibody and the Pinocchio benchmark back to back, and prints ns/call and the ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/smsnav-target}"
venv="$CARGO_TARGET_DIR/bench-venv"
req=tests/oracle/bench-requirements.txt
if [ ! -x "$venv/bin/python" ] || ! cmp -s "$req" "$venv/.requirements"; then
  python3 -m venv --clear "$venv"
  "$venv/bin/pip" install -q -r "$req"
  cp "$req" "$venv/.requirements"
fi
prefix=$("$venv/bin/python" -c 'import sys,glob; print(glob.glob(sys.prefix + "/lib/python3*/site-packages/cmeel.prefix")[0])')
panda="$prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
bin="$CARGO_TARGET_DIR/pinocchio-bench"
src=shared/multibody/benches/pinocchio_bench.cpp
if [ ! -x "$bin" ] || [ "$src" -nt "$bin" ]; then
  echo "building the Pinocchio benchmark (about 2 minutes)…"
  # the compile definitions Pinocchio's exported CMake targets require
  g++ -O3 -DNDEBUG -std=c++17 \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
    -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DPINOCCHIO_WITH_URDFDOM \
    -I"$prefix/include" -I"$prefix/include/eigen3" -I"$prefix/include/urdfdom_headers" -I"$prefix/include/urdfdom" \
    "$src" -o "$bin" -L"$prefix/lib" -lpinocchio_parsers -lpinocchio_default -Wl,-rpath,"$prefix/lib"
fi
SMSNAV_PANDA_URDF="$panda" cargo bench -p smsnav-multibody --bench dynamics -- --warm-up-time 1 --measurement-time 5 >/dev/null
"$bin" configs/robots/chaser.urdf "$panda" > "$CARGO_TARGET_DIR/pinocchio-bench.txt"
python3 - "$CARGO_TARGET_DIR" <<'PY'
import json, sys, pathlib
target = pathlib.Path(sys.argv[1])
pin = {}
for line in (target / "pinocchio-bench.txt").read_text().split("\n"):
    if line.strip():
        robot, op, ns = line.split()
        pin[(robot, op)] = float(ns)
print(f"{'case':34s} {'smsnav ns':>10s} {'Pinocchio ns':>13s} {'ratio':>7s}")
for (robot, op), p in pin.items():
    name = f"{robot} {op}"
    est = json.loads((target / "criterion" / name / "new" / "estimates.json").read_text())
    ours = est["median"]["point_estimate"]
    print(f"{name:34s} {ours:10.0f} {p:13.0f} {ours / p:7.2f}")
print("ratio = smsnav / Pinocchio (< 1: smsnav faster); Pinocchio: best of 5 loops, smsnav: criterion median")
PY
