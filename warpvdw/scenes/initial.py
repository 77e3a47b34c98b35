"""Initial conditions of the scenes: the arrays a `warpvdw.Batch` starts from, per replica,
depending only on the replica's seed and temperature."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from warpvdw.eos import VanDerWaals
from warpvdw.scenes.parameters import SCENES, SceneParameters


@dataclass(frozen=True)
class InitialCondition:
    """Arrays for `warpvdw.Batch`: positions (R, N, d), velocities (R, N, d), box (d,), masses
    (R, N), and the temperature schedule: the batch starts at ``start_temperature`` (R,)."""

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    box: np.ndarray
    start_temperature: np.ndarray


def _lattice(n: int, lo: np.ndarray, hi: np.ndarray, rng) -> np.ndarray:
    """About n points on a jittered lattice filling the box [lo, hi) ((n, d))."""
    lengths = hi - lo
    d = lengths.size
    spacing = (np.prod(lengths) / max(n, 1)) ** (1.0 / d)
    counts = np.maximum(1, np.round(lengths / spacing)).astype(int)
    while np.prod(counts) < n:
        counts[np.argmax(lengths / counts)] += 1
    axes = [lo[a] + (np.arange(counts[a]) + 0.5) * lengths[a] / counts[a] for a in range(d)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    pts = pts[rng.permutation(len(pts))[:n]]
    return pts + rng.uniform(-0.2, 0.2, pts.shape) * (lengths / counts)


def _phase_densities(params: SceneParameters) -> tuple[float, float]:
    fluid = VanDerWaals()
    coex = fluid.coexistence(params.temperature)
    floor = params.physics().density_floor(params.mass)
    return max(coex.rho_gas, params.vapour_floor_factor * floor), coex.rho_liquid


def _two_phase(params: SceneParameters, box: np.ndarray, rng, inside) -> np.ndarray:
    """Place particles: liquid where ``inside(points)`` is True, vapour elsewhere, at the
    coexistence densities, keeping the total count at n_particles."""
    rho_g, rho_l = _phase_densities(params)
    probe = rng.random((20000, box.size)) * box
    liquid_share = inside(probe, box).mean()
    volume = np.prod(box)
    n_l = int(round(rho_l * liquid_share * volume / params.mass))
    n_g = max(0, params.n_particles - n_l)
    pts_l = _lattice(int(n_l / max(liquid_share, 1e-9)), np.zeros_like(box), box, rng)
    pts_g = _lattice(int(n_g / max(1 - liquid_share, 1e-9)), np.zeros_like(box), box, rng)
    pts = np.concatenate([pts_l[inside(pts_l, box)], pts_g[~inside(pts_g, box)]])
    if len(pts) >= params.n_particles:
        return pts[: params.n_particles]
    # the lattices came out short: the rest go into the vapour, where they cannot land on a
    # liquid particle (a random point in the liquid can sit at close packing)
    missing = params.n_particles - len(pts)
    extra = np.empty((0, box.size))
    while len(extra) < missing:
        trial = rng.random((4 * missing + 16, box.size)) * box
        extra = np.concatenate([extra, trial[~inside(trial, box)]])
    return np.concatenate([pts, extra[:missing]])


def initial_condition(scene: str, params: SceneParameters, temperatures, seeds) -> InitialCondition:
    """Initial arrays for R replicas of ``scene``.

    Args:
        temperatures: (R,) target temperature of each replica (phase-separated scenes start
            from each replica's own coexistence densities).
        seeds: (R,) random seed of each replica: a replica's start depends only on its own seed
            and temperature, never on the batch it is in.
    """
    if scene not in SCENES:
        raise ValueError(f"scene: got {scene!r}; allowed: {SCENES}")
    box = params.box_lengths()
    seeds = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
    n_replicas = len(seeds)
    temps = np.broadcast_to(np.asarray(temperatures, dtype=float), (n_replicas,))
    positions = []
    critical = VanDerWaals().critical_temperature
    for k in range(n_replicas):
        rng = np.random.default_rng(int(seeds[k]))
        p = params.replace(temperature=float(temps[k]))
        if scene == "quench" or temps[k] >= critical:
            # above T_c there is no coexistence to start from: a homogeneous fluid
            pts = _lattice(params.n_particles, np.zeros_like(box), box, rng)
        elif scene == "slab":
            width = params.slab_fraction * box[0]

            def inside(x, b, w=width):
                return np.abs(x[:, 0] - 0.5 * b[0]) < 0.5 * w
            pts = _two_phase(p, box, rng, inside)
        else:
            unit = math.pi if params.dim == 2 else 4.0 * math.pi / 3.0
            radius = (params.slab_fraction * np.prod(box) / unit) ** (1.0 / params.dim)
            sign = 1.0 if scene == "droplet" else -1.0

            def inside(x, b, rad=radius, s=sign):
                r = np.linalg.norm(x - 0.5 * b, axis=1)
                return (r < rad) if s > 0 else (r >= rad)
            pts = _two_phase(p, box, rng, inside)
        positions.append(pts)
    positions = np.stack(positions)
    start = np.full(n_replicas, params.initial_temperature) if scene == "quench" else temps.copy()
    return InitialCondition(positions=positions, velocities=np.zeros_like(positions),
                            masses=np.full(positions.shape[:2], params.mass), box=box,
                            start_temperature=start)
