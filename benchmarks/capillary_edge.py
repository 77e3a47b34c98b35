"""The stability edge of the capillary term's time step, by bisection (docs/stability.md,
"Calibration runs"): a homogeneous fluid of 200 particles at rho 0.6 and T = 1.5 (held by the
thermostat), M = 1000, two replicas, 300 Verlet steps; a step is stable when both replicas
are still running. Prints, per capillary form, the bracket of the edge and the recommended
step of `warpvdw.engine.timestep` for the same batch.

    python benchmarks/capillary_edge.py --forms energy tensor [--eta 0.1]

On this project's CPU (2026-12-17): eta 0: energy 0.2169-0.2237, tensor 0.1142-0.1177;
eta 0.1: tensor 0.1648-0.1699; the recommended step 0.0827 for all (~2-3 min a form).
"""

import argparse

from warpvdw import Batch, Effects
from warpvdw.engine.timestep import time_step_for_batch
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.parameters import SceneParameters

SEEDS = (1, 2)


def make_batch(form: str, eta: float, M: float) -> Batch:
    params = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=1.5, M=M,
                             eta=eta, conductivity=0.0, mean_density=0.6, capillary_form=form)
    ic = initial_condition("quench", params, [params.temperature] * len(SEEDS), list(SEEDS))
    effects = Effects.from_physics(params.physics(), [M], thermostat=True)
    return Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
                 box=ic.box, target_temperature=ic.start_temperature,
                 gradient_coefficient=[M] * len(SEEDS), physics=params.physics(),
                 effects=effects, dt=0.01, device="cpu", precision="float32")


def stable(form: str, eta: float, M: float, dt: float, steps: int) -> bool:
    batch = make_batch(form, eta, M)
    batch.dt = dt
    batch.step(steps)
    return bool(batch.running.all())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--forms", nargs="+", choices=("energy", "tensor"), default=["energy", "tensor"])
    ap.add_argument("--eta", type=float, default=0.0)
    ap.add_argument("--M", type=float, default=1000.0)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--bisections", type=int, default=7)
    args = ap.parse_args()
    for name in ("steps", "bisections"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}: got {getattr(args, name)}; allowed: an integer >= 1")
    for form in args.forms:
        try:
            recommended = time_step_for_batch(make_batch(form, args.eta, args.M)).dt
        except ValueError as exc:      # the scene's own check of eta and M, one line
            ap.error(" ".join(str(exc).split()))
        lo, hi = 0.02, 1.0
        for _ in range(args.bisections):
            mid = (lo * hi) ** 0.5
            lo, hi = (mid, hi) if stable(form, args.eta, args.M, mid, args.steps) else (lo, mid)
        print(f"capillary_form {form}, eta {args.eta:g}, M {args.M:g}: edge {lo:.4f}-{hi:.4f}, "
              f"recommended step {recommended:.4f}", flush=True)


if __name__ == "__main__":
    main()
