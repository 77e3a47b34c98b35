"""Checkpoints: save a `Batch` to one .npz and continue the same trajectory bit for bit.

A checkpoint holds every device array that carries information from one step to the next,
stored raw in the batch's precision (no float64 round trip):

- the state: positions, velocities, internal energy, masses;
- per replica: status, failed_step (and the health check's pending codes), thermostat_work,
  thermostat targets, M, total masses;
- the velocity-Verlet rate cache: dvdt, dudt and the integrator's ``rates_valid`` flag (the
  first half-kick of the next step uses the rates cached from the previous step's predicted
  state, which cannot be recomputed from (x, v, u));
- the fields of the latest rate evaluation (rho, rhobar, temperature, sound speed, stresses,
  gradients, core energy, h), so that `Batch.state` and `Batch.energies` read back the same
  numbers, also for frozen replicas, whose arrays the kernels no longer touch;

and, as JSON metadata: physics, effects, integrator, dt, precision, neighbour mode, device,
step_count, time, box, host copies of the targets and M, and the conduction rate bound the
split conduction's stage count follows (`warpvdw.engine.conduction_split`). Scratch arrays (neighbour grid, RK4
stages, Verlet predictions, sum workspaces) are rebuilt: every step overwrites them before
reading them.

Files are written atomically (a temporary file in the same directory, fsync, os.replace): a
file under its final name is always complete. Continuing bit for bit needs the same device
kind and Warp version (float results of the kernels differ between CPU and GPU).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import warp as wp

from warpvdw.engine.batch import PARTICLE_ARRAYS, Batch
from warpvdw.engine.device import resolve_device
from warpvdw.engine.physics import Effects, Physics
from warpvdw.io import atomic_path

FORMAT = "warpvdw-checkpoint"
VERSION = 1

# Device arrays saved and restored (attribute names of Batch); absent ones are skipped.
BATCH_ARRAYS = PARTICLE_ARRAYS + (
    "status", "failed_step", "_pending", "thermostat_work", "_target", "_M", "_total_mass",
    "_log_pilot", "_log_mean",
)


def _metadata(batch) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "warp_version": wp.config.version,
        "physics": dataclasses.asdict(batch.physics),
        "effects": batch.effects.as_dict(),
        "integrator": batch.integrator_name,
        "rates_valid": bool(getattr(batch.integrator, "rates_valid", False)),
        "dt": float(batch.dt),
        "precision": batch.precision,
        "neighbour_mode": batch.neighbour_mode,
        "cell_order_every": int(batch.cell_order_every),
        "device": str(batch.device),
        "step_count": int(batch.step_count),
        "time": float(batch.time),
        "box": [float(L) for L in batch.box],
        "shape": [int(batch.n_replicas), int(batch.n_per_replica), int(batch.dim)],
        "target_temperature": [float(t) for t in batch.target_temperature],
        "gradient_coefficient": [float(m) for m in batch.gradient_coefficient],
        # the split conduction's stage count follows dt and this bound (None: not measured)
        "conduction_rate_bound": getattr(batch, "conduction_rate_bound", None),
        "conduction_stages_fixed": getattr(batch, "conduction_stages_fixed", None),
    }


def save_checkpoint(batch, path) -> Path:
    """Write everything needed to continue ``batch`` bit for bit to the .npz ``path``
    (atomically; parent directories are created). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"array{name}": getattr(batch, name).numpy() for name in BATCH_ARRAYS
              if hasattr(batch, name)}
    meta = _metadata(batch)
    # float64 copies of the host scalars too, so no reader depends on JSON float round trips
    arrays["host_time"] = np.array(batch.time, dtype=np.float64)
    arrays["host_dt"] = np.array(batch.dt, dtype=np.float64)
    arrays["host_target_temperature"] = np.asarray(batch.target_temperature, dtype=np.float64)
    arrays["host_gradient_coefficient"] = np.asarray(batch.gradient_coefficient, dtype=np.float64)
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def read_metadata(path) -> dict:
    """The JSON metadata of a checkpoint (physics, effects, dt, step_count, ...)."""
    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"]))


def _device_here(saved: str) -> str:
    """The saved device when it exists here, else the default device."""
    try:
        return resolve_device(saved)
    except ValueError:
        return resolve_device(None)


def saved_device(path) -> str:
    """The device `load_checkpoint` rebuilds the batch of ``path`` on when given none: the
    saved one when it exists here, else the default device."""
    return _device_here(read_metadata(path)["device"])


def load_checkpoint(path, device: str | None = None):
    """Rebuild the `Batch` saved in ``path``.

    Args:
        path: a file written by `save_checkpoint`.
        device: Warp device; None uses the saved device when it exists here, else the default
            device. Continuing bit for bit needs the device kind it was saved on.
    Returns:
        A `Batch` whose next `step` is the step the saved batch would have taken.
    """
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a warpvdw checkpoint (format {meta.get('format')!r})")
        if meta.get("version") != VERSION:
            raise ValueError(f"{path}: checkpoint version {meta.get('version')!r}; this reader "
                             f"handles version {VERSION}")
        arrays = {k[len("array"):]: data[k] for k in data.files if k.startswith("array")}
        time = float(data["host_time"])
        dt = float(data["host_dt"])
        targets = np.array(data["host_target_temperature"], dtype=np.float64)
        Ms = np.array(data["host_gradient_coefficient"], dtype=np.float64)

    if device is None:
        device = _device_here(meta["device"])
    R, N, d = meta["shape"]
    physics = Physics(**meta["physics"])
    effects = Effects(**meta["effects"])
    with np.errstate(invalid="ignore"):  # a frozen replica may hold NaN
        batch = Batch(arrays["x"].astype(float).reshape(R, N, d),
                      arrays["v"].astype(float).reshape(R, N, d),
                      arrays["u"].astype(float).reshape(R, N),
                      masses=arrays["mass"].astype(float).reshape(R, N), box=meta["box"],
                      target_temperature=targets, gradient_coefficient=Ms, physics=physics,
                      effects=effects, integrator=meta["integrator"], dt=dt, device=device,
                      precision=meta["precision"], neighbour_mode=meta["neighbour_mode"],
                      cell_order_every=meta.get("cell_order_every", 0))
    for name, value in arrays.items():
        target = getattr(batch, name, None)
        if target is None:
            raise ValueError(f"{path}: checkpoint array {name!r} has no place in the batch")
        if tuple(target.shape) != tuple(value.shape[: target.ndim]) or \
                target.numpy().shape != value.shape:
            raise ValueError(f"{path}: array {name!r} has shape {value.shape}, the batch expects "
                             f"{target.numpy().shape}")
        target.assign(wp.array(value, dtype=target.dtype, device=batch.device))
    batch.step_count = int(meta["step_count"])
    # the device-side counter numbers failure steps (and is what a captured step graph reads)
    batch._step_counter.assign(np.array([batch.step_count], dtype=np.int32))
    batch.time = time
    if meta["integrator"] == "verlet":
        batch.integrator.rates_valid = bool(meta["rates_valid"])
    batch.conduction_rate_bound = meta.get("conduction_rate_bound")
    batch.conduction_stages_fixed = meta.get("conduction_stages_fixed")
    return batch
