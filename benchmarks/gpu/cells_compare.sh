#!/usr/bin/env bash
# One GPU call, issue 16's step targets, before and after on one card: the `cells` neighbour
# mode of the older tree in .old_run/ (carried; `git archive REV warpvdw benchmarks
# pyproject.toml | tar -x -C .old_run`) and of this one, alternated twice: 2D at 256 x 4096
# (full set and cohesion alone, cell order every 100 steps) and 3D at 64 x 4096; then both
# trees' 2D rows with the profile, the older first. Warp staged first (../shared/gpu/README.md).
set -u
export PYTHONPATH=/tmp/site:$PWD
source "$(dirname "$0")/quiet.sh"
bench() {  # bench TREE [extra args]: the rows of TREE's `warpvdw bench`
  local tree=$1; shift
  (cd "$tree" && PYTHONPATH=/tmp/site:$PWD python3 -m warpvdw bench --device cuda \
    --effects full cohesion --neighbour-modes cells --cell-orders 100 "$@" 2>&1 | quiet)
}
for rep in 1 2; do
  for tree in .old_run .; do
    echo "== $tree, run $rep"
    bench "$tree" --shapes 256x4096 --steps 30 | grep ' x \|command'
    bench "$tree" --shapes 64x4096 --dim 3 --steps 20 | grep ' x '
  done
done | tee "$OUT/cells_compare.txt"
for tree in .old_run .; do
  echo "== $tree, profiled"
  bench "$tree" --shapes 256x4096 --steps 30 --profile
done | tee "$OUT/cells_profile.txt"
