"""Explicit against super-time-stepped conduction (``conduction_scheme: explicit | sts``), side
by side in one call on one device: wall seconds per unit of simulated time.

    python benchmarks/conduction_sts.py [--device cpu] [--replicas 4] [--particles 400]
                                        [--time 10] [--conductivity 5] [--repeats 1]

The system is the issue's: the default quench scene (h 2.5, H 5, cohesion, capillary M = 1,
viscosity eta 0.1, thermostat) with conductivity 5, started at T = 1.5 and quenched to 0.8,
Verlet, float32. Rows: each scheme at its automatic step (`apply_time_step(..., "auto")`:
conduction-limited for explicit, acoustic-limited for sts) and both at dt = 0.05 (the step
SPAC ran at). Each row: 5 untimed steps (compilation), then ``--time`` time units timed with
the device synchronised around them. Prints the command, the device, the sizes and a table;
a row with frozen replicas has no meaningful time.
"""

import argparse
import sys
import time

import numpy as np
import warp as wp

from warpvdw import Batch, Effects
from warpvdw.engine.device import resolve_device
from warpvdw.engine.timestep import apply_time_step
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.parameters import SceneParameters


def make_batch(scheme: str, args) -> Batch:
    """The quench batch (R replicas of N particles, seeds 1..R) at T = 1.5, target 0.8."""
    params = SceneParameters(n_particles=args.particles, initial_temperature=1.5, temperature=0.8,
                             conductivity=args.conductivity, conduction_scheme=scheme, seed=1)
    seeds = list(range(1, args.replicas + 1))
    ic = initial_condition("quench", params, [params.temperature] * len(seeds), seeds)
    physics = params.physics()
    effects = Effects.from_physics(physics, [params.M], thermostat=True)
    return Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
                 box=ic.box, target_temperature=ic.start_temperature,
                 gradient_coefficient=[params.M] * len(seeds), physics=physics, effects=effects,
                 integrator="verlet", dt=0.01, device=args.device, precision="float32")


def run_row(scheme: str, dt, args) -> dict:
    """Wall seconds per unit time of one scheme at dt (a number or "auto")."""
    batch = make_batch(scheme, args)
    ts = apply_time_step(batch, dt, targets=[0.8], warn=False)
    batch.set_target_temperature(0.8)
    stages = batch.conduction_stages(batch.dt) if batch.split_conduction else None
    batch.step(5)
    n = int(round(args.time / batch.dt))
    wp.synchronize_device(batch.device)
    t0 = time.perf_counter()
    batch.step(n)
    wp.synchronize_device(batch.device)
    wall = time.perf_counter() - t0
    frozen = int((~batch.running).sum())
    return dict(scheme=scheme, dt=batch.dt, limiting=ts.limiting if dt == "auto" else "fixed",
                stages=stages, steps=n, ms_per_step=1e3 * wall / n, s_per_time=wall / (n * batch.dt),
                frozen=frozen)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--replicas", type=int, default=4)
    ap.add_argument("--particles", type=int, default=400)
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--conductivity", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args(argv)
    args.device = resolve_device(args.device)
    cases = [("explicit", "auto"), ("sts", "auto"), ("explicit", 0.05), ("sts", 0.05)]
    rows = []
    for k in range(args.repeats):
        for case in (cases if k % 2 == 0 else cases[::-1]):
            rows.append(run_row(*case, args))
    dev = wp.get_device(args.device)
    print(f"command: python benchmarks/conduction_sts.py {' '.join(sys.argv[1:])}")
    print(f"device: {dev.alias} ({dev.name}), warp {wp.config.version}; {args.replicas} replicas x "
          f"{args.particles} particles, conductivity {args.conductivity:g}, all effects, Verlet, "
          f"float32, {args.time:g} time units per row")
    base = min(r["s_per_time"] for r in rows if r["scheme"] == "explicit" and r["limiting"] != "fixed")
    print(f"{'scheme':<9}{'dt':>8} {'limited by':<11}{'stages':>7}{'steps':>7}{'ms/step':>9}"
          f"{'s / time unit':>15}{'frozen':>8}{'speed-up':>10}")
    for r in rows:
        speed = "-" if r["frozen"] else f"{base / r['s_per_time']:.2f}x"
        print(f"{r['scheme']:<9}{r['dt']:>8.4f} {r['limiting']:<11}{str(r['stages'] or '-'):>7}"
              f"{r['steps']:>7}{r['ms_per_step']:>9.2f}{r['s_per_time']:>15.3f}"
              f"{r['frozen']:>5}/{args.replicas:<2}{speed:>10}")
    print("speed-up: the explicit scheme's best s / time unit at its auto step over the row's "
          f"({np.round(base, 3)} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
