"""Scenes: initial conditions and the effects each one needs.

A scene takes its parameters by name (`SceneParameters`, defaults from the paper and
DESIGN.md: h = 2.5, H = 5, m = 1, dt = 0.05, M = 1) and declares the effects it needs; only
those are compiled into the kernels. ``effects`` in the parameters switches terms on or off
explicitly.

- ``quench``: homogeneous fluid equilibrated at ``initial_temperature`` (above T_c), then held
  at ``temperature`` by the scaling thermostat, in a long periodic box (``aspect_ratio``).
- ``slab``: a planar liquid slab between vapour, interfaces normal to x.
- ``droplet``: a liquid disc (sphere in 3D) in vapour.
- ``bubble``: a vapour disc in liquid.

Phase-separated scenes start from the exact coexistence densities at ``temperature`` (at or
above T_c, where there is none, every scene starts homogeneous at ``mean_density``)
(`warpvdw.eos.coexistence`); the vapour density is raised to what the particle resolution can
represent (at least ``vapour_floor_factor`` x the density floor m W(0, h), see DESIGN.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .eos import VanDerWaals
from .params import Effects, Physics

SCENES = ("quench", "slab", "droplet", "bubble")


@dataclass(frozen=True)
class SceneParameters:
    """Parameters of a scene, by name. Densities are mass densities; lengths in reduced units.

    Attributes:
        temperature: target temperature T of the thermostat (> 0).
        M: gradient coefficient of the capillary tensor (>= 0).
        n_particles: particles per replica.
        mean_density: mean mass density of the box (0 < rho b < 1).
        aspect_ratio: box length along x over the other lengths (quench, slab).
        box: explicit box lengths; overrides n_particles/mean_density sizing when given.
        dim: 2 or 3.
        mass: particle mass m.
        h, H: repulsive and cohesive support radii.
        eta, eta_v, conductivity, alpha, beta, core_strength, core_radius, adaptive_h:
            see `warpvdw.params.Physics`.
        initial_temperature: quench start temperature (equilibrated above T_c).
        integrator: "verlet" or "rk4"; dt: time step, or "auto" for the step chosen from the
            stability limits of every active effect (`warpvdw.timestep`); precision:
            "float32" or "float64".
        equilibration_steps: steps before sampling (for the quench: at initial_temperature).
        steps: production steps after equilibration.
        sample_every: steps between time-series samples.
        histogram_bins: number of density-histogram bins over [0, 1/b).
        seed: random seed of replica 0 (replica k uses seed + k, whatever batch it is in).
        slab_fraction: fraction of the box length filled by liquid (slab), or of the box area
            (droplet, bubble: the disc's share of the area).
        vapour_floor_factor: vapour initial density >= this x m W(0, h).
        effects: explicit effect switches, e.g. {"viscosity": False}.
    """

    temperature: float = 0.8
    M: float = 1.0
    n_particles: int = 400
    mean_density: float = 0.6
    aspect_ratio: float = 2.0
    box: tuple[float, ...] | None = None
    dim: int = 2
    mass: float = 1.0
    h: float = 2.5
    H: float = 5.0
    eta: float = 0.1
    eta_v: float = 0.0
    conductivity: float = 2.0
    alpha: float = 0.0
    beta: float = 0.0
    core_strength: float = 0.0
    core_radius: float = 0.0
    adaptive_h: bool = False
    initial_temperature: float = 1.5
    integrator: str = "verlet"
    dt: float | Literal["auto"] = 0.05
    precision: str = "float32"
    equilibration_steps: int = 100
    steps: int = 2000
    sample_every: int = 50
    histogram_bins: int = 80
    seed: int = 0
    slab_fraction: float = 0.4
    vapour_floor_factor: float = 1.1
    effects: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # the ranges live in warpvdw.config, shared with sweep-file validation
        from .config import ConfigError, scene_parameter_problems

        problems = scene_parameter_problems(dataclasses.asdict(self))
        if problems:
            raise ConfigError(problems, "scene parameters")

    def replace(self, **changes) -> "SceneParameters":
        return dataclasses.replace(self, **changes)

    def physics(self) -> Physics:
        return Physics(dim=self.dim, h=self.h, H=self.H, eta=self.eta, eta_v=self.eta_v,
                       conductivity=self.conductivity, alpha=self.alpha, beta=self.beta,
                       core_strength=self.core_strength, core_radius=self.core_radius,
                       adaptive_h=self.adaptive_h)

    def box_lengths(self) -> np.ndarray:
        """(d,) box lengths: explicit ``box`` or sized from n_particles / mean_density."""
        if self.box is not None:
            return np.asarray(self.box, dtype=float)
        volume = self.n_particles * self.mass / self.mean_density
        side = (volume / self.aspect_ratio) ** (1.0 / self.dim)
        return np.array([self.aspect_ratio * side] + [side] * (self.dim - 1))


@dataclass(frozen=True)
class InitialCondition:
    """Arrays for `warpvdw.Batch`: positions (R, N, d), velocities (R, N, d), box (d,), masses
    (R, N), and the temperature schedule: the batch starts at ``start_temperature`` (R,)."""

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    box: np.ndarray
    start_temperature: np.ndarray


def needed_effects(scene: str, params: SceneParameters, gradient_coefficients) -> Effects:
    """The effects a scene calls for, with the user's explicit switches applied on top.

    Every scene needs cohesion (H), the thermostat and the capillary term when M > 0; viscosity
    and conduction are on when their coefficients are; the quench also needs conduction to
    phase-separate (without it the homogeneous fluid is adiabatically stable well inside the
    isothermal spinodal), so a quench with conductivity 0 keeps it off only if asked."""
    if scene not in SCENES:
        raise ValueError(f"scene: got {scene!r}; allowed: {SCENES}")
    return Effects.from_physics(params.physics(), gradient_coefficients, thermostat=True,
                                **params.effects)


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
    extra = rng.random((params.n_particles - len(pts), box.size)) * box
    return np.concatenate([pts, extra])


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
