"""A uniform liquid or vapour (no interface) at the exact coexistence density: its mean
pair-virial pressure and the spread and correlation of the particles' densities and
temperatures, for one heat conductivity and gradient coefficient M. Asks whether the
conductivity bias of the slabs (docs/phase_diagram.md, "The vapour at T = 0.7, and the
temperature profile") or the shift of the bulk densities with M ("Conductivity 5 on a GPU")
is a change of the bulk equation of state. m = 0.25, h = 3, H = 6, eta = 0.5, RKL2
conduction, dt 0.09, particles on a jittered square lattice; 1500 steps, then 40 samples 50
steps apart.

    python benchmarks/coexistence/bulk_pressure.py --conductivity 0.5 [--temperature 0.9]
        [--M 0] [--phase liquid|vapour] [--box 18] [--device cpu]

Prints one line: N, box, mean pressure +- error (from 10 blocks of 4 samples) against the van
der Waals p(rho, T), the density shift at fixed pressure that the difference means, sd(T),
sd(rho), corr(rho, T) and the wall time. On this project's CPU (2026-12-17): 270 s a run
(the liquid; 457 s at M = 1 with two other runs on the cores; the vapour 11 s).
"""

import argparse
import time

import numpy as np

from warpvdw import Batch, Effects, Physics
from warpvdw.engine.virial import particle_virials
from warpvdw.eos import VanDerWaals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conductivity", type=float, required=True)
    ap.add_argument("--temperature", type=float, default=0.9)
    ap.add_argument("--M", type=float, default=0.0, help="gradient coefficient (>= 0)")
    ap.add_argument("--phase", choices=("liquid", "vapour"), default="liquid",
                    help="which coexistence density the box holds")
    ap.add_argument("--box", type=float, default=18.0, help="side before rounding to a lattice")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    fluid = VanDerWaals()
    T = args.temperature
    if not 0 < T < fluid.critical_temperature:
        ap.error(f"--temperature: got {T}; allowed: 0 < T < T_c = {fluid.critical_temperature:.4f}")
    if not args.M >= 0:
        ap.error(f"--M: got {args.M:g}; allowed: M >= 0")
    try:
        physics = Physics(h=3.0, H=6.0, eta=0.5, conductivity=args.conductivity,
                          conduction_scheme="sts")
    except ValueError as exc:
        ap.error(" ".join(str(exc).split()))
    coexisting = fluid.coexistence(T)
    rho0 = coexisting.rho_liquid if args.phase == "liquid" else coexisting.rho_gas
    m = 0.25
    n_side = int(round(np.sqrt(rho0 * args.box ** 2 / m)))
    L = np.sqrt(n_side ** 2 * m / rho0)                  # the exact density on a whole lattice
    reach = physics.max_support(Effects.from_physics(physics, [args.M]))
    if not L >= 2 * reach:
        ap.error(f"--box: got {args.box:g} (a lattice of side {L:.4g}); allowed: a side >= "
                 f"2 x the longest support = {2 * reach:g}")
    g = (np.arange(n_side) + 0.5) / n_side * L
    rng = np.random.default_rng(0)
    pos = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + rng.normal(0, 0.05, (n_side ** 2, 2))
    batch = Batch(pos[None], temperature=np.array([T]), masses=np.full((1, len(pos)), m),
                  box=(L, L), target_temperature=T, physics=physics, dt=0.09,
                  gradient_coefficient=np.array([args.M]), device=args.device)
    t0 = time.time()
    batch.step(1500)
    pressure, cov, sd_T, sd_rho = [], [], [], []
    for _ in range(40):
        batch.step(50)
        w = particle_virials(batch)[0]
        pressure.append(np.trace(w.sum(0)) / 2 / L ** 2)
        st = batch.state()
        rho, temp = st["density"][0], st["temperature"][0]
        cov.append(np.cov(rho, temp)[0, 1])
        sd_T.append(temp.std())
        sd_rho.append(rho.std())
    blocks = np.mean(np.reshape(pressure, (10, 4)), axis=1)
    p_mean, p_err = blocks.mean(), blocks.std(ddof=1) / np.sqrt(len(blocks))
    p_vdw = fluid.pressure(rho0, T)
    dp_drho = fluid.dp_drho(rho0, T)
    print(f"{args.phase}, conductivity {args.conductivity}, M {args.M:g}: N {len(pos)}, "
          f"box {L:.3f}, P {p_mean:.5f} +- {p_err:.5f} (vdW {p_vdw:.5f}): density shift at fixed P "
          f"{-(p_mean - p_vdw) / dp_drho / rho0 * 100:+.3f} %; sd(T) {np.mean(sd_T):.4f}, "
          f"sd(rho) {np.mean(sd_rho):.4f}, corr(rho, T) "
          f"{np.mean(cov) / np.mean(sd_T) / np.mean(sd_rho):+.3f} ({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
