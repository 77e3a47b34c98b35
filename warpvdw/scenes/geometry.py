"""Scene geometry sized for the temperature: a slab, droplet or bubble whose phases hold bulk
plateaus at the hottest temperature below T_c of a run (`resolve_geometry`), or the reason
they do not and the size that would (`bulk_geometry_problems`)."""

from __future__ import annotations

import math

import numpy as np

from warpvdw.engine.kernels import lucy_second_moment
from warpvdw.eos import VanDerWaals
from warpvdw.scenes.coexistence import BULK_DEPTH, PLATEAU_DEPTH
from warpvdw.scenes.initial import _phase_densities
from warpvdw.scenes.parameters import (
    QUENCH_PARTICLES,
    TWO_PHASE_SCENES,
    SceneParameters,
    needed_effects,
)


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
    the bulk of `warpvdw.scenes.coexistence` from both of its interfaces."""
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
