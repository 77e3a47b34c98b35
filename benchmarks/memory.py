"""Device bytes per particle of a batch, per effect set, and the largest batch the card holds.

    python benchmarks/memory.py --device cuda --shape 64x4096 --effects full capillary cohesion
    python benchmarks/memory.py --device cuda --shape 64x8266 --mass 0.25 --h 3 --H 6

Builds the benchmark batch of `warpvdw.studies.bench.build_batch` (or, with --mass/--h/--H, the
same lattice at that resolution), takes one step (every lazily allocated array, the graph and
the grid exist then) and reads the drop of the device's free memory (CUDA; the allocator's
pool is released between rows). It prints bytes a particle with the neighbour list on and
off, the list's share, the estimate the sweep planner uses
(`warpvdw.sweep.resources.device_bytes_per_particle`) and the particles that fit in the free
memory at that rate.
"""

import argparse
import gc
import shlex
import sys

import numpy as np
import warp as wp

from warpvdw.engine.batch import Batch
from warpvdw.engine.device import device_description, resolve_device
from warpvdw.engine.physics import Effects, Physics
from warpvdw.scenes.initial import _lattice
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.studies.bench import EFFECT_SETS, NEIGHBOUR_LISTS, parse_shape
from warpvdw.sweep.resources import device_bytes_per_particle


def build(R, N, effect_set, device, mass, h, H, listed):
    eff_over, phys_over = EFFECT_SETS[effect_set]
    params = SceneParameters(n_particles=N, mean_density=0.6, aspect_ratio=1.0, mass=mass, h=h, H=H)
    box = params.box_lengths()
    one = _lattice(N, np.zeros(2), box, np.random.default_rng(0))
    physics = Physics(h=h, H=H, **phys_over)
    batch = Batch(np.broadcast_to(one, (R,) + one.shape), None, temperature=0.8, box=box,
                  masses=mass, target_temperature=0.8, gradient_coefficient=1.0, physics=physics,
                  effects=Effects(**eff_over), dt=0.005, device=device,
                  neighbour_list=NEIGHBOUR_LISTS[listed])
    return batch, params


def used_bytes(R, N, effect_set, device, mass, h, H, listed):
    gc.collect()
    wp.synchronize_device(device)
    free0 = wp.get_device(device).free_memory
    batch, params = build(R, N, effect_set, device, mass, h, H, listed)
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
    args = ap.parse_args(argv)
    device = resolve_device(args.device)
    if wp.get_device(device).is_cpu:
        print("error: --device: the free-memory reading needs a CUDA device", file=sys.stderr)
        return 2
    if wp.is_mempool_enabled(device):
        wp.set_mempool_release_threshold(device, 0)    # freed rows go back to the device
    R, N = args.shape
    print(f"command: python benchmarks/memory.py {' '.join(shlex.quote(a) for a in (argv or sys.argv[1:]))}")
    print(f"device:  {device_description(device)}, free {wp.get_device(device).free_memory / 2**30:.1f} GiB")
    print(f"{'effects':>11} {'list':>4} {'capacity':>8} {'bytes/particle':>15} {'planner':>8} "
          f"{'largest batch (particles)':>26}")
    for eff in args.effects:
        for listed in ("on", "off"):
            used, capacity, params = used_bytes(R, N, eff, device, args.mass, args.h, args.H, listed)
            per = used / (R * N)
            fits = int(wp.get_device(device).free_memory / per) if per > 0 else 0
            print(f"{eff:>11} {listed if capacity else 'off':>4} {capacity:>8} {per:>15.0f} "
                  f"{device_bytes_per_particle(params):>8} {fits:>26,}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
