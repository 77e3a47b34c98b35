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
      scheduler: tcp://host:8786    # or n_workers: 4 for a local cluster, or
                                    # kind: slurm, jobs: 2, gpus_per_job: 4, memory: 64GiB, ...

Validation runs in two passes that both always run: pydantic checks the structure (unknown
keys, types; extra keys are forbidden everywhere), then range and consistency checks run on
every value that has the right type. `ConfigError` lists all problems, each naming its key path
(``temperatures[2]``, ``scene.H``), the bad value and what is allowed. Nothing in this module
touches a device: a sweep can be validated on a machine without a GPU.

All quantities are in the reduced units of `warpvdw.engine.physics` (a = 2, b = 0.5, k_b = 1).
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
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Tag,
    ValidationError,
    create_model,
)

from warpvdw import __version__
from warpvdw.problems import ConfigError, _Checker, _short, format_path
from warpvdw.scenes.coexistence import window_problems
from warpvdw.scenes.geometry import bulk_geometry_problems, resolve_geometry
from warpvdw.scenes.parameters import (
    EXECUTION_FIELDS,
    SCENES,
    SceneParameters,
    _check_run_values,
    _check_scene_values,
    scene_parameter_problems,
)
from warpvdw.schema import config_hash

#: Keys of `SceneParameters` that a sweep sets at the top level (not under ``scene:``).
RUN_KEYS = ("equilibration_steps", "steps", "sample_every", "integrator", "dt", "precision",
            "retry_unstable")
#: Keys of `SceneParameters` that come from the grid.
GRID_KEYS = {"temperature": "temperatures", "M": "M"}
#: Largest number of values a range may expand to.
MAX_AXIS_VALUES = 100_000

_DEVICE_PATTERN = re.compile(r"^(auto|cpu|cuda|cuda:\d+)$")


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


@dataclass(frozen=True)
class Cluster:
    """Resolved ``cluster:`` section; each field is the key of the same name (`ClusterSection`
    says what it means), the defaults are those of a file that leaves the key out."""

    kind: str = "dask"
    scheduler: str | None = None
    n_workers: int | None = None
    threads_per_worker: int = 1
    gpu_resource: str = "GPU"
    retries: int = 2
    queue: str | None = None
    account: str | None = None
    walltime: str | None = None
    jobs: int = 1
    gpus_per_job: int = 1
    cores_per_job: int | None = None
    memory: str | None = None
    job_extra_directives: tuple[str, ...] = ()
    local_directory: str | None = None
    python: str | None = None


#: ``cluster:`` keys of each kind (``gpu_resource`` and ``retries`` belong to both).
CLUSTER_KIND_KEYS = {
    "dask": ("scheduler", "n_workers", "threads_per_worker"),
    "slurm": ("queue", "account", "walltime", "jobs", "gpus_per_job", "cores_per_job", "memory",
              "job_extra_directives", "local_directory", "python"),
}
WALLTIME_FORMS = "a SLURM time limit: 'HH:MM:SS', 'D-HH:MM:SS', 'D-HH', 'MM:SS' or 'MM'"


def walltime_seconds(text) -> int | None:
    """Seconds of a SLURM time limit (``MM``, ``MM:SS``, ``HH:MM:SS``, ``D-HH``, ``D-HH:MM``,
    ``D-HH:MM:SS``), or None when ``text`` is not one (or is zero)."""
    if not isinstance(text, str):
        return None
    m = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", text.strip())
    if m is None:
        return None
    days, a, b, c = m.groups()
    if days is not None:                      # D-HH[:MM[:SS]]
        h, mi, s = int(a), int(b or 0), int(c or 0)
        if h > 23:
            return None
    elif c is not None:                       # HH:MM:SS
        h, mi, s = int(a), int(b), int(c)
    elif b is not None:                       # MM:SS
        h, mi, s = 0, int(a), int(b)
    else:                                     # MM
        h, mi, s = 0, int(a), 0
    if (mi > 59 and (days is not None or c is not None)) or s > 59:
        return None
    total = ((int(days or 0) * 24 + h) * 60 + mi) * 60 + s
    return total or None


class ClusterSection(_Strict):
    """``cluster:``: run one Dask task per batch.

    Attributes:
        kind: ``dask`` (default): an existing scheduler or a local cluster; ``slurm``: SLURM
            jobs through dask-jobqueue (extra ``warpvdw[slurm]``), started and stopped by the
            run, one worker process per GPU (`warpvdw.sweep.slurm`).
        scheduler: (dask) address of an existing dask.distributed scheduler (``tcp://host:8786``).
        n_workers: (dask) start a `distributed.LocalCluster` with this many worker processes.
        threads_per_worker: (dask) threads of each local worker (Warp's CPU device uses one).
        gpu_resource: name of the worker resource a CUDA batch asks one unit of; start remote
            workers with ``dask worker ADDRESS --resources GPU=1`` (one per GPU).
        retries: times a batch is tried again after it raised or its worker was lost (a
            retried batch resumes from its last checkpoint when ``checkpoint_every`` is set).
            Lost workers count only on a scheduler the run starts (local or SLURM); an
            existing one keeps its ``distributed.scheduler.allowed-failures``.
        queue: (slurm) partition (``#SBATCH -p``).
        account: (slurm) account to charge (``#SBATCH -A``).
        walltime: (slurm) time limit of each job, e.g. ``04:00:00`` or ``1-12:00:00``. Workers
            retire shortly before it and an ended job is replaced by a new one.
        jobs: (slurm) number of SLURM jobs kept running while the sweep runs.
        gpus_per_job: (slurm) GPUs of each job (``--gres=gpu:N``); one worker process each.
        cores_per_job: (slurm) CPU cores booked per job (default: one per GPU).
        memory: (slurm, required) host memory of one job, e.g. ``64GiB`` (shared by its
            workers: each is restarted by its nanny beyond memory / gpus_per_job).
        job_extra_directives: (slurm) more ``#SBATCH`` options, e.g. ``[--constraint=a100]``;
            one that asks for GPUs (``--gres``, ``--gpus...``, ``-G``) replaces
            ``--gres=gpu:N``.
        local_directory: (slurm) the workers' scratch folder on the nodes (``$TMPDIR``).
        python: (slurm) Python on the nodes (default: the one running ``warpvdw run``).

    What a slurm section leaves out (interface, log directory, job_script_prologue, ...) comes
    from dask-jobqueue's own configuration (``~/.config/dask/jobqueue.yaml``, ``jobqueue.slurm``).
    """

    kind: Literal["dask", "slurm"] = Cluster.kind  # type: ignore[assignment]
    scheduler: Optional[str] = None
    n_workers: Optional[int] = None
    threads_per_worker: int = Cluster.threads_per_worker
    gpu_resource: str = Cluster.gpu_resource
    retries: int = Cluster.retries
    queue: Optional[str] = None
    account: Optional[str] = None
    walltime: Any = None            # checked in `_check_cluster` (YAML may read 12:00:00 oddly)
    jobs: int = Cluster.jobs
    gpus_per_job: int = Cluster.gpus_per_job
    cores_per_job: Optional[int] = None
    memory: Optional[str] = None
    job_extra_directives: list[str] = []
    local_directory: Optional[str] = None
    python: Optional[str] = None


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
# YAML 1.1 reads 12:00:00 as the base-60 integer 43200 (and 04:00:00 as a string); a SLURM
# walltime is a string either way, so integers here are YAML 1.2's: no base 60.
_INT_RE = re.compile(r"^(?:[-+]?0b[0-1_]+|[-+]?0[0-7_]+|[-+]?(?:0|[1-9][0-9_]*)|[-+]?0x[0-9a-fA-F_]+)$")
_Loader.yaml_implicit_resolvers = {
    first: [(tag, _INT_RE if tag == "tag:yaml.org,2002:int" else regexp) for tag, regexp in rs]
    for first, rs in _Loader.yaml_implicit_resolvers.items()}


def parse_value(text: str):
    """One ``--set`` value read as the sweep file's YAML reads it (numbers like ``1e-3``,
    lists, booleans; ``12:00:00`` a string). Raises yaml.YAMLError."""
    loader = _Loader(text)
    loader.duplicate_keys = []
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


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


#: The tag pydantic puts in an error's location for each member of a union ("int",
#: "literal['auto']"): one field's problem, reported once with every member's allowed values.
_UNION_MEMBER = re.compile(r"^(int|float|str|bool|none|(literal|list|tuple|dict)\[.*\])$")


def _clean_loc(loc) -> tuple:
    return tuple(p for p in loc if not (isinstance(p, str) and (p.startswith("<")
                                                                  or _UNION_MEMBER.match(p))))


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
            head = f"{path}: got {_short(value)}; allowed: "
            if problems and problems[-1].startswith(head):     # another member of a union
                problems[-1] += f" or {msg}"
            else:
                problems.append(head + msg)
    return problems, bad


# --------------------------------------------------------------------------- range checks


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
                    chk.add(loc + ("stop",), stop, "stop != start when num > 1 (values would repeat)")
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


# --------------------------------------------------------------------------- the config object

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
        checkpoint_every: checkpoint a running batch every this many samples, and its
            equilibration every this many x sample_every steps (0: never); a killed run
            resumes each unfinished batch from its last checkpoint.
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
        Execution settings (device, batch_size, checkpoint_every, cluster and the scene's
        `EXECUTION_FIELDS`) are not part of it."""
        parameters = {k: v for k, v in self.parameter_dict().items() if k not in EXECUTION_FIELDS}
        return {"format": 1, "scene": self.scene, "parameters": parameters,
                "temperatures": list(self.temperatures), "M": list(self.Ms),
                "replicas": self.replicas, "warpvdw_version": __version__}

    @property
    def sweep_hash(self) -> str:
        """Hash (16 hex digits) of `identity`: the id of the sweep a directory holds."""
        return config_hash(self.identity())

def _merged_scene_values(given: dict) -> dict:
    defaults = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                for f in dataclasses.fields(SceneParameters)}
    return {**defaults, **{k: v for k, v in given.items() if v is not None}}


def _check_cluster(cl: dict, device, chk: _Checker) -> None:
    """Range and consistency checks of a ``cluster:`` mapping (types: `ClusterSection`)."""
    loc = ("cluster",)
    kind = cl.get("kind", Cluster.kind)
    if not chk.valid(loc + ("kind",)):
        return
    other = "slurm" if kind == "dask" else "dask"
    for key in CLUSTER_KIND_KEYS[other]:
        if cl.get(key) is not None:
            chk.add(loc + (key,), cl[key], f"only with cluster.kind: {other}"
                    + (" (kind slurm starts its own scheduler, one worker per GPU)"
                       if other == "dask" else ""))
    chk.number(loc + ("retries",), cl.get("retries", Cluster.retries), ge=0, integer=True)
    if kind == "dask":
        if cl.get("scheduler") is not None and cl.get("n_workers") is not None:
            chk.add(loc + ("n_workers",), cl["n_workers"],
                    "either cluster.scheduler (an existing cluster) or cluster.n_workers (a local one)")
        if cl.get("n_workers") is not None:
            chk.number(loc + ("n_workers",), cl["n_workers"], ge=1, integer=True)
        chk.number(loc + ("threads_per_worker",),
                   cl.get("threads_per_worker", Cluster.threads_per_worker), ge=1, integer=True)
        return
    if isinstance(device, str) and device not in ("auto", "cuda"):
        chk.add(("device",), device, "auto or cuda with cluster.kind: slurm (each worker sees "
                "only its own GPU)")
    chk.number(loc + ("jobs",), cl.get("jobs", Cluster.jobs), ge=1, integer=True)
    gpus = cl.get("gpus_per_job", Cluster.gpus_per_job)
    gpus_ok = chk.number(loc + ("gpus_per_job",), gpus, ge=1, integer=True)
    if cl.get("cores_per_job") is not None and gpus_ok:
        chk.number(loc + ("cores_per_job",), cl["cores_per_job"], ge=gpus, integer=True,
                   allowed=f"an integer >= gpus_per_job = {gpus} (one core per worker at least)")
    wall = cl.get("walltime")
    if wall is not None and walltime_seconds(wall) is None:
        chk.add(loc + ("walltime",), wall, WALLTIME_FORMS + ", e.g. '04:00:00' or '1-12:00:00'")
    memory = cl.get("memory")
    if memory is None and chk.valid(loc + ("memory",)):
        chk.problems.append("cluster.memory: missing; allowed: the host memory of one job, e.g. "
                            "'64GiB' (required with cluster.kind: slurm)")
    elif memory is not None and chk.valid(loc + ("memory",)):
        from dask.utils import parse_bytes

        try:
            ok = parse_bytes(memory) > 0
        except (ValueError, TypeError):
            ok = False
        if not ok:
            chk.add(loc + ("memory",), memory, "a size such as '64GiB' or '500MB'")
    if chk.valid(loc + ("job_extra_directives",)):
        for i, d in enumerate(cl.get("job_extra_directives") or []):
            if not d.strip().startswith("-"):
                chk.add(loc + ("job_extra_directives", i), d,
                        "a SLURM option such as '--constraint=a100' (without '#SBATCH')")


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
    if isinstance(data.get("cluster"), dict) and chk.valid(("cluster",)):
        _check_cluster(data["cluster"], dev, chk)
        if data["cluster"].get("kind") == "slurm" and not data.get("checkpoint_every"):
            chk.warnings.append("cluster.kind: slurm with checkpoint_every: 0: a batch cut off "
                                "by a job's walltime or a lost node starts again from its "
                                "first step; set checkpoint_every to resume it instead")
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
        values = model.cluster.model_dump()
        cluster = Cluster(**{**values, "walltime": values["walltime"] or None,
                             "job_extra_directives": tuple(values["job_extra_directives"])})
    device = None if model.device in (None, "auto") else model.device
    return SweepConfig(scene=model.scene.name, temperatures=tuple(temps), Ms=tuple(Ms),
                       replicas=model.replicas, params=params, device=device,
                       batch_size=model.batch_size, cluster=cluster,
                       checkpoint_every=model.checkpoint_every,
                       description=model.description, text=text, path=path,
                       warnings=tuple(chk.warnings))


def load_sweep(path, overrides: dict | None = None) -> SweepConfig:
    """Read and validate a sweep file; nothing runs and no device is touched.

    Args:
        path: a YAML sweep file (schema in the module docstring and ``sweeps/*.yaml``).
        overrides: ``key -> value`` replacing keys of the file before it is checked
            (`apply_overrides`; ``warpvdw run --set``).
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
    source = str(path)
    if overrides:
        text = apply_overrides(text, overrides, source)
        source += " with --set " + " ".join(f"{k}={v}" for k, v in overrides.items())
    return parse_sweep(text, source=source, path=str(p))


def apply_overrides(text: str, overrides: dict, source: str = "sweep") -> str:
    """The sweep file's text with ``overrides`` applied: ``key -> value`` for top-level keys
    (``steps``, ``temperatures``, ...), ``scene.<field>`` for the scene section and
    ``cluster.<key>`` for the cluster section (created when the file has none). The result
    (comments dropped) is what `parse_sweep` checks and what the sweep directory keeps.
    Raises ConfigError for a key that is not a sweep key, naming the allowed ones."""
    data, problems = _load_yaml(text, source)
    if problems or not isinstance(data, dict):
        return text                      # parse_sweep reports what is wrong with the file
    if isinstance(data.get("scene"), str):
        data["scene"] = {"name": data["scene"]}
    bad = []
    for key, value in overrides.items():
        top, _, rest = key.partition(".")
        if top not in SweepFile.model_fields or (rest and top not in ("scene", "cluster")) \
                or "." in rest:
            bad.append(f"--set {key}: not a sweep key; allowed: "
                       f"{', '.join(k for k in SweepFile.model_fields if k != 'scene')}, "
                       "scene.<field> (e.g. scene.mass) or cluster.<key> (e.g. cluster.jobs)")
        elif rest:
            section = data.get(top)
            if section is None:
                section = data[top] = {}
            if not isinstance(section, dict):
                bad.append(f"--set {key}: the file's {top} is not a mapping")
            else:
                section[rest] = value
        else:
            data[top] = value
    if bad:
        raise ConfigError(bad, source)
    head = f"# {source} with --set " + " ".join(f"{k}={v}" for k, v in overrides.items())
    return head + "\n" + yaml.safe_dump(data, sort_keys=False)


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
