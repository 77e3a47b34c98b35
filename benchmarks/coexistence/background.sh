#!/usr/bin/env bash
# On the GPU machine: run a sweep in the background so that it outlives the device tool's
# 10-minute call, and wait for it up to WAIT_S seconds. Call it again (same arguments) in the
# next call: it finds the run still going, or restarts it (the run resumes from its
# checkpoints) if the machine killed it. Once the run has ended it is analysed. Every call
# packs the finished batch files, the logs and the report (once there) into $OUT/runs/.
#
#   benchmarks/coexistence/background.sh WAIT_S NAME SWEEP.yaml [--set KEY=VALUE ...]
#
# The code is copied once to /tmp/code, so later calls' copies of the tree do not change a
# running sweep. Warp and the other wheels must be staged first (../shared/gpu/README.md).
set -u
wait_s=$1; name=$2; sweep=$3; shift 3
overrides=""   # passed to warpvdw run, quoted for the inner shell (none: no empty argument)
[ $# -eq 0 ] || overrides=$(printf " %q" "$@")
export PYTHONPATH=/tmp/site:/tmp/code
runs=/tmp/runs; rc_file=$runs/$name.rc; log=$runs/$name.log
mkdir -p "$runs" "$OUT/runs"
[ -d /tmp/code ] || { mkdir -p /tmp/code && cp -r warpvdw sweeps benchmarks pyproject.toml /tmp/code/; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$runs/gpu.txt"
if [ ! -f "$rc_file" ] && ! pgrep -f "warpvdw run $sweep" > /dev/null; then
  echo "start $(date -u +%FT%TZ) $(date +%s.%N)" >> "$runs/$name.segments"
  setsid bash -c "cd /tmp/code && python3 -m warpvdw run $sweep --out $runs/$name --device cuda \
    --quiet $overrides >> $log 2>&1; echo \$? > $rc_file; echo \"end \$(date -u +%FT%TZ) \$(date +%s.%N)\" \
    >> $runs/$name.segments" < /dev/null > /dev/null 2>&1 &
fi
t0=$(date +%s)
while [ ! -f "$rc_file" ] && [ $(( $(date +%s) - t0 )) -lt "$wait_s" ]; do sleep 5; done
cat "$runs/$name.segments"; grep -v "Warning\|warn(" "$log" | tail -4
ls "$runs/$name/batches" 2>/dev/null | tr '\n' ' '; echo
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
if [ -f "$rc_file" ]; then
  echo "rc $(cat "$rc_file")"
  (cd /tmp/code && python3 -m warpvdw analyze "$runs/$name" --out "$runs/$name/report") \
    > "$runs/$name.analyze.log" 2>&1
  grep -v "^[a-z_]*: /tmp" "$runs/$name.analyze.log" | tail -14
fi
# every call packs what there is (finished batches, logs, the report once analysed), so a run
# that the device time cuts short still returns its finished batches
# (the log may grow while it is read: tar then exits 1, which must not skip the batches)
(cd "$runs" && tar czf "$OUT/runs/reports_logs.tar.gz" --ignore-failed-read \
  --warning=no-file-changed ./*.txt ./*.log ./*.segments ./*/report ./*/manifest.json \
  ./*/index.csv; tar czf "$OUT/runs/batches.tar.gz" --ignore-failed-read ./*/batches/*.nc) \
  2>/dev/null
ls -l "$OUT/runs"
