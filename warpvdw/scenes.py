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

from .coexistence import BULK_DEPTH, PLATEAU_DEPTH
from .eos import VanDerWaals
from .kernels import lucy_second_moment
from .params import Effects, Physics

SCENES = ("quench", "slab", "droplet", "bubble")
#: Scenes that start from two phases and need bulk regions of both.
TWO_PHASE_SCENES = ("slab", "droplet", "bubble")
#: Particles per replica of a quench with ``n_particles: auto``.
QUENCH_PARTICLES = 400


@dataclass(frozen=True)
class SceneParameters:
    """Parameters of a scene, by name. Densities are mass densities; lengths in reduced units.

    Attributes:
        temperature: target temperature T of the thermostat (> 0).
        M: gradient coefficient of the capillary tensor (>= 0).
        n_particles: particles per replica, or "auto": a quench takes QUENCH_PARTICLES; a
            slab, droplet or bubble is sized so that both phases hold a bulk plateau at the
            hottest temperature below T_c it runs at (`resolve_geometry`).
        mean_density: mean mass density of the box (0 < rho b < 1); sets the box of a given
            n_particles (an auto-sized two-phase scene starts at the coexistence densities).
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
        retry_unstable: how many times a replica frozen by the health check is run again,
            alone and from its start, at half the previous step (twice the steps, the same
            sample times); the dataset records ``replica_dt`` and ``retries`` per replica.
        pressure_tensor: measure the pair-virial pressure tensor (slab surface tension and
            pressure profiles, droplet/bubble pressures); off for coexistence sweeps, where it
            would cost more than the steps (`warpvdw.interfaces`).
        effects: explicit effect switches, e.g. {"viscosity": False}.
    """

    temperature: float = 0.8
    M: float = 1.0
    n_particles: int | Literal["auto"] = "auto"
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
    pressure_tensor: bool = True
    retry_unstable: int = 0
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
        if self.n_particles == "auto":
            raise ValueError("n_particles is 'auto': size the scene first "
                             "(warpvdw.scenes.resolve_geometry)")
        volume = self.n_particles * self.mass / self.mean_density
        side = (volume / self.aspect_ratio) ** (1.0 / self.dim)
        return np.array([self.aspect_ratio * side] + [side] * (self.dim - 1))


# ----------------------------------------------------------------------------- geometry
def expected_interface_width(params: SceneParameters, temperature: float, M: float) -> float:
    """Square-gradient width w_SG(T) (`warpvdw.eos.VanDerWaals.square_gradient_width`) with the
    gradient coefficient of the model, K = M + a sigma_H^2 / d: the capillary term's M plus
    the non-local cohesion (its energy -a rho (W_H * rho) expands to (a sigma_H^2 / 2d)
    |grad rho|^2, sigma_H^2 the kernel's second moment). The widths measured on the SPH field
    are 0.65-0.85 of it (docs/validation.md), so sizes derived from it err on the large side."""
    physics = params.physics()
    K = M + physics.a * lucy_second_moment(params.dim) * params.H ** 2 / params.dim
    fluid = VanDerWaals(a=physics.a, b=physics.b, kb=physics.kb)
    return fluid.square_gradient_width(temperature, K)


def bulk_thickness(params: SceneParameters, temperature: float, M: float) -> float:
    """Thickness a phase needs for a bulk plateau at (T, M): 2 (BULK_DEPTH w_SG + PLATEAU_DEPTH h),
    the bulk of `warpvdw.coexistence` from both of its interfaces."""
    w = expected_interface_width(params, temperature, M)
    return 2.0 * (BULK_DEPTH * w + PLATEAU_DEPTH * params.h)


def _sizing_point(temperatures, gradient_coefficients):
    """The hottest temperature below T_c and the largest M: the widest interfaces."""
    critical = VanDerWaals().critical_temperature
    below = [float(T) for T in np.atleast_1d(temperatures) if float(T) < critical]
    Ms = [float(m) for m in np.atleast_1d(gradient_coefficients)] or [0.0]
    return (max(below) if below else None), max(Ms)


def _disc_factor(params: SceneParameters) -> float:
    """Radius of a droplet/bubble over the box side of a cubic box: (slab_fraction / unit)^(1/d)."""
    unit = math.pi if params.dim == 2 else 4.0 * math.pi / 3.0
    return (params.slab_fraction / unit) ** (1.0 / params.dim)


def _phase_thicknesses(scene: str, params: SceneParameters, box: np.ndarray) -> tuple[float, float]:
    """(inner, outer) phase thickness of a two-phase scene in ``box``: slab: the liquid and
    vapour layers along x; droplet/bubble: the disc's diameter and the shortest distance across
    the surrounding phase."""
    if scene == "slab":
        return params.slab_fraction * box[0], (1.0 - params.slab_fraction) * box[0]
    unit = math.pi if params.dim == 2 else 4.0 * math.pi / 3.0
    radius = (params.slab_fraction * float(np.prod(box)) / unit) ** (1.0 / params.dim)
    return 2.0 * radius, float(np.min(box)) - 2.0 * radius


def resolve_geometry(scene: str, params: SceneParameters, temperatures,
                     gradient_coefficients) -> SceneParameters:
    """``params`` with ``n_particles: auto`` made concrete for a block of temperatures and M.

    A quench takes QUENCH_PARTICLES. A slab, droplet or bubble gets the smallest box in which
    both phases hold a bulk plateau (`bulk_thickness`) at the hottest T below T_c and the
    largest M of the block: slab, x length thickness / min(slab_fraction, 1 - slab_fraction)
    and the other lengths x / aspect_ratio; droplet and bubble, a cubic box. Every length is
    at least 2x the longest support radius. The count fills the phases at their starting
    densities. With an explicit ``box`` only the count is chosen (a quench's at
    ``mean_density``); an explicit count is returned unchanged."""
    if params.n_particles != "auto":
        return params
    T, M = _sizing_point(temperatures, gradient_coefficients)
    if scene not in TWO_PHASE_SCENES or T is None:
        if params.box is not None:  # a given box filled at the mean density
            volume = float(np.prod(params.box))
            return params.replace(n_particles=max(1, round(params.mean_density * volume / params.mass)))
        return params.replace(n_particles=QUENCH_PARTICLES)
    need = bulk_thickness(params, T, M)
    physics = params.physics()
    reach = 2.0 * physics.max_support(needed_effects(scene, params, [M]))
    if params.box is not None:      # a given box: only the count is chosen
        box = list(params.box)
    elif scene == "slab":
        f = min(params.slab_fraction, 1.0 - params.slab_fraction)
        Lx = max(need / f, reach)
        box = [Lx] + [max(Lx / params.aspect_ratio, reach)] * (params.dim - 1)
    else:
        c = _disc_factor(params)
        if c >= 0.5:
            raise ValueError(f"slab_fraction: got {params.slab_fraction:g}; a {scene} needs the "
                             f"disc inside the box: slab_fraction < "
                             f"{(math.pi if params.dim == 2 else 4 * math.pi / 3) / 2 ** params.dim:.3g}")
        side = max(need / (2.0 * c), need / (1.0 - 2.0 * c), reach)
        box = [side] * params.dim
    box = np.asarray(box, float)
    rho_g, rho_l = _phase_densities(params.replace(temperature=T))
    inner = params.slab_fraction * float(np.prod(box))
    dense_inside = scene != "bubble"
    mass_inside = (rho_l if dense_inside else rho_g) * inner
    mass_outside = (rho_g if dense_inside else rho_l) * (float(np.prod(box)) - inner)
    n = int(math.ceil((mass_inside + mass_outside) / params.mass))
    return params.replace(n_particles=n, box=tuple(float(L) for L in box))


def bulk_geometry_problems(scene: str, params: SceneParameters, temperatures,
                           gradient_coefficients) -> list[str]:
    """Why a two-phase scene's box cannot hold a bulk plateau of both phases at the hottest
    temperature below T_c and the largest M it runs at (empty when it can, and for a quench,
    which sizes its own domains), each naming what size is needed."""
    if scene not in TWO_PHASE_SCENES:
        return []
    T, M = _sizing_point(temperatures, gradient_coefficients)
    if T is None:
        return []
    resolved = resolve_geometry(scene, params, temperatures, gradient_coefficients)
    box = resolved.box_lengths()
    inner, outer = _phase_thicknesses(scene, resolved, box)
    need = bulk_thickness(resolved, T, M)
    if min(inner, outer) >= need * (1.0 - 1e-9):
        return []
    auto = resolve_geometry(scene, params.replace(n_particles="auto", box=None), temperatures,
                            gradient_coefficients)
    shape = " x ".join(f"{L:.4g}" for L in box)
    what = "liquid and vapour layers" if scene == "slab" else f"{scene} and its surroundings"
    return [f"n_particles: got {resolved.n_particles}; the box {shape} gives {what} of "
            f"{inner:.3g} and {outer:.3g}, and a bulk plateau at T = {T:g}, M = {M:g} needs "
            f">= {need:.3g} each (2 x ({BULK_DEPTH:g} w + {PLATEAU_DEPTH:g} h), w = the "
            f"square-gradient width {expected_interface_width(resolved, T, M):.3g}); allowed: "
            f"n_particles: auto (here {auto.n_particles}, box "
            f"{' x '.join(f'{L:.4g}' for L in auto.box_lengths())}) or a box at least that large"]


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
