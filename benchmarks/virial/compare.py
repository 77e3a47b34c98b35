"""Time the per-particle virial: the Warp pass (`warpvdw.engine.virial.particle_virials`)
against the NumPy + cKDTree pair forces it replaced (kept as the test reference,
tests/reference_virial.py), on the state of the production slab's liquid (m = 0.25, h = 3,
H = 6: about 720 neighbours a particle).

    python benchmarks/virial/compare.py --device cpu --replicas 2 --box 40 20

Prints the command, the device, the size and seconds per sample (one virial of every replica),
and the largest difference between the two, relative to the largest |w_i|.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from reference_virial import particle_virial  # noqa: E402

from warpvdw import Batch, Physics  # noqa: E402
from warpvdw.engine.virial import particle_virials  # noqa: E402
from warpvdw.scenes.measurements import _batch_arrays  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--replicas", type=int, default=2)
    ap.add_argument("--box", type=float, nargs=2, default=(40.0, 20.0))
    ap.add_argument("--density", type=float, default=1.4)
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    physics = Physics(h=3.0, H=6.0, eta=0.5, conductivity=0.5)
    box = np.asarray(args.box)
    mass = 0.25
    n = int(args.density * box.prod() / mass)
    rng = np.random.default_rng(0)
    x = rng.random((args.replicas, n, 2)) * box
    b = Batch(x, rng.normal(0, 0.5, x.shape), temperature=0.8, masses=mass, box=box,
              physics=physics, gradient_coefficient=1.0, device=args.device,
              precision=args.precision)
    b.evaluate_rates()
    particle_virials(b)                       # compile
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        w = particle_virials(b)
    wp.synchronize_device(b.device)
    t_warp = (time.perf_counter() - t0) / args.repeats
    a = _batch_arrays(b)
    t0 = time.perf_counter()
    ref = [particle_virial(a["positions"][r], a["velocities"][r], a["masses"][r], a["density"][r],
                           a["stress_h"][r], a["stress_H"][r], b.box, b.physics, b.effects,
                           sound_speed=a["sound_speed"][r]) for r in range(args.replicas)]
    t_numpy = time.perf_counter() - t0
    ref = np.stack(ref)
    print("command: python benchmarks/virial/compare.py " + " ".join(sys.argv[1:] if argv is None
                                                                    else argv))
    print(f"device: {wp.get_device(b.device).name} ({b.device}), {args.precision}")
    print(f"size: {args.replicas} replicas x {n} particles, effects {b.effects.label()}")
    print(f"{'method':<28}{'s / sample':>12}")
    print(f"{'Warp pass (engine.virial)':<28}{t_warp:>12.4f}")
    print(f"{'NumPy + cKDTree (reference)':<28}{t_numpy:>12.4f}")
    print(f"speed-up {t_numpy / t_warp:.1f}x; max |w - ref| / max |ref| = "
          f"{np.abs(w - ref).max() / np.abs(ref).max():.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
