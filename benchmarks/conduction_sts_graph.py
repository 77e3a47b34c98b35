"""The super-time-stepped conduction under CUDA graph capture: the same trajectory with and
without capture (bit for bit on one device), with Verlet and RK4, on the issue's case
(conductivity 5, all effects, dt = 0.05); a frozen replica stays frozen under capture.

    python benchmarks/conduction_sts_graph.py [--device cuda] [--steps 200]

Prints the command, the device and one line per check; exits 1 if one fails.
"""

import argparse
import sys

import numpy as np
import warp as wp

from warpvdw import Batch, Effects
from warpvdw.engine.device import resolve_device
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.parameters import SceneParameters


def make(integrator: str, capture: bool, device: str) -> Batch:
    """2 replicas x 400 particles of the conductivity-5 quench, split scheme, at dt = 0.05."""
    params = SceneParameters(n_particles=400, initial_temperature=1.5, temperature=0.8,
                             conductivity=5.0, conduction_scheme="sts", seed=1)
    ic = initial_condition("quench", params, [0.8, 0.8], [1, 2])
    physics = params.physics()
    b = Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
              box=ic.box, target_temperature=0.8, gradient_coefficient=params.M,
              physics=physics, effects=Effects.from_physics(physics, [params.M]),
              integrator=integrator, dt=0.05, device=device, graph_capture=capture)
    b.conduction_rate_bound = 33.8   # fixed, so both runs take the same stages without measuring
    return b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args(argv)
    device = resolve_device(args.device)
    print(f"command: python benchmarks/conduction_sts_graph.py {' '.join(sys.argv[1:])}")
    print(f"device: {wp.get_device(device).name}, warp {wp.config.version}")
    ok = True
    for integrator in ("verlet", "rk4"):
        runs = {}
        for capture in (False, True):
            b = make(integrator, capture, device)
            b.step(args.steps // 2)
            u = b.state()["internal_energy"]
            u[1, 3] = np.nan   # freeze replica 1 half way
            b.set_state(internal_energy=u)
            b.step(1)
            frozen = b.state()
            b.step(args.steps // 2)
            runs[capture] = (b.state(), frozen, b.replica_status(), b._graph is not None)
        (plain, _, s0, _), (graph, f1, s1, captured) = runs[False], runs[True]
        same = all(np.array_equal(plain[k], graph[k], equal_nan=True)
                   for k in ("positions", "velocities", "internal_energy", "temperature"))
        still = all(np.array_equal(f1[k][1], graph[k][1], equal_nan=True)
                    for k in ("positions", "velocities", "internal_energy"))
        good = same and still and captured and s0 == s1 and s1[0]["code"] == 0
        ok &= good
        print(f"{integrator}: captured {captured}, capture == no capture: {same}, replica 1 "
              f"frozen ({s1[1]['reason']}) and unchanged: {still}, replica 0 running: "
              f"{s1[0]['code'] == 0} -> {'ok' if good else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
