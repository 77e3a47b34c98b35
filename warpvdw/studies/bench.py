"""Throughput benchmark: time per step and particle-steps per second of a batch.

    warpvdw bench --device cpu --shapes 1x400 16x400 64x400
    warpvdw bench --device cuda --shapes 1x1048576 256x4096 4096x256 \
        --effects full cohesion capillary isothermal --integrators verlet rk4 \
        --precisions float32 float64

Each row builds a batch of R replicas of N particles (a jittered lattice at mean density 0.6,
T = 0.8, h = 2.5, H = 5, the quench state right after the quench; its points stored in random
order, as in a fluid that has flowed; ``--cell-orders 50`` sorts them every 50 steps, the first
sort falling in the warm-up and one sort's cost printed apart), runs ``--warmup`` steps
(kernel compilation, first grid build), then times ``--steps`` steps with the device
synchronised before and after. It prints the command, the device and a table, and appends
JSON lines to ``--out`` when given.
"""

import argparse
import json
import shlex
import sys
import time

import numpy as np

from warpvdw.engine.batch import Batch
from warpvdw.engine.device import device_description, resolve_device
from warpvdw.engine.neighbours import DEFAULT_MODE, NEIGHBOUR_MODES
from warpvdw.engine.physics import Effects, Physics
from warpvdw.scenes.initial import _lattice
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.studies.baseline import NumpyReplica

EFFECT_SETS = {
    # name: (Effects overrides, Physics overrides)
    "full": (dict(cohesion=True, capillary=True, viscosity=True, conduction=True, thermostat=True),
             dict(eta=0.1, conductivity=2.0)),
    "isothermal": (dict(cohesion=True, capillary=True, viscosity=True, conduction=False, thermostat=True),
                   dict(eta=0.1)),
    "capillary": (dict(cohesion=True, capillary=True, thermostat=False), dict()),
    # the full set with the energy-derived capillary force in place of the tensor
    "full_energy": (dict(cohesion=True, capillary_energy=True, viscosity=True, conduction=True,
                         thermostat=True), dict(eta=0.1, conductivity=2.0, capillary_form="energy")),
    "cohesion": (dict(cohesion=True, thermostat=False), dict()),
}

#: --neighbour-lists choices: Batch(neighbour_list=...)
NEIGHBOUR_LISTS = {"on": True, "off": False}


def build_batch(n_replicas: int, n_particles: int, effect_set: str, integrator: str,
                precision: str, device: str, neighbour_mode: str = "zplanes", dt: float = 0.02,
                H_over_h: float = 2.0, mean_density: float = 0.6, neighbour_list: str = "on",
                cell_order_every: int = 0, mass: float = 1.0, dim: int = 2):
    """A benchmark batch (see the module docstring); ``H_over_h``, ``mean_density`` (mass per
    unit area) and ``mass`` (of a particle) set the neighbour count (about pi H^2 rho / m
    within H in 2D); ``neighbour_list`` is one of `NEIGHBOUR_LISTS` (`Batch`'s
    ``neighbour_list``); ``cell_order_every`` is `Batch`'s; ``dim``: 2 or 3 (in 3D the
    density is per unit volume)."""
    eff_over, phys_over = EFFECT_SETS[effect_set]
    params = SceneParameters(n_particles=n_particles, mean_density=mean_density, aspect_ratio=1.0,
                             H=2.5 * H_over_h, mass=mass, dim=dim)
    box = params.box_lengths()
    rng = np.random.default_rng(0)
    one = _lattice(n_particles, np.zeros(dim), box, rng)
    positions = np.broadcast_to(one, (n_replicas,) + one.shape)
    physics = Physics(dim=dim, h=2.5, H=2.5 * H_over_h, **phys_over)
    effects = Effects(**eff_over)
    return Batch(positions, None, temperature=0.8, masses=mass, box=box, target_temperature=0.8,
                 gradient_coefficient=1.0, physics=physics, effects=effects, integrator=integrator,
                 dt=dt, device=device, precision=precision, neighbour_mode=neighbour_mode,
                 neighbour_list=NEIGHBOUR_LISTS[neighbour_list], cell_order_every=cell_order_every)


def time_batch(batch, steps: int, warmup: int) -> float:
    """Seconds per step after ``warmup`` steps."""
    import warp as wp

    batch.step(warmup)
    wp.synchronize_device(batch.device)
    t0 = time.perf_counter()
    batch.step(steps)
    wp.synchronize_device(batch.device)
    return (time.perf_counter() - t0) / steps


def profile_batch(batch, steps: int) -> dict[str, float]:
    """Device time per step (ms) of each kernel and grid-build activity over ``steps`` steps,
    from Warp's activity timing (CUDA only). Graph capture is switched off for the measurement,
    so that every launch is timed on its own; the sum is therefore a little above the captured
    wall time. Names are Warp's, with the module hash stripped; largest first."""
    import re

    import warp as wp

    capture = batch.graph_capture
    batch.graph_capture = False
    try:
        batch.step(1)
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        batch.step(steps)
        results = wp.timing_end()
    finally:
        batch.graph_capture = capture
    per_step: dict[str, float] = {}
    for res in results:
        name = re.sub(r"_[0-9a-f]{6,}$", "", res.name)
        per_step[name] = per_step.get(name, 0.0) + res.elapsed / steps
    return dict(sorted(per_step.items(), key=lambda kv: -kv[1]))


def time_baseline(batch, steps: int = 2) -> float:
    """Seconds per step of the NumPy/cKDTree baseline on the batch's replicas (looped)."""
    s = batch.state()
    reps = []
    for r in range(batch.n_replicas):
        rep = NumpyReplica(s["positions"][r], s["velocities"][r], s["internal_energy"][r],
                           s["masses"][r], batch.box, batch.physics, batch.effects,
                           batch.target_temperature[r], batch.gradient_coefficient[r])
        rep.dt = batch.dt
        reps.append(rep)
    for rep in reps:
        rep.step()  # first evaluation, like the engine's warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        for rep in reps:
            rep.step()
    return (time.perf_counter() - t0) / steps


def time_sort(batch, repeats: int = 5) -> float:
    """Seconds of one `Batch.sort_by_cell` (the sort, the permutation and the grid build) of a
    batch that is already in cell order, as a run's batch is at every sort after its first."""
    import warp as wp

    batch.sort_by_cell()
    wp.synchronize_device(batch.device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        batch.sort_by_cell()
    wp.synchronize_device(batch.device)
    return (time.perf_counter() - t0) / repeats


def neighbour_count(batch) -> float:
    """Mean number of neighbours within H of a particle (replica 0)."""
    x = batch.x.numpy()[: batch.n_per_replica].astype(float)[:2048]
    d = x[:, None, :] - batch.x.numpy()[: batch.n_per_replica].astype(float)[None, :, :]
    d -= batch.box * np.round(d / batch.box)
    r2 = (d * d).sum(-1)
    return float(((r2 < batch.physics.H ** 2).sum(1) - 1).mean())


def parse_shape(text: str) -> tuple[int, int]:
    try:
        r, n = text.lower().split("x")
        r, n = int(r), int(n)
        if r < 1 or n < 1:
            raise ValueError
        return r, n
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shapes: got {text!r}; allowed: RxN with R, N >= 1, e.g. 16x400")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="warpvdw bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--shapes", nargs="+", type=parse_shape, default=[(1, 400), (16, 400), (64, 400)])
    parser.add_argument("--effects", nargs="+", choices=list(EFFECT_SETS), default=["full"])
    parser.add_argument("--integrators", nargs="+", choices=["verlet", "rk4"], default=["verlet"])
    parser.add_argument("--precisions", nargs="+", choices=["float32", "float64"], default=["float32"])
    parser.add_argument("--neighbour-modes", nargs="+", choices=list(NEIGHBOUR_MODES),
                        help="default: Batch's auto (cells)")
    parser.add_argument("--dim", type=int, choices=[2, 3], default=2,
                        help="spatial dimension (default 2; in 3D --mean-densities are per "
                             "unit volume)")
    parser.add_argument("--neighbour-lists", nargs="+", choices=list(NEIGHBOUR_LISTS),
                        default=["on"], help="the density pass's neighbour list (default on, as "
                        "in a Batch); on off compares the two")
    parser.add_argument("--cell-orders", type=int, nargs="+", default=[0],
                        help="Batch's cell_order_every: sort the particles into cell order every "
                        "this many steps (0: never, the bench's shuffled order; default 0); the "
                        "table's sort column gives one sort's milliseconds")
    parser.add_argument("--H-over-h", type=float, nargs="+", default=[2.0],
                        help="cohesive over repulsive support radius (neighbour count ~ (H/h)^2)")
    parser.add_argument("--mean-densities", type=float, nargs="+", default=[0.6],
                        help="mean mass density (particle spacing)")
    parser.add_argument("--mass", type=float, default=1.0,
                        help="particle mass (default 1); the particles per unit area are the "
                             "mean density / mass, e.g. --mass 0.25 --mean-densities 1.7 gives "
                             "the ~530 neighbours within H of a liquid at m = 0.25")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--baseline", action="store_true",
                        help="also time the NumPy + scipy cKDTree step (warpvdw.studies.baseline), same rows")
    parser.add_argument("--baseline-max-particles", type=int, default=300_000)
    parser.add_argument("--profile", action="store_true",
                        help="also print the device time of each kernel per step (CUDA only)")
    parser.add_argument("--out", default=None, help="append JSON lines here")
    args = parser.parse_args(argv)
    if args.neighbour_modes is None:
        args.neighbour_modes = [DEFAULT_MODE]
    if args.dim == 3 and "zplanes" in args.neighbour_modes:
        parser.error("--neighbour-modes: got zplanes with --dim 3; allowed in 3D: groups, cells")
    if args.dim == 3 and args.baseline:
        parser.error("--baseline: got --dim 3; allowed: --dim 2 (the NumPy baseline is 2D)")

    device = resolve_device(args.device)
    cmd = "warpvdw bench " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    print(f"command: {cmd}")
    print(f"device:  {device_description(device)}")
    header = (f"{'R x N':>14} {'particles':>10} {'effects':>11} {'integ':>6} {'prec':>7} {'mode':>7} "
              f"{'list':>4} {'sort':>4} {'H/h':>4} {'rho':>4} {'nbrs(H)':>7} {'ms/step':>9} "
              f"{'particle-steps/s':>17} {'sort ms':>8}")
    print(header)
    rows = []
    import itertools

    import warp as wp

    if any(k < 0 for k in args.cell_orders):
        parser.error(f"--cell-orders: got {args.cell_orders}; allowed: integers >= 0")
    for (R, N), ratio, rho0, listed, every in itertools.product(
            args.shapes, args.H_over_h, args.mean_densities, args.neighbour_lists, args.cell_orders):
        for eff in args.effects:
            for integ in args.integrators:
                for prec in args.precisions:
                    for mode in args.neighbour_modes:
                        batch = build_batch(R, N, eff, integ, prec, device, mode,
                                            H_over_h=ratio, mean_density=rho0,
                                            neighbour_list=listed, cell_order_every=every,
                                            mass=args.mass, dim=args.dim)
                        sec = time_batch(batch, args.steps, args.warmup)
                        sort_sec = time_sort(batch) if every else float("nan")
                        nb = neighbour_count(batch) if N <= 65536 else float("nan")
                        row = dict(replicas=R, particles_per_replica=N, particles=R * N, effects=eff,
                                   integrator=integ, precision=prec, neighbour_mode=mode,
                                   H_over_h=ratio, mean_density=rho0, mass=args.mass, dim=args.dim,
                                   neighbour_list=listed, cell_order_every=every,
                                   sort_seconds=sort_sec,
                                   list_capacity=batch.neighbour_list.capacity, neighbours_H=nb, seconds_per_step=sec,
                                   particle_steps_per_second=R * N / sec,
                                   device=device_description(device), command=cmd)
                        rows.append(row)
                        on = "on" if batch.neighbour_list.capacity else "off"
                        print(f"{R:>6} x {N:<7} {R * N:>10} {eff:>11} {integ:>6} {prec:>7} {mode:>7} "
                              f"{on:>4} {every or 'off':>4} {ratio:>4.1f} {rho0:>4.2f} {nb:>7.1f} "
                              f"{1e3 * sec:>9.3f} {R * N / sec:>17.3e} {1e3 * sort_sec:>8.3f}",
                              flush=True)
                        if (args.baseline and integ == "verlet" and mode == args.neighbour_modes[0]
                                and listed == args.neighbour_lists[0]
                                and every == args.cell_orders[0]
                                and prec == args.precisions[0] and R * N <= args.baseline_max_particles
                                and not NumpyReplica.unsupported(batch.effects)):
                            base_sec = time_baseline(batch, steps=2)
                            rows.append(dict(row, integrator="verlet", precision="float64",
                                             neighbour_mode="numpy+cKDTree",
                                             seconds_per_step=base_sec,
                                             particle_steps_per_second=R * N / base_sec,
                                             speedup_of_warp=base_sec / sec))
                            print(f"{R:>6} x {N:<7} {R * N:>10} {eff:>11} {'verlet':>6} {'float64':>7} "
                                  f"{'numpy':>7} {'':>4} {'':>4} {ratio:>4.1f} {rho0:>4.2f} {nb:>7.1f} "
                                  f"{1e3 * base_sec:>9.3f} {R * N / base_sec:>17.3e}"
                                  f"   (warp is {base_sec / sec:.1f}x faster)", flush=True)
                        if args.profile and not wp.get_device(batch.device).is_cpu:
                            kernels = profile_batch(batch, args.steps)
                            total = sum(kernels.values())
                            row["kernel_ms_per_step"] = kernels
                            for name, ms in kernels.items():
                                print(f"{'':>16}{name:<48} {ms:>8.3f} ms  {100 * ms / total:5.1f}%")
                            print(f"{'':>16}{'sum of device activity':<48} {total:>8.3f} ms", flush=True)
                        del batch
    if args.out:
        with open(args.out, "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
