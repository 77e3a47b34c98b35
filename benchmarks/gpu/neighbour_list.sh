#!/usr/bin/env bash
# One GPU call (warp and the wheels staged as in ../shared/gpu/README.md), issue 16:
# the neighbour search modes (zplanes: Warp's HashGrid, cells H wide; cells: the engine's cell
# list, cells H/2 wide) with the particles in the bench's random order and sorted into cell
# order every 100 steps, with the profile; the neighbour list off; a liquid-like neighbour count
# (m = 0.25, ~530 within H); the energy-derived capillary force (full_energy) beside the
# tensor's full set; bytes a particle; the density pass alone over each cell width.
# With a copy of an older tree's warpvdw/ in .old_tree/ (carried), its bench runs first, in
# the same call, for a before/after on one card. `neighbour_list.sh quick` leaves out the random
# order, the list off and the memory rows (for a short device budget).
set -u
quick=${1:-}
export PYTHONPATH=/tmp/site:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
source "$(dirname "$0")/quiet.sh"
if [ -d .old_tree/warpvdw ]; then
  (cd .old_tree && PYTHONPATH=/tmp/site:$PWD python3 -m warpvdw bench --device cuda \
    --shapes 256x4096 --effects full cohesion --steps 30 2>&1 | quiet | tee "$OUT/bench_old.txt")
fi
orders="0 100"; [ "$quick" = quick ] && orders=100
python3 -m warpvdw bench --device cuda --shapes 256x4096 --effects full cohesion full_energy \
  --neighbour-modes zplanes cells --cell-orders $orders --steps 30 --profile \
  --out "$OUT/bench_modes.jsonl" 2>&1 | quiet | tee "$OUT/bench_modes.txt"
python3 -m warpvdw bench --device cuda --shapes 64x4096 --effects full cohesion --mass 0.25 \
  --mean-densities 1.7 --neighbour-modes zplanes cells --cell-orders 100 --steps 20 \
  --out "$OUT/bench_modes.jsonl" 2>&1 | quiet | tee -a "$OUT/bench_modes.txt"
[ "$quick" = quick ] || {
python3 -m warpvdw bench --device cuda --shapes 256x4096 --effects full cohesion \
  --neighbour-modes zplanes cells --neighbour-lists off --cell-orders 100 --steps 30 \
  --out "$OUT/bench_modes.jsonl" 2>&1 | quiet | tee -a "$OUT/bench_modes.txt"
python3 benchmarks/memory.py --device cuda --shape 64x4096 --effects full cohesion 2>&1 \
  | quiet | tee "$OUT/memory.txt"
}
python3 benchmarks/gpu/cell_width.py --device cuda --shape 256x4096 --mean-density 0.6 9.2 2>&1 \
  | quiet | tee "$OUT/cell_width.txt"
