#!/usr/bin/env bash
# Run sweep files on the GPU machine one after the other and collect what comes back.
#
#   CODE=/tmp/code benchmarks/coexistence/run_gpu.sh BUDGET_SECONDS SWEEP.yaml ...
#
# Each sweep runs with `warpvdw run ... --device cuda` into /tmp/runs/<name> (resumable: a
# sweep cut at the budget continues from its checkpoints when the script is run again) and
# is analysed with `warpvdw analyze`. Wall times go to /tmp/runs/timing.txt, one line per
# segment. At the end, reports, manifests and logs are packed into
# $OUT/runs/reports_logs.tar.gz and the batch files into $OUT/runs/batches.tar.gz.
# Warp and the other wheels must be staged first (../shared/gpu/README.md).
set -u
budget=$1; shift
code=${CODE:-$PWD}
export PYTHONPATH=/tmp/site:$code
mkdir -p /tmp/runs "$OUT/runs"
start=$(date +%s)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > /tmp/runs/gpu.txt
for f in "$@"; do
  name=$(basename "$f" .yaml)
  left=$(( budget - ($(date +%s) - start) ))
  if [ "$left" -lt 20 ]; then echo "budget spent before $name"; break; fi
  t0=$(date +%s.%N)
  (cd "$code" && timeout "$left" python3 -m warpvdw run "$f" --out "/tmp/runs/$name" --device cuda --quiet) \
    > "/tmp/runs/$name.log" 2>&1
  rc=$?
  t1=$(date +%s.%N)
  echo "$name rc=$rc wall_s=$(python3 -c "print(round($t1 - $t0, 1))") at $(date -u +%FT%TZ)" | tee -a /tmp/runs/timing.txt
  grep -v "Warning\|warn(" "/tmp/runs/$name.log" | tail -6
  if [ "$rc" -le 1 ]; then
    (cd "$code" && python3 -m warpvdw analyze "/tmp/runs/$name" --out "/tmp/runs/$name/report") \
      > "/tmp/runs/$name.analyze.log" 2>&1
    grep -v "^[a-z_]*: /tmp" "/tmp/runs/$name.analyze.log" | tail -14
  fi
done
# Two archives, not a tree: the device tool brings back only so many files and folder levels.
(cd /tmp/runs && tar czf "$OUT/runs/reports_logs.tar.gz" ./*.txt ./*.log ./*/report ./*/manifest.json \
  && tar czf "$OUT/runs/batches.tar.gz" ./*/batches) 2>/dev/null
echo "total $(( $(date +%s) - start )) s"
