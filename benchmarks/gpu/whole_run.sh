#!/usr/bin/env bash
# One GPU call, issue 16's "whole run >= 85 % of the step": benchmarks/gpu/quench_256.yaml
# (one batch of 256 x 4096) run with the field analyses in the runner's process and on worker
# processes (scene.analysis_workers = 0, auto), each run's stepping against its wall time
# (benchmarks/whole_run.py), and one sample's cost part by part (benchmarks/sample_cost.py).
# Warp and the sweep's wheels staged first (../shared/gpu/README.md; carry [".whl"]).
set -u
export PYTHONPATH=/tmp/site:$PWD
source "$(dirname "$0")/quiet.sh"
# first a short run of the same kernels, so that neither timed run pays their compilation
python3 -m warpvdw run benchmarks/gpu/quench_256.yaml --out /tmp/runs/quench_256_warm \
  --device cuda --quiet --set replicas=1 --set steps=200 2>&1 | quiet | tail -1
for aw in 0 auto; do
  d=/tmp/runs/quench_256_$aw; rm -rf "$d"
  t0=$(date +%s.%N)
  python3 -m warpvdw run benchmarks/gpu/quench_256.yaml --out "$d" --device cuda --quiet \
    --set scene.analysis_workers=$aw 2>&1 | quiet | tail -3
  t1=$(date +%s.%N)
  echo "analysis_workers=$aw: warpvdw run wall $(python3 -c "print(round($t1 - $t0, 1))") s"
  python3 benchmarks/whole_run.py "$d" --wall "$(python3 -c "print($t1 - $t0)")" 2>&1 | quiet \
    | tee "$OUT/whole_run_$aw.txt"
done
python3 benchmarks/sample_cost.py benchmarks/gpu/quench_256.yaml --device cuda 2>&1 | quiet \
  | tee "$OUT/sample_cost.txt"
