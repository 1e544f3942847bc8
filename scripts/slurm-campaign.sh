#!/usr/bin/env bash
# A Monte-Carlo campaign on Slurm: the shards as the tasks of one job array, then a merge job
# that depends on all of them (afterok) and writes the whole campaign's outputs and report.
#
#   bash scripts/slurm-campaign.sh [options] [SCENARIO]
#
# Options (defaults in brackets):
#   --runs N           runs in the campaign [900]
#   --shards N         array tasks (each runs every N-th run) [8]
#   --seed S           campaign seed [1]
#   --out DIR          campaign directory, on a file system every node sees [runs/slurm-campaign]
#   --bin PATH         the smsnav binary, visible from every node [target/release/smsnav]
#   --partition P      Slurm partition [the cluster's default]
#   --account A        Slurm account [none]
#   --cpus N           CPUs per task (rayon uses them all) [2]
#   --time T           time limit per task [01:00:00]
#   --extra "ARGS"     more `smsnav campaign run` options (e.g. "--spin-sigma-deg-s 0.1")
#
# Prints the two job ids. Each task writes DIR/shard-K (resubmitting a failed task resumes it:
# `smsnav campaign resume DIR/shard-K` is what a rerun does when part.bin exists); the merge
# job writes DIR/all: part.bin, runs.csv, stats.csv, manifest.json, report.md, campaign.rrd.
# Logs: DIR/logs. A single-node Slurm to try it on: scripts/slurm-local.sh.
set -euo pipefail

runs=900 shards=8 seed=1 out=runs/slurm-campaign bin=target/release/smsnav
partition="" account="" cpus=2 time=01:00:00 extra="" scenario=configs/default.toml
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --shards) shards="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --bin) bin="$2"; shift 2 ;;
    --partition) partition="$2"; shift 2 ;;
    --account) account="$2"; shift 2 ;;
    --cpus) cpus="$2"; shift 2 ;;
    --time) time="$2"; shift 2 ;;
    --extra) extra="$2"; shift 2 ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    -*) echo "slurm-campaign: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) scenario="$1"; shift ;;
  esac
done
for v in runs shards cpus; do
  if ! [[ "${!v}" =~ ^[1-9][0-9]*$ ]]; then
    echo "slurm-campaign: --$v = ${!v}: allowed an integer ≥ 1" >&2; exit 2
  fi
done
if [ "$shards" -gt "$runs" ]; then
  echo "slurm-campaign: --shards = $shards: allowed ≤ --runs ($runs)" >&2; exit 2
fi
[ -x "$bin" ] || { echo "slurm-campaign: --bin $bin is not an executable (cargo build --release -p smsnav-cli)" >&2; exit 2; }
[ -f "$scenario" ] || { echo "slurm-campaign: scenario $scenario not found" >&2; exit 2; }
command -v sbatch >/dev/null || { echo "slurm-campaign: sbatch not found (no Slurm here?)" >&2; exit 2; }

bin="$(realpath "$bin")" scenario="$(realpath "$scenario")"
mkdir -p "$out/logs"
out="$(realpath "$out")"
common=(--parsable --cpus-per-task="$cpus" --time="$time")
[ -n "$partition" ] && common+=(--partition="$partition")
[ -n "$account" ] && common+=(--account="$account")

# One array task = one shard; a requeued or resubmitted task resumes what its shard has.
array_id=$(sbatch "${common[@]}" --job-name=smsnav-campaign --array=0-$((shards - 1)) \
  --output="$out/logs/shard-%a.out" --wrap "
set -eu
k=\$SLURM_ARRAY_TASK_ID
n=\$SLURM_ARRAY_TASK_COUNT
dir='$out'/shard-\$k
if [ -f \"\$dir/part.bin\" ]; then
  '$bin' campaign resume \"\$dir\"
else
  '$bin' campaign run '$scenario' --runs $runs --seed $seed --shard \$k/\$n --out \"\$dir\" $extra
fi")

shard_dirs=""
for k in $(seq 0 $((shards - 1))); do shard_dirs+=" '$out/shard-$k'"; done
merge_id=$(sbatch "${common[@]}" --job-name=smsnav-merge --dependency=afterok:"$array_id" \
  --output="$out/logs/merge.out" --wrap "
set -eu
'$bin' campaign merge $shard_dirs --out '$out/all'")

echo "array job $array_id ($shards shards of $runs runs), merge job $merge_id (after all of them)"
echo "outputs: $out/all (report.md, campaign.rrd, stats.csv, runs.csv); logs: $out/logs"
