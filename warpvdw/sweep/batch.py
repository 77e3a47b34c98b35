"""One batch of a sweep: run it into its file, or record why it failed."""

from __future__ import annotations

import contextlib
import datetime as _dt
import socket
import time
import traceback
from pathlib import Path

import numpy as np

from warpvdw.engine.device import resolve_device
from warpvdw.io import write_json_atomic
from warpvdw.scenes import runner as _runner
from warpvdw.schema import ATTRS, history_line, write_dataset
from warpvdw.sweep.config import SweepConfig
from warpvdw.sweep.directory import (
    _verdict_counts,
    batch_path,
    failure_path,
)
from warpvdw.sweep.plan import GRID_DIMS, BatchSpec, batch_config, batch_parameters


def run_batch(cfg: SweepConfig, spec: BatchSpec, out_dir, device: str | None = None,
              progress: bool = False) -> dict:
    """Simulate one batch and write ``DIR/batches/<id>.nc`` atomically.

    The file is `run_scene`'s dataset over (temperature, M, replica[, density_bin | time])
    with the replica coordinate set to the batch's absolute replica indices and provenance
    attributes added: ``batch_id``, ``sweep_hash``, ``sweep_file_text``, ``sweep_file_sha256``,
    ``replica_start``, ``replica_stop``, ``complete = 1``, a ``title`` and a ``history`` line;
    written in its CF-1.8 form (`warpvdw.schema.write_dataset`).

    Returns:
        small summary: ``{"batch_id", "state": "finished", "seconds", "n_points",
        "counts": {status: n}, "device", "host"}``. Exceptions propagate (see `_batch_task`).
    """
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
    sweep_file = Path(cfg.path).name if cfg.path else ""
    ds.attrs.update(title=f"warpvdw sweep {cfg.sweep_hash}, batch {spec.batch_id}: "
                          f"{cfg.scene}, {spec.n_points} points",
                    history=history_line(f"warpvdw run {sweep_file}: batch {spec.batch_id}",
                                         ds.attrs.get("history", "")),
                    batch_id=spec.batch_id, sweep_hash=cfg.sweep_hash, sweep_file=sweep_file,
                    sweep_file_text=cfg.text, sweep_file_sha256=cfg.text_sha256,
                    replica_start=np.int64(spec.replica_start),
                    replica_stop=np.int64(spec.replica_stop), complete=np.int32(1))
    if cfg.dt_rule:  # the batch ran at the sweep's resolved step: say so, not "fixed"
        ds.attrs.update(dt_rule=cfg.dt_rule, dt_limiting_effect=cfg.dt_limiting_effect)
    write_dataset(ds, batch_path(out_dir, spec.batch_id))
    with contextlib.suppress(FileNotFoundError):
        failure_path(out_dir, spec.batch_id).unlink()
    counts = _verdict_counts(ds)
    return {"batch_id": spec.batch_id, "state": "finished", "seconds": time.monotonic() - t0,
            "n_points": spec.n_points, "counts": counts, "resumed": resumed, "device": ds.attrs.get("device", ""),
            "host": socket.gethostname()}


def record_failure(out_dir, spec: BatchSpec, error: str, tb: str, device=None) -> dict:
    """Write ``DIR/failures/<id>.json`` (reason, traceback, the batch's points) and return the
    small summary ``{"batch_id", "state": "failed", "reason"}``."""
    info = {"batch_id": spec.batch_id, "reason": error, "traceback": tb,
            "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "host": socket.gethostname(), "device": device, "batch": spec.to_json()}
    write_json_atomic(failure_path(out_dir, spec.batch_id), info)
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
                spread_gpus: bool = False, progress: bool = False,
                raise_errors: bool = False) -> dict:
    """Run one batch; an exception is recorded in ``DIR/failures/<id>.json`` and returned as
    ``{"state": "failed", ...}`` instead of raised (KeyboardInterrupt still propagates), or,
    with ``raise_errors``, raised: as a Dask task, so that Dask tries it again (``retries``)
    and the client records the failure of its last try. This is the Dask task: it writes its
    own file (workers share the filesystem)."""
    device = _worker_device(device, spread_gpus)
    try:
        return run_batch(cfg, spec, out_dir, device=device, progress=progress)
    except Exception as exc:
        if raise_errors:
            raise
        return record_failure(out_dir, spec, f"{type(exc).__name__}: {exc}", traceback.format_exc(),
                              device)


def _probe_device(device: str | None) -> dict:
    """Resolve a device where this runs (a Dask worker): name, free memory [bytes], host."""
    dev = resolve_device(device)
    free = 0
    if dev.startswith("cuda"):
        try:
            import warp as wp

            free = int(wp.get_device(dev).free_memory)
        except Exception:  # pragma: no cover
            free = 0
    return {"device": dev, "free_memory": free, "host": socket.gethostname()}
