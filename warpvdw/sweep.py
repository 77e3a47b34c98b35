"""Sweeps: tile a temperature x M x replica grid into batches, run them (locally or one Dask
task per batch), write one netCDF file per batch, resume, report, and open the result.

A sweep directory holds::

    DIR/sweep.yaml              copy of the sweep file that created the directory
    DIR/manifest.json           the sweep's identity (hash), grid and every batch with its points
    DIR/batches/<batch_id>.nc   one finished batch (written atomically; attribute complete = 1)
    DIR/failures/<batch_id>.json  why a batch failed (traceback); removed once it succeeds
    DIR/.lock                   held while ``warpvdw run`` works in the directory

Tiling. Points that share an effect set (M = 0: capillary term off; M > 0: on) and the
geometry (every point of a sweep shares it) go in the same batches; each batch is a block
temperatures x Ms x replicas (a hyper-rectangle of the grid) of at most ``batch_size``
replicas, and the blocks cover the grid exactly once. Replica k of a point always has seed
``seed + k``, so results do not depend on the tiling.

Batch id: hash of the batch's canonical parameters (scene, scene parameters including steps,
dt, integrator and precision, its temperatures, Ms and replica range, package version) =
the ``config_hash`` attribute that `warpvdw.runner.run_scene` writes. A batch counts as done
when its file exists, opens, has ``complete = 1`` and its ``batch_id``, ``config_hash`` and
``sweep_hash`` match: a rerun skips it. Files are renamed into place only once fully written,
so a run killed at any moment loses at most the batches in flight.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import math
import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from . import runner as _runner
from .config import ConfigError, SweepConfig, load_sweep, parse_sweep
from .coexistence import STATUS_VALUES
from .io import prepare_output_dir
from .resources import BYTES_PER_PARTICLE, memory_problems, time_step_problems
from .schema import ATTRS, config_hash

BATCHES_DIR = "batches"
FAILURES_DIR = "failures"
MANIFEST = "manifest.json"
SWEEP_COPY = "sweep.yaml"
LOCK = ".lock"
MANIFEST_FORMAT = "warpvdw-sweep/1"

#: Default replicas per batch on Warp's (single-threaded) CPU device.
CPU_BATCH_REPLICAS = 64
#: Particles per batch aimed at on a GPU (enough to fill an H100-class device).
GPU_TARGET_PARTICLES = 4_000_000

GRID_DIMS = ("temperature", "M", "replica")


class SweepError(ConfigError):
    """A sweep that cannot run here (directory of another sweep, locked, cluster problems)."""


# --------------------------------------------------------------------------- tiling

@dataclass(frozen=True)
class BatchSpec:
    """One batch: the block temperatures x Ms x replicas [replica_start, replica_stop).

    Attributes:
        batch_id: hash of `batch_config` (16 hex digits); the file is ``batches/<id>.nc``.
        effects: label of the effect set compiled for it (e.g. ``cohesion+capillary+...``).
        temperatures: (bT,) target temperatures [reduced].
        Ms: (bM,) gradient coefficients.
        replica_start, replica_stop: replica index range; seeds seed + replica.
    """

    batch_id: str
    effects: str
    temperatures: tuple[float, ...]
    Ms: tuple[float, ...]
    replica_start: int
    replica_stop: int

    @property
    def n_replicas(self) -> int:
        return self.replica_stop - self.replica_start

    @property
    def n_points(self) -> int:
        """Replicas simulated by the batch: bT x bM x (replica_stop - replica_start)."""
        return len(self.temperatures) * len(self.Ms) * self.n_replicas

    def to_json(self) -> dict:
        return {"id": self.batch_id, "effects": self.effects, "temperature": list(self.temperatures),
                "M": list(self.Ms), "replica": [self.replica_start, self.replica_stop],
                "n_points": self.n_points, "file": f"{BATCHES_DIR}/{self.batch_id}.nc"}

    @classmethod
    def from_json(cls, d: dict) -> "BatchSpec":
        return cls(batch_id=d["id"], effects=d["effects"], temperatures=tuple(d["temperature"]),
                   Ms=tuple(d["M"]), replica_start=int(d["replica"][0]),
                   replica_stop=int(d["replica"][1]))


def batch_config(cfg: SweepConfig, temperatures, Ms, replica_start: int, replica_stop: int) -> dict:
    """Canonical parameters of a batch (its id is `warpvdw.schema.config_hash` of this); also
    what `run_scene` records as the file's ``config`` attribute."""
    ident = cfg.identity()
    return {"format": 1, "scene": cfg.scene, "parameters": ident["parameters"],
            "temperatures": [float(t) for t in temperatures], "M": [float(m) for m in Ms],
            "replicas": [int(replica_start), int(replica_stop)],
            "warpvdw_version": ident["warpvdw_version"]}


def default_batch_size(params, device: str, free_memory: int | None = None) -> int:
    """Most replicas per batch when the sweep file gives no ``batch_size``.

    CPU: `CPU_BATCH_REPLICAS`. CUDA: about `GPU_TARGET_PARTICLES` particles per batch, capped
    so the batch uses at most half the free device memory (`BYTES_PER_PARTICLE` each).

    Args:
        params: `SceneParameters` (n_particles, precision).
        device: resolved Warp device name.
        free_memory: free device memory [bytes]; queried from Warp when None.
    """
    if not str(device).startswith("cuda"):
        return CPU_BATCH_REPLICAS
    n = max(1, int(params.n_particles))
    size = max(1, GPU_TARGET_PARTICLES // n)
    if free_memory is None:
        try:
            import warp as wp

            free_memory = int(wp.get_device(device).free_memory)
        except Exception:  # pragma: no cover - depends on the driver
            free_memory = 0
    if free_memory:
        per = BYTES_PER_PARTICLE.get(params.precision, 2048) * n
        size = min(size, max(1, int(0.5 * free_memory // per)))
    return size


def _block_shape(nT: int, nM: int, nR: int, size: int) -> tuple[int, int, int]:
    """Block (bT, bM, bR) with bT bM bR <= size, chunks balanced along each axis."""

    def balanced(n, b):
        b = max(1, min(n, b))
        return math.ceil(n / math.ceil(n / b))

    if nR >= size:
        return 1, 1, balanced(nR, size)
    per = size // nR  # (T, M) points per batch
    bM = balanced(nM, per)
    bT = balanced(nT, per // bM)
    return bT, bM, nR


def effect_groups(cfg: SweepConfig) -> list[tuple[str, tuple[float, ...]]]:
    """[(effects label, Ms)] in ascending M: the Ms sharing one compiled effect set."""
    from .scenes import needed_effects

    groups: dict[str, list[float]] = {}
    for M in cfg.Ms:
        groups.setdefault(needed_effects(cfg.scene, cfg.params, [M]).label(), []).append(M)
    return [(label, tuple(ms)) for label, ms in groups.items()]


def plan_batches(cfg: SweepConfig, batch_size: int) -> list[BatchSpec]:
    """Tile the grid into batches of at most ``batch_size`` replicas.

    Each effect group (`effect_groups`) is cut into blocks of bT temperatures x bM Ms x bR
    replicas (`_block_shape`); the blocks of all groups cover every (T, M, replica) point
    exactly once. Order: group, then temperature, M and replica blocks.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size: got {batch_size}; allowed: >= 1")
    temps = list(cfg.temperatures)
    specs = []
    for label, Ms in effect_groups(cfg):
        bT, bM, bR = _block_shape(len(temps), len(Ms), cfg.replicas, batch_size)
        for i in range(0, len(temps), bT):
            for j in range(0, len(Ms), bM):
                for r0 in range(0, cfg.replicas, bR):
                    r1 = min(cfg.replicas, r0 + bR)
                    T_blk, M_blk = tuple(temps[i:i + bT]), tuple(Ms[j:j + bM])
                    bid = config_hash(batch_config(cfg, T_blk, M_blk, r0, r1))
                    specs.append(BatchSpec(bid, label, T_blk, M_blk, r0, r1))
    return specs


def batch_parameters(cfg: SweepConfig, spec: BatchSpec):
    """`SceneParameters` of a batch: the sweep's, with seed shifted to the batch's first
    replica (so replica k keeps seed ``seed + k``) and temperature / M set to the block's first."""
    return cfg.params.replace(seed=cfg.params.seed + spec.replica_start,
                              temperature=spec.temperatures[0], M=spec.Ms[0])


# --------------------------------------------------------------------------- one batch

def batch_path(out_dir, batch_id: str) -> Path:
    return Path(out_dir) / BATCHES_DIR / f"{batch_id}.nc"


def failure_path(out_dir, batch_id: str) -> Path:
    return Path(out_dir) / FAILURES_DIR / f"{batch_id}.json"


def is_complete(path, batch_id: str, sweep_hash: str | None = None) -> bool:
    """Whether ``path`` is a finished batch file: it opens, ``complete == 1`` and its
    ``batch_id`` and ``config_hash`` (and ``sweep_hash`` when given) match."""
    path = Path(path)
    if not path.is_file():
        return False
    try:
        import netCDF4

        with netCDF4.Dataset(path, "r") as nc:
            attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
    except Exception:
        return False
    try:
        ok = int(attrs.get("complete", 0)) == 1
    except (TypeError, ValueError):
        return False
    ok = ok and attrs.get("batch_id") == batch_id and attrs.get("config_hash") == batch_id
    if sweep_hash is not None:
        ok = ok and attrs.get("sweep_hash") == sweep_hash
    return bool(ok)


def run_batch(cfg: SweepConfig, spec: BatchSpec, out_dir, device: str | None = None,
              progress: bool = False) -> dict:
    """Simulate one batch and write ``DIR/batches/<id>.nc`` atomically.

    The file is `run_scene`'s dataset over (temperature, M, replica[, density_bin | time])
    with the replica coordinate set to the batch's absolute replica indices and provenance
    attributes added: ``batch_id``, ``sweep_hash``, ``sweep_file_text``, ``sweep_file_sha256``,
    ``replica_start``, ``replica_stop`` and ``complete = 1``.

    Returns:
        small summary: ``{"batch_id", "state": "finished", "seconds", "n_points",
        "counts": {status: n}, "device", "host"}``. Exceptions propagate (see `_batch_task`).
    """
    from .io import write_dataset_atomic

    t0 = time.monotonic()
    params = batch_parameters(cfg, spec)
    config = batch_config(cfg, spec.temperatures, spec.Ms, spec.replica_start, spec.replica_stop)
    checkpoint = (Path(out_dir) / "checkpoints" / spec.batch_id) if cfg.checkpoint_every else None
    resumed = checkpoint is not None and _runner.RunCheckpoint(checkpoint).exists()
    ds = _runner.run_scene(cfg.scene, params, temperatures=list(spec.temperatures),
                           gradient_coefficients=list(spec.Ms), n_replicas=spec.n_replicas,
                           device=device, progress=progress, config=config,
                           checkpoint=checkpoint, checkpoint_every=cfg.checkpoint_every)
    shape = (len(spec.temperatures), len(spec.Ms), spec.n_replicas)
    got = tuple(ds.sizes.get(d, 0) for d in GRID_DIMS)
    if got != shape:
        raise RuntimeError(f"batch {spec.batch_id}: run_scene returned a {got} block, expected {shape}")
    ds = ds.assign_coords(temperature=np.asarray(spec.temperatures, float),
                          M=np.asarray(spec.Ms, float),
                          replica=np.arange(spec.replica_start, spec.replica_stop))
    for name in GRID_DIMS:
        ds[name].attrs.update(ATTRS[name])
    if ds.attrs.get("config_hash") != spec.batch_id:
        raise RuntimeError(f"batch {spec.batch_id}: the dataset's config_hash "
                           f"{ds.attrs.get('config_hash')!r} does not match its batch id")
    ds.attrs.update(batch_id=spec.batch_id, sweep_hash=cfg.sweep_hash,
                    sweep_file=Path(cfg.path).name if cfg.path else "",
                    sweep_file_text=cfg.text, sweep_file_sha256=cfg.text_sha256,
                    replica_start=np.int64(spec.replica_start),
                    replica_stop=np.int64(spec.replica_stop), complete=np.int32(1))
    if cfg.dt_rule:  # the batch ran at the sweep's resolved step: say so, not "fixed"
        ds.attrs.update(dt_rule=cfg.dt_rule, dt_limiting_effect=cfg.dt_limiting_effect)
    write_dataset_atomic(ds, batch_path(out_dir, spec.batch_id))
    with contextlib.suppress(FileNotFoundError):
        failure_path(out_dir, spec.batch_id).unlink()
    counts = _verdict_counts(ds)
    return {"batch_id": spec.batch_id, "state": "finished", "seconds": time.monotonic() - t0,
            "n_points": spec.n_points, "counts": counts, "resumed": resumed, "device": ds.attrs.get("device", ""),
            "host": socket.gethostname()}


def _write_json_atomic(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=False, default=str)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def record_failure(out_dir, spec: BatchSpec, error: str, tb: str, device=None) -> dict:
    """Write ``DIR/failures/<id>.json`` (reason, traceback, the batch's points) and return the
    small summary ``{"batch_id", "state": "failed", "reason"}``."""
    info = {"batch_id": spec.batch_id, "reason": error, "traceback": tb,
            "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "host": socket.gethostname(), "device": device, "batch": spec.to_json()}
    _write_json_atomic(failure_path(out_dir, spec.batch_id), info)
    return {"batch_id": spec.batch_id, "state": "failed", "reason": error}


def _worker_device(device: str | None, spread_gpus: bool) -> str | None:
    """On a local cluster we started for CUDA, worker k uses GPU k mod (number of GPUs)."""
    if not spread_gpus:
        return device
    try:
        import warp as wp
        from distributed import get_worker

        name = str(get_worker().name)
        n = wp.get_cuda_device_count()
        if n > 0:
            return f"cuda:{(int(name) if name.isdigit() else 0) % n}"
    except Exception:
        pass
    return device


def _batch_task(cfg: SweepConfig, spec: BatchSpec, out_dir: str, device: str | None = None,
                spread_gpus: bool = False, progress: bool = False) -> dict:
    """Run one batch; an exception is recorded in ``DIR/failures/<id>.json`` and returned as
    ``{"state": "failed", ...}`` instead of raised (KeyboardInterrupt still propagates).
    This is the Dask task: it writes its own file (workers share the filesystem)."""
    device = _worker_device(device, spread_gpus)
    try:
        return run_batch(cfg, spec, out_dir, device=device, progress=progress)
    except Exception as exc:
        return record_failure(out_dir, spec, f"{type(exc).__name__}: {exc}", traceback.format_exc(),
                              device)


def _probe_device(device: str | None) -> dict:
    """Resolve a device where this runs (a Dask worker): name, free memory [bytes], host."""
    from .device import resolve_device

    dev = resolve_device(device)
    free = 0
    if dev.startswith("cuda"):
        try:
            import warp as wp

            free = int(wp.get_device(dev).free_memory)
        except Exception:  # pragma: no cover
            free = 0
    return {"device": dev, "free_memory": free, "host": socket.gethostname()}


# --------------------------------------------------------------------------- directory

def _read_manifest(out: Path) -> dict | None:
    p = out / MANIFEST
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SweepError([f"{p}: unreadable manifest ({exc}); allowed: the manifest.json that "
                          "`warpvdw run` wrote"], str(out)) from None


def _identity_diff(old: dict, new: dict) -> list[str]:
    keys = []
    for k in sorted(set(old) | set(new)):
        if k == "parameters":
            po, pn = old.get(k, {}), new.get(k, {})
            keys += [f"scene.{p}: {po.get(p)!r} -> {pn.get(p)!r}"
                     for p in sorted(set(po) | set(pn)) if po.get(p) != pn.get(p)]
        elif old.get(k) != new.get(k):
            o, n = json.dumps(old.get(k)), json.dumps(new.get(k))
            keys.append(f"{k}: {o[:60]} -> {n[:60]}")
    return keys


def _check_directory(out: Path, cfg: SweepConfig) -> dict | None:
    """The directory's manifest when it holds this sweep, None when it holds none; raises
    `SweepError` (nothing touched) when it holds another sweep's batches."""
    manifest = _read_manifest(out)
    if manifest is not None:
        if manifest.get("sweep_hash") != cfg.sweep_hash:
            diff = _identity_diff(manifest.get("identity", {}), cfg.identity())
            raise SweepError(
                [f"{out} holds sweep {manifest.get('sweep_hash')} "
                 f"({manifest.get('sweep_file', '?')}); this file is sweep {cfg.sweep_hash}. "
                 "They differ in: " + ("; ".join(diff) or "(unknown)") +
                 ". Nothing was overwritten; use another --out directory (or delete this one)"],
                str(cfg.path or "sweep"))
        return manifest
    # no manifest: refuse batch files of another sweep all the same
    bdir = out / BATCHES_DIR
    if bdir.is_dir():
        import netCDF4

        for p in sorted(bdir.glob("*.nc")):
            try:
                with netCDF4.Dataset(p, "r") as nc:
                    other = nc.getncattr("sweep_hash") if "sweep_hash" in nc.ncattrs() else None
            except Exception:
                continue
            if other is not None and other != cfg.sweep_hash:
                raise SweepError([f"{out} holds batches of sweep {other} (e.g. {p.name}); this file "
                                  f"is sweep {cfg.sweep_hash}. Nothing was overwritten; use another "
                                  "--out directory"], str(cfg.path or "sweep"))
    return None


@contextlib.contextmanager
def _locked(out: Path):
    """Exclusive advisory lock on DIR/.lock for the duration of a run."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    f = open(out / LOCK, "a+")
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError([f"{out}: another `warpvdw run` is working in this directory "
                              f"(lock {out / LOCK} is held); wait for it or use another --out"],
                             str(out)) from None
        f.seek(0)
        f.truncate()
        f.write(f"{socket.gethostname()} {os.getpid()} "
                f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')}\n")
        f.flush()
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        f.close()


def _new_manifest(cfg: SweepConfig, specs: list[BatchSpec], batch_size: int, device: str) -> dict:
    from . import __version__

    return {
        "format": MANIFEST_FORMAT,
        "sweep_hash": cfg.sweep_hash,
        "sweep_file": Path(cfg.path).name if cfg.path else "",
        "sweep_file_sha256": cfg.text_sha256,
        "description": cfg.description,
        "scene": cfg.scene,
        "warpvdw_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "planned_on": device,
        "batch_size": batch_size,
        "grid": {"temperature": list(cfg.temperatures), "M": list(cfg.Ms),
                 "replicas": cfg.replicas, "seed": cfg.params.seed},
        "identity": cfg.identity(),
        "batches": [s.to_json() for s in specs],
    }


def _finished_batch_ids(out: Path) -> dict[str, int]:
    """batch id -> points of every complete batch file in ``out`` (attributes only)."""
    import netCDF4

    found = {}
    for p in sorted((out / BATCHES_DIR).glob("*.nc")) if (out / BATCHES_DIR).is_dir() else []:
        try:
            with netCDF4.Dataset(p, "r") as nc:
                if int(nc.getncattr("complete")) != 1:
                    continue
                n = int(nc.getncattr("replica_stop")) - int(nc.getncattr("replica_start"))
                found[p.stem] = n * nc.dimensions["temperature"].size * nc.dimensions["M"].size
        except Exception:
            continue
    return found


def _recover_tiling(out: Path, cfg: SweepConfig, default: int) -> int | None:
    """The batch size whose tiling holds every finished batch file of ``out`` (a directory
    whose manifest was lost), or None when there are none or no candidate size fits."""
    found = _finished_batch_ids(out)
    if not found:
        return None
    candidates = [c for c in (cfg.batch_size, default, *sorted(set(found.values()), reverse=True))
                  if c]
    for size in dict.fromkeys(candidates):
        if set(found) <= {sp.batch_id for sp in plan_batches(cfg, size)}:
            return size
    return None


def _rebuilt_manifest(out: Path) -> dict | None:
    """A manifest rebuilt, in memory, from ``sweep.yaml`` and the finished batch files of a
    directory that lost its manifest.json; None when that is not possible."""
    saved = out / SWEEP_COPY
    if not saved.exists():
        return None
    cfg = resolve_time_step(parse_sweep(saved.read_text(), source=str(saved)))
    size = _recover_tiling(out, cfg, cfg.batch_size or CPU_BATCH_REPLICAS)
    if size is None:
        return None
    return _new_manifest(cfg, plan_batches(cfg, size), size, "unknown (rebuilt)")


def lock_holder(out: Path) -> str | None:
    """'host H, pid P, since T' when a `warpvdw run` holds ``out``'s lock now, else None."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    path = out / LOCK
    if not path.exists():
        return None
    with open(path, "r") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            words = f.read().split()
            host, pid, since = (words + ["?", "?", "?"])[:3]
            return f"host {host}, pid {pid}, since {since}"
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return None


def _manifest_specs(manifest: dict) -> list[BatchSpec]:
    return [BatchSpec.from_json(b) for b in manifest["batches"]]


@dataclass
class BatchState:
    """Where one batch stands: ``state`` is "finished", "failed" or "pending"."""

    spec: BatchSpec
    state: str
    reason: str = ""


def _scan(out: Path, manifest: dict) -> list[BatchState]:
    states = []
    sweep_hash = manifest["sweep_hash"]
    for spec in _manifest_specs(manifest):
        path = batch_path(out, spec.batch_id)
        if is_complete(path, spec.batch_id, sweep_hash):
            states.append(BatchState(spec, "finished"))
            continue
        fp = failure_path(out, spec.batch_id)
        if fp.exists():
            try:
                reason = json.loads(fp.read_text()).get("reason", "")
            except (OSError, json.JSONDecodeError):
                reason = "(unreadable failure record)"
            states.append(BatchState(spec, "failed", reason))
            continue
        notes = []
        if path.exists():
            notes.append("a file under its name is not a complete batch (will be redone)")
        if list(path.parent.glob(f".{path.name}.*.tmp")):
            notes.append("temporary file of an interrupted or running write")
        states.append(BatchState(spec, "pending", "; ".join(notes)))
    return states


def _verdict_counts(ds: xr.Dataset) -> dict:
    """{status: replicas} over every value of `STATUS_VALUES`, plus ``vapour_resolved``."""
    status = np.asarray(ds.status.values).astype(str).ravel()
    counts = {s: int((status == s).sum()) for s in STATUS_VALUES if s != "pending"}
    counts["vapour_resolved"] = int(np.asarray(ds.vapour_resolved.values).sum()) \
        if "vapour_resolved" in ds else 0
    return counts


def format_verdict_counts(counts: dict) -> str:
    """'3 ok (liquid a result), 2 no_plateau, ...; vapour resolved in 1', zero counts left out."""
    parts = [f"{counts.get('ok', 0)} ok (liquid a result)"]
    parts += [f"{n} {k}" for k, n in counts.items() if k not in ("ok", "vapour_resolved") and n]
    return ", ".join(parts) + f"; vapour resolved in {counts.get('vapour_resolved', 0)}"


def _replica_outcomes(out: Path, states: list[BatchState]) -> tuple[dict, list[dict]]:
    """Replica verdict counts over finished batches and the unstable replicas."""
    counts = {}
    unstable = []
    for st in states:
        if st.state != "finished":
            continue
        try:
            with xr.open_dataset(batch_path(out, st.spec.batch_id)) as ds:
                status = np.asarray(ds.status.values).astype(str)
                for k, n in _verdict_counts(ds).items():
                    counts[k] = counts.get(k, 0) + n
                if (status == "unstable").any():
                    step = ds.failure_step.values
                    reason = np.asarray(ds.failure_reason.values).astype(str)
                    for i, j, k in zip(*np.nonzero(status == "unstable")):
                        unstable.append({"temperature": float(ds.temperature[i]),
                                         "M": float(ds.M[j]), "replica": int(ds.replica[k]),
                                         "failure_step": int(step[i, j, k]),
                                         "failure_reason": str(reason[i, j, k]),
                                         "batch_id": st.spec.batch_id})
        except Exception as exc:  # pragma: no cover - the file was checked complete
            unstable.append({"batch_id": st.spec.batch_id, "failure_reason": f"unreadable: {exc}"})
    return counts, unstable


# --------------------------------------------------------------------------- summary

@dataclass
class Summary:
    """Outcome of `run_sweep`.

    Attributes:
        out_dir: the sweep directory.
        description: the sweep's one-line description.
        n_batches: batches of the sweep.
        ran: ids of batches that finished in this run.
        resumed: those of them that continued from a checkpoint of an earlier run.
        skipped: ids of batches already finished before this run.
        failed: id -> reason of batches that failed (in this run or before, not yet redone).
        pending: ids of batches neither finished nor failed.
        replica_counts: status -> number of replicas over finished batches.
        unstable: unstable replicas, dicts with temperature, M, replica, failure_step,
            failure_reason, batch_id.
        elapsed_s: wall-clock seconds of the run.
        notes: anything else the user should know.
    """

    out_dir: Path
    description: str
    n_batches: int
    ran: list[str] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    pending: list[str] = field(default_factory=list)
    replica_counts: dict[str, int] = field(default_factory=dict)
    unstable: list[dict] = field(default_factory=list)
    elapsed_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when every batch finished and no replica went unstable."""
        return not self.failed and not self.pending and not self.unstable

    def report(self, max_lines: int = 20) -> str:
        """Human-readable summary (the text `warpvdw run` prints)."""
        L = [f"sweep {self.out_dir}: {self.description}",
             f"  batches: {len(self.ran)} run now, {len(self.skipped)} already done, "
             f"{len(self.failed)} failed, {len(self.pending)} pending, of {self.n_batches} "
             f"({self.elapsed_s:.1f} s)"]
        if self.resumed:
            L.append(f"  resumed from checkpoints of an earlier run: {len(self.resumed)} of the "
                     f"{len(self.ran)} batches run now")
        c = self.replica_counts
        L.append(f"  replicas in finished batches: {format_verdict_counts(c)}")
        if self.ran and not c.get("ok", 0):
            L.append("  no replica gave a liquid density that is a result: see status_reason "
                     "in the batch files, or `warpvdw analyze`")
        if self.unstable:
            L.append(f"  unstable replicas ({len(self.unstable)}):")
            for u in self.unstable[:max_lines]:
                if "temperature" in u:
                    L.append(f"    T={u['temperature']:g} M={u['M']:g} replica={u['replica']} "
                             f"step {u['failure_step']}: {u['failure_reason']} "
                             f"(batch {u['batch_id']})")
                else:
                    L.append(f"    batch {u['batch_id']}: {u['failure_reason']}")
            if len(self.unstable) > max_lines:
                L.append(f"    ... and {len(self.unstable) - max_lines} more")
        if self.failed:
            L.append(f"  failed batches ({len(self.failed)}; details in "
                     f"{Path(self.out_dir) / FAILURES_DIR}/<id>.json; rerun to retry them):")
            for bid, reason in list(self.failed.items())[:max_lines]:
                L.append(f"    {bid}: {reason.splitlines()[0] if reason else '?'}")
            if len(self.failed) > max_lines:
                L.append(f"    ... and {len(self.failed) - max_lines} more")
        if self.pending:
            L.append(f"  pending batches: {', '.join(self.pending[:max_lines])}"
                     + (" ..." if len(self.pending) > max_lines else ""))
        L += [f"  note: {n}" for n in self.notes]
        L.append("  result: " + ("ok" if self.ok else "NOT ok") +
                 f"; open with warpvdw.open_sweep({str(self.out_dir)!r})")
        if self.ran or self.skipped:
            L.append(f"  next: warpvdw analyze {self.out_dir} --out {Path(self.out_dir) / 'report'}")
        return "\n".join(L)


# --------------------------------------------------------------------------- executors

def _run_local(cfg, specs, out, device, progress) -> list[dict]:
    from tqdm.auto import tqdm

    results = []
    bar = tqdm(total=len(specs), desc="batches", unit="batch", disable=not progress)
    try:
        for spec in specs:
            bar.set_postfix_str(f"{spec.n_points} replicas, {spec.effects.count('+') + 1} effects")
            res = _batch_task(cfg, spec, str(out), device=device, progress=progress)
            results.append(res)
            if res["state"] == "failed":
                bar.write(f"batch {spec.batch_id} failed: {res['reason']}")
            bar.update(1)
    finally:
        bar.close()
    return results


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int | None, cluster_cfg, resources: dict | None):
    """A distributed Client on an existing scheduler or on a LocalCluster we start (and stop)."""
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="30s")
            except Exception as exc:
                raise SweepError([f"scheduler: cannot connect to {scheduler!r} ({exc}); allowed: the "
                                  "address of a running dask scheduler, e.g. tcp://host:8786"]) from None
        else:
            threads = cluster_cfg.threads_per_worker if cluster_cfg else 1
            cluster = LocalCluster(n_workers=workers, threads_per_worker=threads, processes=True,
                                   dashboard_address=None, resources=resources)
            client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _workers_with(client, resource: str) -> int:
    try:
        info = client.scheduler_info(n_workers=-1)
    except TypeError:  # older distributed
        info = client.scheduler_info()
    return sum(1 for w in info.get("workers", {}).values() if w.get("resources", {}).get(resource, 0) >= 1)


def _run_dask(client, cfg, specs, out, device, progress, resources, spread_gpus) -> list[dict]:
    import uuid

    from distributed import as_completed
    from tqdm.auto import tqdm

    token = uuid.uuid4().hex[:8]
    futures = {}
    for spec in specs:
        fut = client.submit(_batch_task, cfg, spec, str(out), device, spread_gpus, False,
                            key=f"warpvdw-batch-{spec.batch_id}-{token}", pure=False,
                            resources=resources, retries=0)
        futures[fut.key] = (fut, spec)
    results = []
    bar = tqdm(total=len(specs), desc="batches (dask)", unit="batch", disable=not progress)
    try:
        for fut in as_completed([f for f, _ in futures.values()]):
            spec = futures[fut.key][1]
            if fut.status == "finished":
                res = fut.result()
            else:  # the task itself died (worker lost, cancelled, ...)
                exc = fut.exception()
                tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
                res = record_failure(out, spec, f"{type(exc).__name__}: {exc}", tb, device)
            if res["state"] == "failed":
                bar.write(f"batch {spec.batch_id} failed: {res['reason']}")
            results.append(res)
            bar.update(1)
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        bar.close()
    return results


# --------------------------------------------------------------------------- run / status

def run_problems(cfg: SweepConfig, device: str | None = None) -> list[str]:
    """Why the sweep cannot run on ``device`` (default: its own), checked before anything is
    created: a step at the stability edge, batches or series beyond the machine's memory."""
    on_cpu = (device or cfg.device or "cpu") == "cpu"
    replicas = cfg.batch_size or (CPU_BATCH_REPLICAS if on_cpu else 1)
    problems = memory_problems(cfg.params, min(replicas, cfg.n_points))
    if problems:   # the step check builds probe replicas: not of a size that does not fit
        return problems
    return time_step_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms)


def resolve_time_step(cfg: SweepConfig) -> SweepConfig:
    """Replace ``dt: auto`` by the step `warpvdw.timestep.time_step_for_scene` chooses for the
    whole grid (from the configuration alone, on the CPU, so it is the same on every rerun and
    a replica's step never depends on its batch); a fixed dt is returned unchanged."""
    if cfg.params.dt != "auto":
        return cfg
    from .timestep import time_step_for_scene

    ts = time_step_for_scene(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms)
    return dataclasses.replace(cfg, params=cfg.params.replace(dt=float(ts.dt)),
                               dt_rule="auto, resolved once for the sweep grid: " + ts.describe(),
                               dt_limiting_effect=ts.limiting)


def run_sweep(sweep_path, out_dir, device: str | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True) -> Summary:
    """Run (or resume) a sweep into ``out_dir``.

    Validates the file, refuses a directory holding another sweep, fixes the tiling on the
    first run (recorded in ``manifest.json``; later runs reuse it whatever the device), skips
    finished batches, runs the others and writes each file atomically. A batch that raises is
    recorded in ``failures/<id>.json`` and the rest carry on.

    Args:
        sweep_path: YAML sweep file (`warpvdw.config.load_sweep`).
        out_dir: sweep directory (created).
        device: overrides the file's ``device`` (cpu, cuda, cuda:N; None: file, else auto).
        scheduler: address of a running Dask scheduler: one task per batch there
            (overrides ``cluster.scheduler``).
        workers: start a local Dask cluster of this many worker processes (overrides
            ``cluster.n_workers``). Neither, and no ``cluster:`` section: run here, in turn.
        progress: tqdm bars for batches (and, run locally, steps).
    Returns:
        `Summary`; ``summary.ok`` is False when a batch failed or a replica went unstable.
    Raises:
        ConfigError: invalid sweep file; `SweepError` for a directory of another sweep, a
            locked directory, an unreachable scheduler or a device that is not there.
    """
    t0 = time.monotonic()
    cfg = load_sweep(sweep_path)
    problems = run_problems(cfg, device)
    if problems:
        raise ConfigError(problems, str(sweep_path))
    cfg = resolve_time_step(cfg)
    out = Path(out_dir)
    if scheduler is not None and workers is not None:
        raise SweepError(["--scheduler and --workers: give one (an existing cluster or a local one)"])
    if workers is not None and workers < 1:
        raise SweepError([f"--workers: got {workers}; allowed: >= 1"])
    cl = cfg.cluster
    if scheduler is None and workers is None and cl is not None:
        scheduler, workers = cl.scheduler, cl.n_workers
    use_dask = scheduler is not None or workers is not None
    requested = device if device is not None else cfg.device
    gpu_resource = cl.gpu_resource if cl is not None else "GPU"

    if out.exists():
        _check_directory(out, cfg)  # refuse before creating anything
    # the device a local run (or a local cluster) will use: checked before anything is created
    local_probe = None if (use_dask and scheduler is not None) else _probe_or_error(requested)
    created = not out.exists()
    prepare_output_dir(out)
    with _removed_if_unused(out, created), _locked(out):
        manifest = _check_directory(out, cfg)
        notes = []
        with contextlib.ExitStack() as stack:
            client = None
            if use_dask and scheduler is None:
                probe = local_probe
                resources = {gpu_resource: 1} if probe["device"].startswith("cuda") else None
                client = stack.enter_context(_dask_client(None, workers, cl, resources))
                spread = probe["device"].startswith("cuda") and requested in (None, "cuda")
            elif use_dask:
                client = stack.enter_context(_dask_client(scheduler, None, cl, None))
                try:
                    probe = client.submit(_probe_device, requested, pure=False).result()
                except ValueError as exc:
                    raise SweepError([f"device (on the cluster's workers): {exc}"]) from None
                spread = False
            else:
                probe = local_probe
                spread = False
            is_cuda = probe["device"].startswith("cuda")

            if manifest is None:
                size = cfg.batch_size or default_batch_size(cfg.params, probe["device"],
                                                            probe.get("free_memory") or None)
                recovered = _recover_tiling(out, cfg, size)   # a manifest lost, batches kept
                if recovered is not None and recovered != size:
                    notes.append(f"{MANIFEST} was missing: rebuilt from {SWEEP_COPY} and the "
                                 f"finished batch files (their tiling: {recovered} replicas a "
                                 "batch)")
                size = recovered or size
                specs = plan_batches(cfg, size)
                manifest = _new_manifest(cfg, specs, size, probe["device"])
                out.mkdir(parents=True, exist_ok=True)
                _write_json_atomic(out / MANIFEST, manifest)
                if not (out / SWEEP_COPY).exists():
                    tmp = out / f".{SWEEP_COPY}.tmp"
                    tmp.write_text(cfg.text)
                    os.replace(tmp, out / SWEEP_COPY)
            else:
                specs = _manifest_specs(manifest)
                expect = {config_hash(batch_config(cfg, s.temperatures, s.Ms, s.replica_start,
                                                   s.replica_stop)) for s in specs}
                if expect != {s.batch_id for s in specs}:
                    raise SweepError([f"{out / MANIFEST}: batch ids do not match their points "
                                      "(edited by hand, or another warpvdw version); use another "
                                      "--out directory"])
                if cfg.batch_size and cfg.batch_size != manifest.get("batch_size"):
                    notes.append(f"batch_size {cfg.batch_size} ignored: this directory keeps the "
                                 f"tiling of its first run (batch_size {manifest.get('batch_size')})")
            description = cfg.describe(batch_size=manifest.get("batch_size"))

            states = _scan(out, manifest)
            todo = [st.spec for st in states if st.state != "finished"]
            skipped = [st.spec.batch_id for st in states if st.state == "finished"]
            for spec in todo:  # leftovers of writes that were killed
                for tmp in (out / BATCHES_DIR).glob(f".{spec.batch_id}.nc.*.tmp"):
                    with contextlib.suppress(OSError):
                        tmp.unlink()
            if todo:
                if client is not None:
                    resources = {gpu_resource: 1} if is_cuda else None
                    if resources and scheduler is not None and _workers_with(client, gpu_resource) == 0:
                        raise SweepError([f"cluster: no worker offers the resource {gpu_resource!r}; "
                                          f"start workers with `dask worker ADDRESS --resources "
                                          f"{gpu_resource}=1` (one per GPU), or set "
                                          "cluster.gpu_resource"])
                    results = _run_dask(client, cfg, todo, out, requested, progress, resources, spread)
                else:
                    results = _run_local(cfg, todo, out, probe["device"], progress)
            else:
                results = []

        final = _scan(out, manifest)
        counts, unstable = _replica_outcomes(out, final)
        ran = [r["batch_id"] for r in results if r["state"] == "finished"]
        resumed = [r["batch_id"] for r in results if r["state"] == "finished" and r.get("resumed")]
        return Summary(out_dir=out, description=description, n_batches=len(final), ran=ran,
                       skipped=skipped, resumed=resumed,
                       failed={st.spec.batch_id: st.reason for st in final if st.state == "failed"},
                       pending=[st.spec.batch_id for st in final if st.state == "pending"],
                       replica_counts=counts, unstable=unstable,
                       elapsed_s=time.monotonic() - t0, notes=notes)


@contextlib.contextmanager
def _removed_if_unused(out: Path, created: bool):
    """A directory this run created is removed again when the run fails before writing
    anything in it but its lock (no empty directory with a .lock left behind)."""
    try:
        yield
    except BaseException:
        if created and out.is_dir() and {p.name for p in out.iterdir()} <= {LOCK}:
            with contextlib.suppress(OSError):
                (out / LOCK).unlink(missing_ok=True)
                out.rmdir()
        raise


def _probe_or_error(device):
    try:
        return _probe_device(device)
    except ValueError as exc:
        raise SweepError([str(exc)]) from None


def sweep_status(out_dir) -> tuple[str, bool]:
    """Finished, failed and pending batches of a sweep directory.

    Returns:
        (text, complete): a report, and whether every batch is finished.
    """
    out = Path(out_dir)
    manifest = _read_manifest(out) if out.exists() else None
    rebuilt = False
    if manifest is None and out.exists():
        manifest, rebuilt = _rebuilt_manifest(out), True
    if manifest is None:
        if out.exists() and (out / SWEEP_COPY).exists():
            return (f"{out}: {MANIFEST} is missing and no batch has finished: rerun `warpvdw run "
                    f"{SWEEP_COPY} --out {out}` to plan it again"), False
        return f"{out}: no sweep here (no {MANIFEST}); start one with `warpvdw run SWEEP.yaml --out {out}`", False
    holder = lock_holder(out)
    states = _scan(out, manifest)
    by = {k: [s for s in states if s.state == k] for k in ("finished", "failed", "pending")}
    grid = manifest["grid"]
    n_points = len(grid["temperature"]) * len(grid["M"]) * grid["replicas"]
    done_points = sum(s.spec.n_points for s in by["finished"])
    counts, unstable = _replica_outcomes(out, states)
    L = [f"sweep {out} ({manifest.get('sweep_file', '')}, {manifest.get('scene')}, "
         f"sweep hash {manifest['sweep_hash']})",
         f"  grid: {len(grid['temperature'])} temperatures x {len(grid['M'])} M x "
         f"{grid['replicas']} replicas = {n_points} points in {len(states)} batch{'es' if len(states) != 1 else ''}",
         f"  batches: {len(by['finished'])} finished, {len(by['failed'])} failed, "
         f"{len(by['pending'])} pending; points done: {done_points}/{n_points}",
         f"  replicas: {format_verdict_counts(counts)}"]

    def block(s: BatchSpec) -> str:
        T, M = s.temperatures, s.Ms
        return (f"T {T[0]:g}..{T[-1]:g} ({len(T)}) x M {M[0]:g}..{M[-1]:g} ({len(M)}) x replicas "
                f"{s.replica_start}..{s.replica_stop - 1}")

    for s in by["failed"]:
        L.append(f"  failed  {s.spec.batch_id}  {block(s.spec)}: {s.reason.splitlines()[0] if s.reason else ''}")
    for s in by["pending"][:50]:
        L.append(f"  pending {s.spec.batch_id}  {block(s.spec)}" + (f"  ({s.reason})" if s.reason else ""))
    if len(by["pending"]) > 50:
        L.append(f"  ... and {len(by['pending']) - 50} more pending")
    for u in unstable[:20]:
        if "temperature" in u:
            L.append(f"  unstable T={u['temperature']:g} M={u['M']:g} replica={u['replica']}: "
                     f"{u['failure_reason']} at step {u['failure_step']} (batch {u['batch_id']})")
    complete = len(by["finished"]) == len(states)
    if rebuilt:
        L.insert(1, f"  {MANIFEST} is missing: this view is rebuilt from {SWEEP_COPY} and the "
                    "finished batch files (the next `warpvdw run` writes it again)")
    if holder is not None:
        L.append(f"  running: a `warpvdw run` holds this directory ({holder}); ask again later")
    else:
        L.append("  complete" if complete else
                 "  incomplete: rerun `warpvdw run` with the same file to finish")
    return "\n".join(L), complete


# --------------------------------------------------------------------------- open

_PER_BATCH_ATTRS = ("batch_id", "config", "config_hash", "start_time", "end_time", "replica_start",
                    "replica_stop", "complete")


def _fill_value(dtype):
    if dtype.kind == "f":
        return np.nan
    if dtype.kind in "iu":
        return -1
    if dtype.kind == "b":
        return False
    if dtype.kind == "c":
        return complex(np.nan, np.nan)
    return ""


def _strings_as_objects(ds: xr.Dataset) -> xr.Dataset:
    """Lazily cast fixed-width string variables (as netCDF strings decode) to object, the
    dtype `run_scene` produces, so stand-ins with longer strings concatenate untruncated."""
    for name, var in ds.data_vars.items():
        if var.dtype.kind in "US":
            ds[name] = var.astype(object)
    return ds


def _pending_block(template: xr.Dataset, spec: BatchSpec, seed0: int, reason: str) -> xr.Dataset:
    """A lazily filled stand-in for a batch without a file: floats NaN, status "pending",
    failure_reason ``reason``, seeds as they will be, same variables and attributes."""
    import dask.array as da

    coords = {"temperature": np.asarray(spec.temperatures, float), "M": np.asarray(spec.Ms, float),
              "replica": np.arange(spec.replica_start, spec.replica_stop)}
    data = {}
    for name, var in template.data_vars.items():
        if not set(GRID_DIMS) <= set(var.dims):
            data[name] = var
            continue
        shape = tuple(len(coords[d]) if d in coords else template.sizes[d] for d in var.dims)
        if name in ("status", "vapour_status"):
            arr = da.full(shape, "pending", dtype=object, chunks=shape)
        elif name == "failure_reason":
            arr = da.full(shape, reason, dtype=object, chunks=shape)
        elif name == "vapour_resolved":
            arr = da.zeros(shape, dtype=var.dtype, chunks=shape)
        elif name == "seed":
            rep = coords["replica"].reshape([-1 if d == "replica" else 1 for d in var.dims])
            arr = da.from_array(np.broadcast_to(seed0 + rep, shape).astype(var.dtype), chunks=shape)
        else:
            arr = da.full(shape, _fill_value(var.dtype), dtype=var.dtype, chunks=shape)
        data[name] = xr.Variable(var.dims, arr, attrs=var.attrs)
    extra = {k: v for k, v in template.coords.items() if k not in GRID_DIMS}
    ds = xr.Dataset(data, coords={**extra, **coords})
    for name in GRID_DIMS:
        ds[name].attrs.update(template[name].attrs)
    return ds


def _bare_template(manifest: dict) -> xr.Dataset:
    """Template when no batch has finished: the per-replica variables only."""
    shape = (1, 1, 1)
    data = {"status": (GRID_DIMS, np.full(shape, "pending", dtype=object)),
            "vapour_status": (GRID_DIMS, np.full(shape, "pending", dtype=object)),
            "vapour_resolved": (GRID_DIMS, np.zeros(shape, dtype=np.int8)),
            "rho_liquid": (GRID_DIMS, np.full(shape, np.nan)),
            "rho_gas": (GRID_DIMS, np.full(shape, np.nan)),
            "failure_step": (GRID_DIMS, np.full(shape, -1, dtype=np.int64)),
            "failure_reason": (GRID_DIMS, np.full(shape, "", dtype=object)),
            "seed": (GRID_DIMS, np.zeros(shape, dtype=np.int64))}
    ds = xr.Dataset(data, coords={"temperature": [0.0], "M": [0.0], "replica": [0]})
    for name in list(data) + list(GRID_DIMS):
        ds[name].attrs.update(ATTRS.get(name, {}))
    return ds


def open_sweep(out_dir, chunks: dict | None = None) -> xr.Dataset:
    """The sweep as one lazily loaded (dask-backed) Dataset over the full grid.

    Dimensions (temperature, M, replica[, density_bin | time | ...]) with the schema's names
    and attributes (`warpvdw.schema`); the grid is the manifest's, whatever has run. Points of
    batches without a finished file are NaN with status "pending" (``failure_reason`` says
    "batch failed: ..." for failed batches) and their known seeds; the variable ``batch_id``
    (temperature, M, replica) names the batch of each point. Global attributes: the provenance
    of the batches (distinct values joined by "; "), ``sweep_hash``, ``sweep_file_text``,
    ``batches_total`` / ``batches_finished`` and ``complete`` (1 when every batch finished).
    Nothing is loaded into memory; each batch file is one dask chunk (``chunks`` is passed to
    `xarray.open_dataset` to change that).
    """
    import dask.array as da

    out = Path(out_dir)
    manifest = _read_manifest(out) if out.exists() else None
    if manifest is None:
        raise FileNotFoundError(f"{out}: no sweep here (no {MANIFEST})")
    states = _scan(out, manifest)
    seed0 = int(manifest["grid"].get("seed", 0))
    opened: dict[str, xr.Dataset] = {}
    for st in states:
        if st.state == "finished":
            opened[st.spec.batch_id] = xr.open_dataset(batch_path(out, st.spec.batch_id),
                                                       chunks={} if chunks is None else chunks)
    dropped: list[str] = []
    if opened:
        # variables every finished batch has (batches written by different code may differ)
        common = set.intersection(*(set(o.data_vars) for o in opened.values()))
        first = next(iter(opened.values()))
        dropped = sorted({v for o in opened.values() for v in o.data_vars} - common)
        template = _strings_as_objects(first.drop_vars([v for v in first.data_vars if v not in common]))
    else:
        template = _bare_template(manifest)

    def block(st: BatchState) -> xr.Dataset:
        spec = st.spec
        if st.state == "finished":
            ds = opened[spec.batch_id]
            ds = ds.drop_vars([v for v in ds.data_vars if v not in template.data_vars])
            ds = _strings_as_objects(ds)
        else:
            reason = f"batch failed: {st.reason.splitlines()[0]}" if st.state == "failed" and st.reason \
                else ""
            ds = _pending_block(template, spec, seed0, reason)
        shape = (len(spec.temperatures), len(spec.Ms), spec.n_replicas)
        ds["batch_id"] = (GRID_DIMS, da.full(shape, spec.batch_id, dtype=object, chunks=shape),
                          {"long_name": "id of the batch (file batches/<id>.nc) that holds the point"})
        return ds

    combine = dict(data_vars="minimal", coords="minimal", compat="override", join="override",
                   combine_attrs="override")
    groups: dict[str, list[BatchState]] = {}
    for st in states:
        groups.setdefault(st.spec.effects, []).append(st)
    parts = []
    for sts in groups.values():
        t_keys = sorted({s.spec.temperatures for s in sts})
        m_keys = sorted({s.spec.Ms for s in sts})
        r_keys = sorted({(s.spec.replica_start, s.spec.replica_stop) for s in sts})
        grid = {(s.spec.temperatures, s.spec.Ms, (s.spec.replica_start, s.spec.replica_stop)): s
                for s in sts}
        nested = [[[block(grid[(t, m, r)]) for r in r_keys] for m in m_keys] for t in t_keys]
        parts.append(xr.combine_nested(nested, concat_dim=list(GRID_DIMS), **combine))
    ds = parts[0] if len(parts) == 1 else xr.concat(parts, dim="M", **combine)

    # onto the manifest's grid, in its order (lazy indexing)
    g = manifest["grid"]
    want = {"temperature": np.asarray(g["temperature"], float), "M": np.asarray(g["M"], float),
            "replica": np.arange(int(g["replicas"]))}
    index = {}
    for dim, values in want.items():
        have = ds[dim].values
        order = np.argsort(have, kind="stable")
        pos = order[np.searchsorted(have[order], values)]
        if len(have) != len(values) or not np.allclose(have[pos], values, rtol=0, atol=1e-12):
            raise RuntimeError(f"{out}: the batches do not tile the manifest's {dim} axis")
        index[dim] = pos
    ds = ds.isel(index)
    ds = ds.assign_coords({d: want[d] for d in GRID_DIMS})
    for name in GRID_DIMS:
        ds[name].attrs.update(ATTRS[name])

    attrs = {k: v for k, v in template.attrs.items() if k not in _PER_BATCH_ATTRS}
    for key in ("device", "git_commit", "warp_version", "warpvdw_version"):
        vals = sorted({str(o.attrs[key]) for o in opened.values() if key in o.attrs})
        if vals:
            attrs[key] = "; ".join(vals)
    sweep_text = ""
    with contextlib.suppress(OSError):
        sweep_text = (out / SWEEP_COPY).read_text()
    n_done = sum(st.state == "finished" for st in states)
    attrs.update(title=f"warpvdw sweep: {manifest.get('scene')}", scene=manifest.get("scene", ""),
                 sweep_hash=manifest["sweep_hash"], sweep_file=manifest.get("sweep_file", ""),
                 sweep_file_text=sweep_text, sweep_file_sha256=manifest.get("sweep_file_sha256", ""),
                 batches_total=len(states), batches_finished=n_done,
                 batches_failed=sum(st.state == "failed" for st in states),
                 complete=int(n_done == len(states)))
    if dropped:
        attrs["dropped_variables"] = " ".join(dropped)  # not in every batch file
    ds.attrs = attrs
    return ds
