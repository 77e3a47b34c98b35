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
import difflib
import math
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Literal

import numpy as np

from warpvdw.engine.neighbours import NEIGHBOUR_MODES
from warpvdw.engine.physics import Effects, Physics
from warpvdw.engine.terms import SWITCHES, TERMS
from warpvdw.problems import ConfigError, _Checker, _is_num, format_path

SCENES = ("quench", "slab", "droplet", "bubble")
#: Scenes that start from two phases and need bulk regions of both.
TWO_PHASE_SCENES = ("slab", "droplet", "bubble")
#: Particles per replica of a quench with ``n_particles: auto``.
QUENCH_PARTICLES = 400
#: Fields that change how a run is executed, not what it computes (but for rounding): not part
#: of a sweep's or a batch's identity, so changing one keeps a sweep directory resumable.
EXECUTION_FIELDS = ("cell_order_every", "neighbour_mode", "analysis_workers")


@dataclass(frozen=True)
class SceneParameters:
    """Parameters of a scene, by name. Densities are mass densities; lengths in reduced units.

    Attributes:
        temperature: target temperature T of the thermostat (> 0).
        M: gradient coefficient of the capillary term (>= 0; tensor or energy: capillary_form).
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
        eta, eta_v, conductivity, alpha, beta, core_strength, core_radius, adaptive_h,
            conduction_scheme, capillary_form: see `warpvdw.engine.physics.Physics`
            (conduction_scheme "explicit" or "sts", the super-time-stepped conduction of
            `warpvdw.engine.terms.conduction`; capillary_form "tensor", the paper's, or
            "energy", the force of the capillary energy,
            `warpvdw.engine.terms.capillary_energy`).
        conduction_stages: with ``conduction_scheme: sts``, the RKL2 stages of each conduction
            half step: an integer >= 2, or "auto": from dt and the Gershgorin bound of a probe
            of the configuration (`time_step_for_scene`; a sweep resolves it once for its grid,
            with dt), so that a replica evolves the same in any batch.
        initial_temperature: quench start temperature (equilibrated above T_c).
        integrator: "verlet" or "rk4"; dt: time step, or "auto" for the step chosen from the
            stability limits of every active effect (`warpvdw.timestep`); precision:
            "float32" or "float64".
        cell_order_every: steps between sorts of each replica's particles into cell order, for
            contiguous neighbour gathers (`warpvdw.engine.cell_order`; 0: never). The
            trajectory is the same but for rounding.
        neighbour_mode: the neighbour search, "auto" (the cell list:
            `warpvdw.engine.neighbours.DEFAULT_MODE`), "groups", "zplanes" (2D only)
            or "cells" (a cell list of cells half the largest support wide). The trajectory is
            the same but for rounding.
        analysis_workers: worker processes that analyse each sample's density fields while
            the device steps on (`warpvdw.scenes.field_analysis`): an integer >= 0 (0: in the
            run's own process), or "auto": 0 on a CPU; on a GPU its share of the usable cores
            (split among the host's GPUs), but one. The numbers are the same, bit for bit.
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
            would cost more than the steps (`warpvdw.scenes.measurements`).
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
    conduction_scheme: str = "explicit"
    capillary_form: str = "tensor"
    conduction_stages: int | Literal["auto"] = "auto"
    initial_temperature: float = 1.5
    integrator: str = "verlet"
    dt: float | Literal["auto"] = 0.05
    precision: str = "float32"
    cell_order_every: int = 100
    neighbour_mode: str = "auto"
    analysis_workers: int | Literal["auto"] = "auto"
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
        # scene_parameter_problems (below) holds the ranges, shared with the sweep files
        problems = scene_parameter_problems(dataclasses.asdict(self))
        if problems:
            raise ConfigError(problems, "scene parameters")

    def replace(self, **changes) -> "SceneParameters":
        return dataclasses.replace(self, **changes)

    def physics(self) -> Physics:
        return Physics(dim=self.dim, h=self.h, H=self.H, eta=self.eta, eta_v=self.eta_v,
                       conductivity=self.conductivity, alpha=self.alpha, beta=self.beta,
                       core_strength=self.core_strength, core_radius=self.core_radius,
                       adaptive_h=self.adaptive_h, conduction_scheme=self.conduction_scheme,
                       capillary_form=self.capillary_form)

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


# van der Waals constants of the default fluid (DESIGN.md): b sets close packing rho b < 1.
_FLUID = Physics()


B_EXCLUDED = _FLUID.b


CRITICAL_TEMPERATURE = 8.0 * _FLUID.a / (27.0 * _FLUID.b * _FLUID.kb)


#: Most halvings of the step for a replica frozen by the health check (`retry_unstable`).
MAX_RETRIES = 4


def _box_lengths(v: dict) -> list[float]:
    """(d,) box lengths as `SceneParameters.box_lengths` computes them (explicit ``box``, or a
    box of volume n_particles m / mean_density, ``aspect_ratio`` times longer along x)."""
    if v.get("box") is not None:
        return [float(x) for x in v["box"]]
    volume = v["n_particles"] * v["mass"] / v["mean_density"]
    side = (volume / v["aspect_ratio"]) ** (1.0 / v["dim"])
    return [v["aspect_ratio"] * side] + [side] * (v["dim"] - 1)


def _check_scene_values(v: dict, chk: _Checker, prefix: tuple, scene: str | None,
                        temperatures: list[float] | None, Ms: list[float] | None) -> None:
    """Range and consistency checks of scene parameters ``v`` (all fields, defaults filled);
    problems are named ``prefix + (key,)``."""

    def loc(k):
        return prefix + (k,)

    ok = _check_ranges(v, chk, loc)
    effects = v.get("effects") or {}
    ok["effects"] = _check_effects(v, chk, loc, effects, Ms)
    # close packing of a lone particle: its own kernel weight m W(0, h)
    if ok["h"] and ok["mass"] and ok["dim"]:
        floor = Physics(dim=v["dim"], h=v["h"], H=max(v["h"], v["H"] if ok["H"] else v["h"])) \
            .density_floor(v["mass"])
        if floor * B_EXCLUDED >= 1:
            chk.add(loc("h"), v["h"], f"h large enough that a particle's own density m W(0, h) "
                    f"= {floor:.3g} is below close packing 1/b = {1 / B_EXCLUDED:g}")
    _check_box_reach(v, chk, loc, ok, effects, Ms)
    if scene is not None and temperatures:
        if scene != "quench":
            hot = [T for T in temperatures if T >= CRITICAL_TEMPERATURE]
            if hot:
                chk.warnings.append(
                    f"temperatures {hot} are at or above T_c = {CRITICAL_TEMPERATURE:.6g}: no "
                    f"liquid-vapour coexistence, and the {scene} scene starts from coexistence "
                    "densities (these batches may fail)")
        elif ok["conductivity"] and v["conductivity"] == 0 and not effects.get("conduction"):
            chk.warnings.append("quench with conductivity 0: without heat conduction the "
                                "homogeneous fluid does not phase separate (see scenes.needed_effects)")


def _check_ranges(v: dict, chk: _Checker, loc) -> dict:
    """Each value against its range; returns name -> whether it passed."""
    ok = {}
    # "auto": sized for its temperatures (warpvdw.scenes.geometry), >= 2H by construction
    ok["n_particles"] = v["n_particles"] == "auto" or chk.number(
        loc("n_particles"), v["n_particles"], ge=1, integer=True, allowed="an integer >= 1 or 'auto'")
    ok["mean_density"] = chk.number(
        loc("mean_density"), v["mean_density"], gt=0, lt=1.0 / B_EXCLUDED,
        allowed=f"0 < mean_density < 1/b = {1 / B_EXCLUDED:g} (rho b < 1: beyond close packing "
                "the repulsive pressure diverges)")
    ok["aspect_ratio"] = chk.number(loc("aspect_ratio"), v["aspect_ratio"], gt=0)
    ok["dim"] = chk.valid(loc("dim")) and v["dim"] in (2, 3) and isinstance(v["dim"], int)
    if not ok["dim"] and chk.valid(loc("dim")):
        chk.add(loc("dim"), v["dim"], "2 or 3")
    ok["mass"] = chk.number(loc("mass"), v["mass"], gt=0)
    ok["h"] = chk.number(loc("h"), v["h"], gt=0)
    ok["H"] = chk.number(loc("H"), v["H"], gt=0)
    if ok["h"] and ok["H"] and v["H"] < v["h"]:
        chk.add(loc("H"), v["H"], f"H >= h = {v['h']:g} (the cohesive kernel is the long one)")
        ok["H"] = False
    # the terms' coefficients with the ranges their modules declare (warpvdw.engine.terms)
    for term in TERMS:
        for c in term.coefficients:
            if c.name in v and c.name not in ok and not c.only_when_on:
                ok[c.name] = chk.number(loc(c.name), v[c.name], ge=c.lower,
                                        gt=c.lower if c.strict else None, le=c.upper,
                                        allowed=c.allowed())
    if all(ok.get(k, True) for k in ("core_strength", "core_radius", "h")):
        for term in TERMS:
            for problem in (term.check(SimpleNamespace(**v)) if term.check else []):
                key, _, rest = problem.partition(": ")
                chk.problems.append(f"{format_path(loc(key))}: {rest}")
    if v.get("conduction_stages", "auto") != "auto":
        chk.number(loc("conduction_stages"), v["conduction_stages"], ge=2, integer=True,
                   allowed="an integer >= 2 or 'auto'")
    chk.number(loc("initial_temperature"), v["initial_temperature"], gt=0)
    chk.number(loc("cell_order_every"), v["cell_order_every"], ge=0, integer=True)
    modes = ("auto",) + tuple(m for m in NEIGHBOUR_MODES if m != "zplanes" or v["dim"] != 3)
    if chk.valid(loc("neighbour_mode")) and v["neighbour_mode"] not in modes:
        chk.add(loc("neighbour_mode"), v["neighbour_mode"], " or ".join(repr(m) for m in modes),
                note=" ('zplanes' stacks 2D replicas)" if v["neighbour_mode"] == "zplanes" else "")
    if v.get("analysis_workers", "auto") != "auto":
        chk.number(loc("analysis_workers"), v["analysis_workers"], ge=0, integer=True,
                   allowed="an integer >= 0 or 'auto'")
    chk.number(loc("histogram_bins"), v["histogram_bins"], ge=2, integer=True)
    chk.number(loc("seed"), v["seed"], ge=0, lt=2**62, integer=True)
    chk.number(loc("slab_fraction"), v["slab_fraction"], gt=0, lt=1)
    chk.number(loc("vapour_floor_factor"), v["vapour_floor_factor"], ge=0)
    box = v.get("box")
    ok["box"] = True
    if box is not None and chk.valid(loc("box")):
        ndim = v["dim"] if ok["dim"] else len(box)
        if len(box) != ndim:
            chk.add(loc("box"), box, f"{ndim} lengths (dim = {ndim})")
            ok["box"] = False
        for i, L in enumerate(box):
            if not chk.number(loc("box") + (i,), L, gt=0):
                ok["box"] = False
    return ok


def _check_effects(v: dict, chk: _Checker, loc, effects: dict, Ms) -> bool:
    """Unknown effect names, and a switch turned off that an effect on needs (`Term.requires`)."""
    known = [f.name for f in dataclasses.fields(Effects)]
    if not chk.valid(loc("effects")):
        return False
    fine = True
    for name in effects:
        if name not in known:
            hint = difflib.get_close_matches(name, known, n=1)
            did = f" (did you mean {hint[0]!r}?)" if hint else ""
            chk.problems.append(f"{format_path(loc('effects') + (name,))}: unknown effect{did}; "
                                f"allowed: {', '.join(known)}")
            fine = False
    if fine and Ms:
        M = np.asarray(Ms, float)
        for name, term in SWITCHES.items():
            on = effects.get(name, bool(term.default_on(SimpleNamespace(**v), M))
                             if term.default_on else False)
            for need in term.requires:
                if on and effects.get(need) is False:
                    chk.add(loc("effects") + (need,), False,
                            f"{need} on while {name} is ({term.summary}), or set "
                            f"effects.{name}: false")
            for other in term.excludes:
                if on and effects.get(other):
                    chk.add(loc("effects") + (other,), True,
                            f"{other} off while {name} is on ({term.summary})")
                    fine = False
    return fine


def _check_box_reach(v: dict, chk: _Checker, loc, ok: dict, effects: dict, Ms) -> None:
    """A periodic box at least twice the longest support radius of the active terms
    (`Physics.max_support`) in every direction."""
    need = ("n_particles", "mean_density", "aspect_ratio", "dim", "mass", "h", "H", "box",
            "effects", *(c.name for t in TERMS for c in t.coefficients if c.name in v))
    box = v.get("box")
    if not all(ok.get(k, True) for k in need) or (v["n_particles"] == "auto" and box is None):
        return
    lengths = _box_lengths(v)
    try:     # a problem found above (e.g. the core radius) already says what to change
        physics = Physics(**{f.name: v[f.name] for f in dataclasses.fields(Physics) if f.name in v})
        active = Effects.from_physics(physics, Ms or [0.0], **effects)
    except ValueError:
        return
    reach = physics.max_support(active)
    if min(lengths) >= 2 * reach:
        return
    which = "2H" if active.cohesion else "2h"
    if active.adaptive_h:
        which += f" x h_max_factor {physics.h_max_factor:g}"
    if box is not None:
        chk.add(loc("box"), box, f"every box length >= {which} = {2 * reach:.4g}")
        return
    d, ar = v["dim"], v["aspect_ratio"]
    side_min = 2 * reach / min(1.0, ar)
    n_min = math.ceil(v["mean_density"] * ar * side_min**d / v["mass"] - 1e-9)
    chk.add(loc("n_particles"), v["n_particles"],
            f"a box >= {which} = {2 * reach:.4g} in every direction: n_particles >= {n_min} at "
            f"mean_density {v['mean_density']:g} and aspect_ratio {ar:g} (or a lower mean_density)",
            note=f" (box {' x '.join(f'{L:.4g}' for L in lengths)})")


def _check_run_values(v: dict, chk: _Checker, prefix: tuple = ()) -> None:
    """Steps, sampling and time step (``v`` holds the merged values)."""

    def loc(k):
        return prefix + (k,)

    chk.number(loc("equilibration_steps"), v["equilibration_steps"], ge=0, integer=True)
    chk.number(loc("retry_unstable"), v["retry_unstable"], ge=0, le=MAX_RETRIES, integer=True)
    steps_ok = chk.number(loc("steps"), v["steps"], ge=1, integer=True)
    se = v["sample_every"]
    if chk.number(loc("sample_every"), se, ge=1, integer=True) and steps_ok:
        if se > v["steps"]:
            default = se == SceneParameters.sample_every
            chk.add(loc("sample_every"), se, f"1 <= sample_every <= steps = {v['steps']}"
                    + (f" (sample_every is at its default {se}: set it with steps, e.g. "
                       f"sample_every={max(1, v['steps'] // 20)})" if default else ""))
        elif v["steps"] % se:
            chk.warnings.append(f"{format_path(loc('steps'))} = {v['steps']} is not a multiple of "
                                f"sample_every = {se}: the last {v['steps'] % se} steps are not run")
    if v["dt"] != "auto":
        chk.number(loc("dt"), v["dt"], gt=0, allowed="a finite number > 0 or 'auto'")
    for key, allowed in (("integrator", ("verlet", "rk4")), ("precision", ("float32", "float64"))):
        if chk.valid(loc(key)) and v[key] not in allowed:
            chk.add(loc(key), v[key], " or ".join(repr(a) for a in allowed))


def scene_parameter_problems(values: dict, chk: "_Checker | None" = None) -> list[str]:
    """Range problems of a complete set of scene parameter values (all `SceneParameters`
    fields, defaults filled), each as 'key: got value; allowed: ...'. The one place these
    ranges are defined: `SceneParameters` itself calls it on construction."""
    chk = chk or _Checker()
    chk.number(("temperature",), values["temperature"], gt=0)
    chk.number(("M",), values["M"], ge=0)
    _check_run_values(values, chk)
    _check_scene_values(values, chk, (), None,
                        [values["temperature"]] if _is_num(values["temperature"]) else None,
                        [values["M"]] if _is_num(values["M"]) else None)
    return chk.problems
