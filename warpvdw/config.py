"""Sweep files: YAML -> a validated `SweepConfig`, with every problem reported at once.

A sweep file names a scene, its parameters, a grid of temperatures x gradient coefficients M x
replicas, and how to run it (steps, time step, integrator, device, batching, cluster)::

    scene:
      name: quench              # quench | slab | droplet | bubble
      n_particles: 300          # any `warpvdw.scenes.SceneParameters` field except the ones
      mean_density: 0.6         # set at the top level (temperature, M, steps, dt, ...)
    temperatures: [0.7, 0.9]    # list, number, {start, stop, num} or {start, stop, step}
    M: [1.0]
    replicas: 2
    equilibration_steps: 100
    steps: 2000
    sample_every: 50
    integrator: verlet          # verlet | rk4
    dt: 0.05
    precision: float32          # float32 | float64
    device: auto                # auto | cpu | cuda | cuda:N
    batch_size: 64              # optional: most replicas per batch (default: fits the device)
    checkpoint_every: 10        # optional: checkpoint each batch every 10 samples (0: never)
    cluster:                    # optional: run on Dask
      scheduler: tcp://host:8786    # or n_workers: 4 for a local cluster

Validation runs in two passes that both always run: pydantic checks the structure (unknown
keys, types; extra keys are forbidden everywhere), then range and consistency checks run on
every value that has the right type. `ConfigError` lists all problems, each naming its key path
(``temperatures[2]``, ``scene.H``), the bad value and what is allowed. Nothing in this module
touches a device: a sweep can be validated on a machine without a GPU.

All quantities are in the reduced units of `warpvdw.params` (a = 2, b = 0.5, k_b = 1).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import math
import re
import types
import typing
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Discriminator, Tag, ValidationError, create_model

from .coexistence import window_problems
from .params import Effects, Physics
from .terms import SWITCHES, TERMS
from .scenes import SCENES, SceneParameters, bulk_geometry_problems, resolve_geometry

# van der Waals constants of the default fluid (DESIGN.md): b sets close packing rho b < 1.
_FLUID = Physics()
B_EXCLUDED = _FLUID.b
CRITICAL_TEMPERATURE = 8.0 * _FLUID.a / (27.0 * _FLUID.b * _FLUID.kb)

#: Keys of `SceneParameters` that a sweep sets at the top level (not under ``scene:``).
RUN_KEYS = ("equilibration_steps", "steps", "sample_every", "integrator", "dt", "precision",
            "retry_unstable")
#: Keys of `SceneParameters` that come from the grid.
GRID_KEYS = {"temperature": "temperatures", "M": "M"}
#: Most halvings of the step for a replica frozen by the health check (`retry_unstable`).
MAX_RETRIES = 4
#: Largest number of values a range may expand to.
MAX_AXIS_VALUES = 100_000

_DEVICE_PATTERN = re.compile(r"^(auto|cpu|cuda|cuda:\d+)$")


class ConfigError(ValueError):
    """A sweep file or scene parameters that cannot run; ``str()`` lists every problem.

    Attributes:
        problems: one line per problem, ``"<key path>: got <value>; allowed: <what>"``.
        source: the file (or "scene parameters") the problems are in.
    """

    def __init__(self, problems, source: str | None = None):
        self.problems = list(problems) if not isinstance(problems, str) else [problems]
        self.source = source
        super().__init__(str(self))

    def __str__(self) -> str:
        head = f"{self.source}: " if self.source else ""
        n = len(self.problems)
        if n == 1:
            return f"{head}invalid: {self.problems[0]}"
        return f"{head}{n} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)


class SweepWarning(UserWarning):
    """A legal but suspicious sweep setting (printed, never fatal)."""


# --------------------------------------------------------------------------- pydantic schema

class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class LinspaceRange(_Strict):
    """``{start, stop, num}``: ``num`` evenly spaced values from start to stop inclusive."""

    start: float
    stop: float
    num: int


class StepRange(_Strict):
    """``{start, stop, step}``: start, start + step, ... up to stop inclusive (within 1e-9 step)."""

    start: float
    stop: float
    step: float


def _axis_kind(value: Any) -> str | None:
    if isinstance(value, dict):
        has_num, has_step = "num" in value, "step" in value
        if has_num == has_step:
            return None  # neither or both: reported as a bad range
        return "<step>" if has_step else "<linspace>"
    if isinstance(value, (list, tuple)):
        return "<list>"
    return "<number>"


Axis = Annotated[
    Union[
        Annotated[list[float], Tag("<list>")],
        Annotated[LinspaceRange, Tag("<linspace>")],
        Annotated[StepRange, Tag("<step>")],
        Annotated[float, Tag("<number>")],
    ],
    Discriminator(_axis_kind),
]

AXIS_ALLOWED = ("a number, a list of numbers, {start, stop, num} (linspace) or "
                "{start, stop, step}")


class ClusterSection(_Strict):
    """``cluster:``: run one Dask task per batch.

    Attributes:
        scheduler: address of an existing dask.distributed scheduler (``tcp://host:8786``).
        n_workers: start a `distributed.LocalCluster` with this many worker processes instead.
        threads_per_worker: threads of each local worker (Warp's CPU device uses one).
        gpu_resource: name of the worker resource a CUDA batch asks one unit of; start remote
            workers with ``dask worker ADDRESS --resources GPU=1`` (one per GPU).
    """

    scheduler: Optional[str] = None
    n_workers: Optional[int] = None
    threads_per_worker: int = 1
    gpu_resource: str = "GPU"


def _scene_field_types() -> dict[str, tuple[Any, Any]]:
    """pydantic (type, default) of each `SceneParameters` field a ``scene:`` section may set."""
    hints = typing.get_type_hints(SceneParameters)
    out = {}
    for f in dataclasses.fields(SceneParameters):
        tp = hints[f.name]
        origin = typing.get_origin(tp)
        args = typing.get_args(tp)
        if tp is dict or origin is dict:
            tp = dict[str, bool]
        elif origin in (Union, types.UnionType) and any(typing.get_origin(a) is tuple for a in args):
            tp = Optional[list[float]]
        elif origin is tuple:
            tp = list[float]
        out[f.name] = (tp, None)
    return out


_SCENE_TYPES = _scene_field_types()

SceneSection = create_model(
    "SceneSection",
    __base__=_Strict,
    name=(Literal[SCENES], ...),  # type: ignore[valid-type]
    **{k: (Optional[tp], None) for k, (tp, _) in _SCENE_TYPES.items()
       if k not in RUN_KEYS and k not in GRID_KEYS},
)

# `--set key=value` overrides of `warpvdw scene`: every SceneParameters field.
SceneOverrides = create_model(
    "SceneOverrides", __base__=_Strict,
    **{k: (Optional[tp], None) for k, (tp, _) in _SCENE_TYPES.items()},
)


class SweepFile(_Strict):
    """Top level of a sweep file (see the module docstring and `load_sweep`)."""

    description: str = ""
    scene: SceneSection
    temperatures: Axis
    M: Axis
    replicas: int
    equilibration_steps: int = SceneParameters.equilibration_steps
    steps: int = SceneParameters.steps
    sample_every: int = SceneParameters.sample_every
    integrator: Literal["verlet", "rk4"] = SceneParameters.integrator  # type: ignore[assignment]
    dt: Union[float, Literal["auto"]] = SceneParameters.dt
    retry_unstable: int = SceneParameters.retry_unstable
    precision: Literal["float32", "float64"] = SceneParameters.precision  # type: ignore[assignment]
    device: Optional[str] = None
    batch_size: Optional[int] = None
    checkpoint_every: int = 0
    cluster: Optional[ClusterSection] = None


_ALLOWED_KEYS = {
    (): list(SweepFile.model_fields),
    ("scene",): list(SceneSection.model_fields),
    ("cluster",): list(ClusterSection.model_fields),
    ("temperatures",): ["start", "stop", "num", "step"],
    ("M",): ["start", "stop", "num", "step"],
}


# --------------------------------------------------------------------------- YAML loading

_FLOAT_RE = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)
                           |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?)$""", re.X)


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-3`` as a float (YAML 1.1 wants ``1.0e-3``) and records
    duplicate keys instead of silently keeping the last one."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            try:
                key = self.construct_object(key_node, deep=True)
                hash(key)
            except Exception:  # unhashable keys: let the base class complain
                continue
            if key in seen:
                self.duplicate_keys.append(
                    f"{key}: given twice (lines {seen[key] + 1} and {key_node.start_mark.line + 1}); "
                    "allowed: each key once")
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def _load_yaml(text: str, source: str) -> tuple[Any, list[str]]:
    loader = _Loader(text)
    loader.duplicate_keys = []
    try:
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ConfigError([f"YAML syntax: {exc}".replace("\n", " ")], source) from None
    finally:
        loader.dispose()
    return data, loader.duplicate_keys


# --------------------------------------------------------------------------- error formatting

def format_path(loc) -> str:
    """``("temperatures", 2)`` -> ``temperatures[2]``; ``("scene", "H")`` -> ``scene.H``.
    Union tags (``<list>``) are dropped."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif isinstance(part, str) and part.startswith("<"):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _clean_loc(loc) -> tuple:
    return tuple(p for p in loc if not (isinstance(p, str) and p.startswith("<")))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _pydantic_problems(exc: ValidationError, allowed_keys: dict | None = None
                       ) -> tuple[list[str], set[tuple]]:
    """Readable problems and the set of (cleaned) locations that failed. ``allowed_keys``:
    parent location -> the keys allowed there (for unknown-key messages)."""
    allowed_keys = _ALLOWED_KEYS if allowed_keys is None else allowed_keys
    problems, bad = [], set()
    for err in exc.errors():
        loc = _clean_loc(err["loc"])
        bad.add(loc)
        path = format_path(loc)
        kind = err["type"]
        value = err.get("input")
        if kind == "extra_forbidden":
            key = loc[-1]
            parent = loc[:-1]
            allowed = allowed_keys.get(parent, [])
            if parent == ("scene",) and key in RUN_KEYS:
                problems.append(f"{path}: set {key!r} at the top level of the sweep file, not under scene:")
                continue
            if parent == ("scene",) and key in GRID_KEYS:
                problems.append(f"{path}: {key!r} comes from the grid; set {GRID_KEYS[key]!r} at the "
                                "top level")
                continue
            hint = difflib.get_close_matches(str(key), allowed, n=1)
            did = f" (did you mean {hint[0]!r}?)" if hint else ""
            problems.append(f"{path}: unknown key{did}; allowed: {', '.join(allowed)}")
        elif kind == "missing":
            problems.append(f"{path}: missing; required")
        elif kind in ("union_tag_invalid", "union_tag_not_found"):
            problems.append(f"{path}: got {_short(value)}; allowed: a range with exactly one of "
                            "num (linspace) or step: {start, stop, num} or {start, stop, step}")
        elif err["loc"] and err["loc"][-1] == "<number>":
            problems.append(f"{path}: got {_short(value)}; allowed: {AXIS_ALLOWED}")
        else:
            msg = err["msg"]
            msg = msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
            problems.append(f"{path}: got {_short(value)}; allowed: {msg}")
    return problems, bad


# --------------------------------------------------------------------------- range checks

def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Checker:
    """Collects range problems; skips values whose type already failed (``bad`` locations)."""

    def __init__(self, bad: set[tuple] | None = None):
        self.problems: list[str] = []
        self.warnings: list[str] = []
        self.bad = bad or set()

    def valid(self, loc: tuple) -> bool:
        """True when no failed location is ``loc``, inside it, or contains it."""
        for b in self.bad:
            n = min(len(b), len(loc))
            if b[:n] == loc[:n]:
                return False
        return True

    def add(self, loc: tuple, value, allowed: str, note: str = "") -> None:
        self.problems.append(f"{format_path(loc)}: got {_short(value)}{note}; allowed: {allowed}")

    def number(self, loc, value, *, gt=None, ge=None, lt=None, le=None, integer=False,
               allowed: str | None = None) -> bool:
        """Check a finite number against bounds; returns whether it passed."""
        if value is None or not self.valid(loc):
            return False
        if not _is_num(value) or (integer and not isinstance(value, int)):
            self.add(loc, value, allowed or ("an integer" if integer else "a number"))
            return False
        ok = math.isfinite(value)
        ok = ok and (gt is None or value > gt) and (ge is None or value >= ge)
        ok = ok and (lt is None or value < lt) and (le is None or value <= le)
        if not ok:
            if allowed is None:
                parts = [f"> {gt:g}" if gt is not None else None, f">= {ge:g}" if ge is not None else None,
                         f"< {lt:g}" if lt is not None else None, f"<= {le:g}" if le is not None else None]
                allowed = (("an integer " if integer else "a finite number ")
                           + " and ".join(p for p in parts if p)).strip()
            self.add(loc, value, allowed)
        return ok


def _expand_axis(raw, loc: tuple, chk: _Checker, *, lower: float, strict: bool,
                 what: str) -> list[float] | None:
    """Values of a grid axis (sorted ascending, rounded to 12 significant digits), or None
    when it has problems (recorded in ``chk``). ``lower``/``strict``: each value must be
    > lower (strict) or >= lower."""
    if not chk.valid(loc) or raw is None:
        return None
    bound = f"{'>' if strict else '>='} {lower:g}"

    def in_range(v):
        return math.isfinite(v) and (v > lower if strict else v >= lower)

    values: list[float] = []
    ok = True
    if isinstance(raw, dict):
        start, stop = raw["start"], raw["stop"]
        for key in ("start", "stop"):
            if not in_range(raw[key]):
                chk.add(loc + (key,), raw[key], f"a finite number {bound} ({what})")
                ok = False
        if "num" in raw:
            num = raw["num"]
            if num < 1 or num > MAX_AXIS_VALUES:
                chk.add(loc + ("num",), num, f"1 <= num <= {MAX_AXIS_VALUES}")
                ok = False
            if ok:
                values = [start] if num == 1 else [start + (stop - start) * k / (num - 1) for k in range(num)]
                if num > 1 and start == stop:
                    chk.add(loc + ("stop",), stop, f"stop != start when num > 1 (values would repeat)")
                    ok = False
        else:
            step = raw["step"]
            if not (math.isfinite(step) and step > 0):
                chk.add(loc + ("step",), step, "a finite number > 0")
                ok = False
            elif ok and stop < start:
                chk.add(loc + ("stop",), stop, f">= start = {start:g} (step ranges count upwards)")
                ok = False
            elif ok:
                n = int(math.floor((stop - start) / step + 1e-9)) + 1
                if n > MAX_AXIS_VALUES:
                    chk.add(loc + ("step",), step, f"a step giving at most {MAX_AXIS_VALUES} values")
                    ok = False
                else:
                    values = [start + k * step for k in range(n)]
        if not ok:
            return None
    else:
        items = raw if isinstance(raw, list) else [raw]
        if not items:
            chk.add(loc, raw, "at least one value")
            return None
        seen: dict[float, int] = {}
        for i, v in enumerate(items):
            iloc = loc + (i,) if isinstance(raw, list) else loc
            if not in_range(v):
                chk.add(iloc, v, f"a finite number {bound} ({what})")
                ok = False
                continue
            key = float(f"{v:.12g}")
            if key in seen:
                chk.add(iloc, v, "distinct values", note=f" (same as {format_path(loc + (seen[key],))})")
                ok = False
            seen[key] = i
        if not ok:
            return None
        values = list(items)
    return sorted(float(f"{float(v):.12g}") for v in values)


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

    ok = {}
    # "auto": sized for its temperatures (warpvdw.scenes.resolve_geometry), >= 2H by construction
    auto_size = v["n_particles"] == "auto"
    ok["n_particles"] = auto_size or chk.number(loc("n_particles"), v["n_particles"], ge=1,
                                                integer=True, allowed="an integer >= 1 or 'auto'")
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
    # the terms' coefficients with the ranges their modules declare (warpvdw.terms)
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
    chk.number(loc("initial_temperature"), v["initial_temperature"], gt=0)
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

    effects = v.get("effects") or {}
    known = [f.name for f in dataclasses.fields(Effects)]
    ok["effects"] = chk.valid(loc("effects"))
    if ok["effects"]:
        for name in effects:
            if name not in known:
                hint = difflib.get_close_matches(name, known, n=1)
                did = f" (did you mean {hint[0]!r}?)" if hint else ""
                chk.problems.append(f"{format_path(loc('effects') + (name,))}: unknown effect{did}; "
                                    f"allowed: {', '.join(known)}")
                ok["effects"] = False
        if ok["effects"] and Ms:
            M = np.asarray(Ms, float)
            for name, term in SWITCHES.items():
                on = effects.get(name, bool(term.default_on(SimpleNamespace(**v), M))
                                 if term.default_on else False)
                for need in term.requires:
                    if on and effects.get(need) is False:
                        chk.add(loc("effects") + (need,), False,
                                f"{need} on while {name} is ({term.summary}), or set "
                                f"effects.{name}: false")

    # close packing of a lone particle: its own kernel weight m W(0, h)
    if ok["h"] and ok["mass"] and ok["dim"]:
        floor = Physics(dim=v["dim"], h=v["h"], H=max(v["h"], v["H"] if ok["H"] else v["h"])) \
            .density_floor(v["mass"])
        if floor * B_EXCLUDED >= 1:
            chk.add(loc("h"), v["h"], f"h large enough that a particle's own density m W(0, h) "
                    f"= {floor:.3g} is below close packing 1/b = {1 / B_EXCLUDED:g}")

    # periodic box >= twice the largest support radius in every direction
    need = ("n_particles", "mean_density", "aspect_ratio", "dim", "mass", "h", "H", "box")
    if all(ok.get(k, True) for k in need) and not (auto_size and box is None):
        lengths = _box_lengths(v)
        adaptive = bool(v.get("adaptive_h")) or bool(effects.get("adaptive_h"))
        cohesion = effects.get("cohesion", True)
        reach = max(v["h"], v["H"] if cohesion else v["h"]) * (_FLUID.h_max_factor if adaptive else 1.0)
        if v["core_strength"] and ok["core_radius"]:
            reach = max(reach, v["core_radius"])
        if min(lengths) < 2 * reach:
            which = "2H" if cohesion else "2h"
            if adaptive:
                which += f" x h_max_factor {_FLUID.h_max_factor:g}"
            shape = " x ".join(f"{L:.4g}" for L in lengths)
            if box is not None:
                chk.add(loc("box"), box, f"every box length >= {which} = {2 * reach:.4g}")
            else:
                d, ar = v["dim"], v["aspect_ratio"]
                side_min = 2 * reach / min(1.0, ar)
                n_min = math.ceil(v["mean_density"] * ar * side_min**d / v["mass"] - 1e-9)
                chk.add(loc("n_particles"), v["n_particles"],
                        f"a box >= {which} = {2 * reach:.4g} in every direction: n_particles >= "
                        f"{n_min} at mean_density {v['mean_density']:g} and aspect_ratio {ar:g} "
                        "(or a lower mean_density)",
                        note=f" (box {shape})")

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


# --------------------------------------------------------------------------- the config object

@dataclass(frozen=True)
class Cluster:
    """Resolved ``cluster:`` section (see `ClusterSection`)."""

    scheduler: str | None = None
    n_workers: int | None = None
    threads_per_worker: int = 1
    gpu_resource: str = "GPU"


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: the grid, the scene's parameters and how to run it.

    Attributes:
        scene: scene name (`warpvdw.scenes.SCENES`).
        temperatures: (nT,) target temperatures, ascending [reduced temperature].
        Ms: (nM,) gradient coefficients M, ascending [reduced units].
        replicas: replicas per (T, M) point; replica k has seed ``params.seed + k``.
        params: `SceneParameters` shared by every point (its ``temperature`` and ``M`` are the
            first grid values; each batch sets its own).
        device: requested device ("cpu", "cuda", "cuda:N") or None for auto.
        batch_size: most replicas (T x M x replica points) per batch, or None: fit the device.
        checkpoint_every: checkpoint a running batch every this many samples (0: never); a
            killed run resumes each unfinished batch from its last checkpoint.
        cluster: `Cluster` or None.
        description: free text from the file.
        text: the sweep file's text, as read.
        path: where it was read from (None for text).
        warnings: legal but suspicious settings (also issued as `SweepWarning`).
        dt_rule, dt_limiting_effect: where the step came from when the file asked for
            ``dt: auto`` (set by `warpvdw.sweep.resolve_time_step`; empty for a fixed dt).
    """

    scene: str
    temperatures: tuple[float, ...]
    Ms: tuple[float, ...]
    replicas: int
    params: SceneParameters
    device: str | None = None
    batch_size: int | None = None
    checkpoint_every: int = 0
    cluster: Cluster | None = None
    description: str = ""
    text: str = ""
    path: str | None = None
    warnings: tuple[str, ...] = ()
    dt_rule: str = ""
    dt_limiting_effect: str = ""

    @property
    def n_points(self) -> int:
        """Number of (T, M, replica) points."""
        return len(self.temperatures) * len(self.Ms) * self.replicas

    @property
    def text_sha256(self) -> str:
        """SHA-256 of the sweep file's text (hex)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    def parameter_dict(self) -> dict:
        """Canonical scene parameters (all `SceneParameters` fields except temperature and M)."""
        d = dataclasses.asdict(self.params)
        for k in GRID_KEYS:
            d.pop(k)
        if d.get("box") is not None:
            d["box"] = [float(x) for x in d["box"]]
        return d

    def identity(self) -> dict:
        """What makes two sweeps the same sweep: scene, parameters, grid, package version.
        Execution settings (device, batch_size, checkpoint_every, cluster) are not part of it."""
        from . import __version__

        return {"format": 1, "scene": self.scene, "parameters": self.parameter_dict(),
                "temperatures": list(self.temperatures), "M": list(self.Ms),
                "replicas": self.replicas, "warpvdw_version": __version__}

    @property
    def sweep_hash(self) -> str:
        """Hash (16 hex digits) of `identity`: the id of the sweep a directory holds."""
        from .schema import config_hash

        return config_hash(self.identity())

    def describe(self, device: str | None = None, batch_size: int | None = None) -> str:
        """One line, e.g. ``"quench, 5 temperatures x 2 M x 4 replicas = 40 points in 3 batches
        (<= 64 replicas a batch, cpu)"``. The batch count uses ``batch_size`` (default: the
        file's, else the default for ``device`` or the file's device when that can be seen)."""
        from .sweep import default_batch_size, plan_batches

        nT, nM = len(self.temperatures), len(self.Ms)
        head = (f"{self.scene}, {nT} temperature{'s' if nT != 1 else ''} x {nM} M x "
                f"{self.replicas} replica{'s' if self.replicas != 1 else ''} = {self.n_points} "
                f"point{'s' if self.n_points != 1 else ''}")
        size = batch_size or self.batch_size
        where = ""
        if size is None:
            try:
                from .device import resolve_device

                dev = resolve_device(device or self.device)
                size = default_batch_size(self.params, dev)
                where = f", default for {dev}"
            except Exception:
                return f"{head}; batches sized at run time on {device or self.device}"
        n = len(plan_batches(self, size))
        return f"{head} in {n} batch{'es' if n != 1 else ''} (<= {size} replicas a batch{where})"


def _merged_scene_values(given: dict) -> dict:
    defaults = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                for f in dataclasses.fields(SceneParameters)}
    return {**defaults, **{k: v for k, v in given.items() if v is not None}}


def parse_sweep(text: str, source: str = "sweep", path: str | None = None) -> SweepConfig:
    """Validate a sweep file's text; see `load_sweep`."""
    data, problems = _load_yaml(text, source)
    if data is None:
        raise ConfigError(["the file is empty; allowed: a mapping with scene, temperatures, M, "
                           "replicas, ..."], source)
    if not isinstance(data, dict):
        raise ConfigError([f"(top level): got {_short(data)}; allowed: a mapping of keys "
                           f"({', '.join(SweepFile.model_fields)})"], source)
    if isinstance(data.get("scene"), str):
        data["scene"] = {"name": data["scene"]}
    bad: set[tuple] = set()
    model = None
    try:
        model = SweepFile.model_validate(data)
    except ValidationError as exc:
        p, bad = _pydantic_problems(exc)
        problems += p
    chk = _Checker(bad)

    raw_scene = data.get("scene") if isinstance(data.get("scene"), dict) else {}
    scene_name = raw_scene.get("name") if chk.valid(("scene", "name")) else None
    given = {k: v for k, v in raw_scene.items() if k != "name" and k in _SCENE_TYPES
             and k not in RUN_KEYS and k not in GRID_KEYS and chk.valid(("scene", k))}
    run_defaults = {k: SweepFile.model_fields[k].default for k in RUN_KEYS}
    run_vals = {**run_defaults, **{k: data[k] for k in RUN_KEYS if k in data}}

    temps = _expand_axis(data.get("temperatures"), ("temperatures",), chk, lower=0.0, strict=True,
                         what="temperatures must be > 0; supercritical ones are allowed")
    Ms = _expand_axis(data.get("M"), ("M",), chk, lower=0.0, strict=False,
                      what="M >= 0; M = 0 switches the capillary term off")
    chk.number(("replicas",), data.get("replicas"), ge=1, integer=True)
    _check_run_values(run_vals, chk)
    values = _merged_scene_values(given)
    _check_scene_values(values, chk, ("scene",), scene_name, temps, Ms)
    if "batch_size" in data and data["batch_size"] is not None:
        chk.number(("batch_size",), data["batch_size"], ge=1, integer=True)
    if "checkpoint_every" in data and data["checkpoint_every"] is not None:
        chk.number(("checkpoint_every",), data["checkpoint_every"], ge=0, integer=True)
    dev = data.get("device")
    if dev is not None and chk.valid(("device",)) and not _DEVICE_PATTERN.match(dev):
        chk.add(("device",), dev, "'auto', 'cpu', 'cuda' or 'cuda:N'")
    cl = data.get("cluster")
    if isinstance(cl, dict) and chk.valid(("cluster",)):
        if cl.get("scheduler") is not None and cl.get("n_workers") is not None:
            chk.add(("cluster", "n_workers"), cl["n_workers"],
                    "either cluster.scheduler (an existing cluster) or cluster.n_workers (a local one)")
        if cl.get("n_workers") is not None:
            chk.number(("cluster", "n_workers"), cl["n_workers"], ge=1, integer=True)
        chk.number(("cluster", "threads_per_worker"), cl.get("threads_per_worker", 1), ge=1,
                   integer=True)
    problems += chk.problems
    if problems or model is None:
        raise ConfigError(problems or ["invalid sweep file"], source)

    for w in chk.warnings:
        warnings.warn(f"{source}: {w}", SweepWarning, stacklevel=3)
    box = values.get("box")
    params = SceneParameters(**{**values, "box": tuple(box) if box is not None else None,
                                **run_vals, "temperature": temps[0], "M": Ms[0]})
    # one geometry for the whole grid: sized for (or checked at) its widest interfaces
    try:
        params = resolve_geometry(model.scene.name, params, temps, Ms)
        geometry = bulk_geometry_problems(model.scene.name, params, temps, Ms)
    except ValueError as exc:   # a geometry that cannot be built (the message names the key)
        raise ConfigError([f"scene.{exc}"], source) from None
    if geometry:
        raise ConfigError([f"scene.{p}" for p in geometry], source)
    for w in window_problems(params):
        warnings.warn(f"{source}: {w}", SweepWarning, stacklevel=3)
    cluster = None
    if model.cluster is not None:
        cluster = Cluster(**model.cluster.model_dump())
    device = None if model.device in (None, "auto") else model.device
    return SweepConfig(scene=model.scene.name, temperatures=tuple(temps), Ms=tuple(Ms),
                       replicas=model.replicas, params=params, device=device,
                       batch_size=model.batch_size, cluster=cluster,
                       checkpoint_every=model.checkpoint_every,
                       description=model.description, text=text, path=path,
                       warnings=tuple(chk.warnings))


def load_sweep(path) -> SweepConfig:
    """Read and validate a sweep file; nothing runs and no device is touched.

    Args:
        path: a YAML sweep file (schema in the module docstring and ``sweeps/*.yaml``).
    Returns:
        `SweepConfig`.
    Raises:
        ConfigError: every problem of the file at once (unknown keys, wrong types, out of
            range values), each naming its key path, the bad value and what is allowed.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"cannot read the file: {exc.strerror or exc}"], str(path)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError([f"not a text file: byte {exc.start} is not UTF-8; allowed: a YAML "
                           "sweep file (see sweeps/*.yaml)"], str(path)) from None
    if "\x00" in text:
        raise ConfigError(["not a text file (it holds NUL bytes); allowed: a YAML sweep file "
                           "(see sweeps/*.yaml)"], str(path))
    return parse_sweep(text, source=str(path), path=str(p))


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


def validate_scene_parameters(overrides: dict) -> SceneParameters:
    """`SceneParameters` from ``key -> value`` overrides (``warpvdw scene --set k=v``), with the
    same type and range checks as a sweep's ``scene:`` section plus the run keys (temperature,
    M, steps, dt, ...). Raises `ConfigError` (a ValueError) naming every bad key."""
    source = "scene parameters"
    if not isinstance(overrides, dict):
        raise ConfigError([f"got {_short(overrides)}; allowed: key=value pairs"], source)
    problems: list[str] = []
    bad: set[tuple] = set()
    try:
        SceneOverrides.model_validate(overrides)
    except ValidationError as exc:
        problems, bad = _pydantic_problems(exc, {(): list(SceneOverrides.model_fields)})
    chk = _Checker(bad)
    given = {k: v for k, v in overrides.items() if k in _SCENE_TYPES and chk.valid((k,))}
    values = _merged_scene_values(given)
    problems += scene_parameter_problems(values, chk)
    if problems:
        raise ConfigError(problems, source)
    box = values.get("box")
    return SceneParameters(**{**values, "box": tuple(box) if box is not None else None})
