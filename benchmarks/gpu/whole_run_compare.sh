#!/usr/bin/env bash
# One GPU call, issue 16's "whole run >= 85 % of the step", before and after on one card: the
# older tree in .old_run/ (carried; `git archive REV warpvdw benchmarks pyproject.toml | tar -x
# -C .old_run`) and this one, each running benchmarks/gpu/quench_256.yaml (one batch of 256 x
# 4096, analysis_workers auto) twice, alternated, each run's stepping against its wall time
# (benchmarks/whole_run.py); then this tree's run under cProfile (the runner's process: where
# the host time outside the stepping goes, top entries in $OUT/profile.txt), one sample's cost
# part by part (benchmarks/sample_cost.py) and, with `long`, the same batch for 10x the steps.
# Warp and the sweep's wheels staged first (../shared/gpu/README.md; carry [".whl", ".old_run"]).
set -u
long=${1:-}
export PYTHONPATH=/tmp/site:$PWD
source "$(dirname "$0")/quiet.sh"
here=$PWD
run() {  # run TREE NAME [--set ...]: one timed `warpvdw run` of the quench batch from TREE
  local tree=$1 name=$2; shift 2
  local d=/tmp/runs/$name; rm -rf "$d"
  local t0 t1
  t0=$(date +%s.%N)
  (cd "$tree" && PYTHONPATH=/tmp/site:$PWD python3 -m warpvdw run benchmarks/gpu/quench_256.yaml \
    --out "$d" --device cuda --quiet "$@" 2>&1 | quiet | tail -1 >/dev/null)
  t1=$(date +%s.%N)
  echo "$name: warpvdw run wall $(python3 -c "print(round($t1 - $t0, 1))") s"
  python3 "$here/benchmarks/whole_run.py" "$d" --wall "$(python3 -c "print($t1 - $t0)")" 2>&1 \
    | quiet | tail -2 | tee "$OUT/whole_run_$name.txt"
}
# first a short run of each tree's kernels, so that no timed run pays their compilation
for tree in .old_run .; do
  run "$tree" "warm_$(basename "$(realpath "$tree")")" --set replicas=1 --set steps=200 >/dev/null
done
for rep in 1 2; do
  run .old_run "old_$rep"
  run . "new_$rep"
done
python3 -m cProfile -o "$OUT/run.prof" -m warpvdw run benchmarks/gpu/quench_256.yaml \
  --out /tmp/runs/profiled --device cuda --quiet 2>&1 | quiet | tail -1 >/dev/null
python3 -c "import pstats; pstats.Stats('$OUT/run.prof').sort_stats('cumulative').print_stats(60)" \
  > "$OUT/profile.txt" 2>&1
python3 benchmarks/sample_cost.py benchmarks/gpu/quench_256.yaml --device cuda 2>&1 | quiet \
  | tee "$OUT/sample_cost.txt"
if [ "$long" = long ]; then
  run . new_long --set steps=20000
fi
