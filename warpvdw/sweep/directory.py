"""A sweep directory: its manifest, lock, batch files and failures, what is finished and what
is not (`sweep_status`), and a manifest rebuilt when it was lost.

    DIR/manifest.json           the tiling, fixed by the first run
    DIR/sweep.yaml              the sweep file as run
    DIR/batches/<batch id>.nc   one finished batch each (written atomically)
    DIR/failures/<batch id>.json  why a batch failed (traceback)
    DIR/index.csv               one row per point (`warpvdw.sweep.index`)
    DIR/checkpoints/            running batches' checkpoints
    DIR/.lock                   held while ``warpvdw run`` works in the directory
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from warpvdw import __version__
from warpvdw.problems import ConfigError
from warpvdw.scenes.coexistence import STATUS_VALUES
from warpvdw.schema import open_dataset
from warpvdw.sweep.config import SweepConfig, parse_sweep
from warpvdw.sweep.plan import (
    CPU_BATCH_REPLICAS,
    BatchSpec,
    plan_batches,
    resolve_time_step,
)

BATCHES_DIR = "batches"


FAILURES_DIR = "failures"


MANIFEST = "manifest.json"


SWEEP_COPY = "sweep.yaml"


LOCK = ".lock"


MANIFEST_FORMAT = "warpvdw-sweep/1"


class SweepError(ConfigError):
    """A sweep that cannot run here (directory of another sweep, locked, cluster problems)."""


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
        "batches": [{**s.to_json(), "file": f"{BATCHES_DIR}/{s.batch_id}.nc"} for s in specs],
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
            with open_dataset(batch_path(out, st.spec.batch_id)) as ds:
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
