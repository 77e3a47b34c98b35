#!/usr/bin/env bash
# One GPU call, ready for the next session (warp and the wheels staged as in
# ../shared/gpu/README.md; written 2026-12-16, not yet run):
# the neighbour list off/on and the particles in the bench's random order / sorted into cell
# order every 100 steps, side by side with the profile, and bytes a particle (issue 16).
set -u
export PYTHONPATH=/tmp/site:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -m warpvdw bench --device cuda --shapes 256x4096 --effects full cohesion \
  --neighbour-lists off on --cell-orders 0 100 --steps 30 --profile --out "$OUT/bench_list.jsonl" 2>&1 \
  | grep -v "^Warp\|^Module" | tee "$OUT/bench_list.txt"
python3 benchmarks/memory.py --device cuda --shape 64x4096 --effects full cohesion 2>&1 \
  | grep -v "^Warp\|^Module" | tee "$OUT/memory.txt"
python3 benchmarks/gpu/cell_width.py --device cuda --shape 256x4096 --mean-density 0.6 9.2 2>&1 \
  | grep -v "^Warp\|^Module" | tee "$OUT/cell_width.txt"
