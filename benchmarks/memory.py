"""Device bytes per particle of a batch, per effect set, and the largest batch a card holds.

    python benchmarks/memory.py --device cuda --shape 64x4096 --effects full capillary cohesion
    python benchmarks/memory.py --device cpu --shape 4x4096 --mass 0.25 --h 3 --H 6

Builds the benchmark lattice of `warpvdw.studies.bench.build_batch` (with --mass/--h/--H at
that resolution) and takes one step (every lazily allocated array exists then). On CUDA it
reads the drop of the device's free memory (the allocator's pool released between rows; the
CUDA graph and the grid's sort buffers included). On the CPU it adds up the Warp arrays the
batch holds (the same arrays a GPU batch allocates) and the hash grid's own buffers, as Warp
sizes them (`warp/native/hashgrid.cpp`: 1.5 x the points, doubled for the sort: 24 bytes a
point, 24 more with groups, 8 a cell). It prints bytes a particle with the neighbour list on
and off, the list's capacity, the planner's estimate
(`warpvdw.sweep.resources.device_bytes_per_particle`) and the particles that fit on
``--card-gib`` (CPU; on CUDA the free memory) at that rate.
"""

import argparse
import gc
import shlex
import sys

import numpy as np
import warp as wp

from warpvdw.engine.batch import Batch
from warpvdw.engine.device import device_description, resolve_device
from warpvdw.engine.neighbours import NEIGHBOUR_MODES
from warpvdw.engine.physics import Effects, Physics
from warpvdw.scenes.initial import _lattice
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.studies.bench import EFFECT_SETS, NEIGHBOUR_LISTS, parse_shape
from warpvdw.sweep.resources import device_bytes_per_particle


def build(R, N, effect_set, device, mass, h, H, listed, mode="auto"):
    eff_over, phys_over = EFFECT_SETS[effect_set]
    params = SceneParameters(n_particles=N, mean_density=0.6, aspect_ratio=1.0, mass=mass, h=h, H=H)
    box = params.box_lengths()
    one = _lattice(N, np.zeros(2), box, np.random.default_rng(0))
    physics = Physics(h=h, H=H, **phys_over)
    batch = Batch(np.broadcast_to(one, (R,) + one.shape), None, temperature=0.8, box=box,
                  masses=mass, target_temperature=0.8, gradient_coefficient=1.0, physics=physics,
                  effects=Effects(**eff_over), dt=0.005, device=device,
                  neighbour_list=NEIGHBOUR_LISTS[listed], neighbour_mode=mode)
    return batch, params


def held_arrays(obj, seen=None, depth=0) -> dict[int, int]:
    """{pointer: bytes} of every Warp array reachable from ``obj`` through attributes, lists,
    tuples and dicts of warpvdw objects (depth <= 4)."""
    seen = {} if seen is None else seen
    if isinstance(obj, wp.array):
        if obj.ptr:
            seen[obj.ptr] = obj.capacity
        return seen
    if depth > 4 or id(obj) in seen.setdefault("_visited", set()):
        return seen
    seen["_visited"].add(id(obj))
    if isinstance(obj, (list, tuple)):
        children = obj
    elif isinstance(obj, dict):
        children = obj.values()
    elif type(obj).__module__.startswith("warpvdw"):
        children = vars(obj).values() if hasattr(obj, "__dict__") else ()
    else:
        return seen
    for child in children:
        held_arrays(child, seen, depth + 1)
    return seen


def counted_bytes(batch) -> int:
    """The batch's Warp arrays and its hash grid's buffers (bytes)."""
    arrays = held_arrays(batch)
    arrays.pop("_visited", None)
    grid = batch.grid
    if grid.mode == "cells":       # the cell list's arrays sit in a Warp struct
        cl = grid.cell_list
        return sum(arrays.values()) + cl.order.capacity + cl.start.capacity
    points = 24 + (24 if grid.mode == "groups" else 0)
    cells = int(np.prod(grid.grid_dims))
    return sum(arrays.values()) + int(1.5 * batch.n_total) * points + 8 * cells


def used_bytes(R, N, effect_set, device, mass, h, H, listed, mode="auto"):
    if wp.get_device(device).is_cpu:
        batch, params = build(R, N, effect_set, device, mass, h, H, listed, mode)
        batch.step(1)
        return counted_bytes(batch), batch.neighbour_list.capacity, params
    gc.collect()
    wp.synchronize_device(device)
    free0 = wp.get_device(device).free_memory
    batch, params = build(R, N, effect_set, device, mass, h, H, listed, mode)
    batch.step(1)
    wp.synchronize_device(device)
    used = free0 - wp.get_device(device).free_memory
    out = used, batch.neighbour_list.capacity, params
    del batch
    gc.collect()
    wp.synchronize_device(device)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/memory.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--shape", type=parse_shape, default=(64, 4096))
    ap.add_argument("--effects", nargs="+", choices=list(EFFECT_SETS), default=list(EFFECT_SETS))
    ap.add_argument("--mass", type=float, default=1.0)
    ap.add_argument("--h", type=float, default=2.5)
    ap.add_argument("--H", type=float, default=5.0)
    ap.add_argument("--neighbour-modes", nargs="+", choices=["auto", *NEIGHBOUR_MODES],
                    default=["auto"], help="Batch's neighbour_mode (default auto)")
    ap.add_argument("--card-gib", type=float, default=80.0,
                    help="the card the largest batch is sized for (CPU runs; CUDA: free memory)")
    args = ap.parse_args(argv)
    device = resolve_device(args.device)
    cpu = wp.get_device(device).is_cpu
    if not cpu and wp.is_mempool_enabled(device):
        wp.set_mempool_release_threshold(device, 0)    # freed rows go back to the device
    R, N = args.shape
    print(f"command: python benchmarks/memory.py {' '.join(shlex.quote(a) for a in (argv or sys.argv[1:]))}")
    room = args.card_gib * 2**30 if cpu else wp.get_device(device).free_memory
    print(f"device:  {device_description(device)}"
          + (f" (arrays counted; sized for a {args.card_gib:g} GiB card)" if cpu
             else f", free {room / 2**30:.1f} GiB"))
    print(f"{'effects':>11} {'mode':>7} {'list':>4} {'capacity':>8} {'bytes/particle':>15} "
          f"{'planner':>8} {'largest batch (particles)':>26}")
    for eff in args.effects:
        for mode in args.neighbour_modes:
            for listed in ("on", "off"):
                used, capacity, params = used_bytes(R, N, eff, device, args.mass, args.h, args.H,
                                                    listed, mode)
                per = used / (R * N)
                fits = int(room / per) if per > 0 else 0
                print(f"{eff:>11} {mode:>7} {listed if capacity else 'off':>4} {capacity:>8} "
                      f"{per:>15.0f} {device_bytes_per_particle(params):>8} {fits:>26,}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
