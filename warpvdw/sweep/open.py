"""A sweep directory as one lazily loaded (dask-backed) Dataset over the full grid."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import xarray as xr

from warpvdw.schema import ATTRS, open_dataset
from warpvdw.sweep.directory import (
    MANIFEST,
    SWEEP_COPY,
    BatchState,
    _read_manifest,
    _scan,
    batch_path,
)
from warpvdw.sweep.plan import GRID_DIMS, BatchSpec

#: Global attributes of a batch file that describe that batch alone: not attributes of the
#: sweep (`warpvdw.sweep.consolidate.batch_table` keeps them per batch).
PER_BATCH_ATTRS = ("batch_id", "config", "config_hash", "start_time", "end_time",
                   "replica_start", "replica_stop", "complete", "title", "history")
#: ... and those whose names start so (run_scene's wall seconds by phase, ``seconds_<phase>``).
PER_BATCH_PREFIXES = ("seconds_",)

#: Provenance a sweep's batches should share: where they differ (a resumed run on another
#: machine or version), the sweep's attribute is their distinct values joined by "; ".
JOINED_ATTRS = ("device", "git_commit", "warp_version", "warpvdw_version")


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
    (temperature, M, replica) names the batch of each point. Batch files are decoded from
    their CF form (`warpvdw.schema.open_dataset`), so the verdicts are strings and the time
    axis ``time``, whichever version wrote them. Global attributes (`_sweep_globals`): those
    every finished batch file shares (`sweep_attrs`), ``sweep_hash``, ``sweep_file_text``,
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
            opened[st.spec.batch_id] = open_dataset(batch_path(out, st.spec.batch_id),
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

    ds.attrs = _sweep_globals(out, manifest, states, [o.attrs for o in opened.values()],
                              template.attrs)
    if dropped:
        ds.attrs["dropped_variables"] = " ".join(dropped)  # not in every batch file
    return ds


def _sweep_globals(out: Path, manifest: dict, states: list[BatchState], batch_attrs: list[dict],
                   template_attrs: dict) -> dict:
    """The global attributes of an opened sweep: `sweep_attrs` of its finished batch files
    (``batch_attrs``), and the sweep's own from the manifest and the directory."""
    attrs = sweep_attrs(batch_attrs) if batch_attrs else \
        {k: v for k, v in template_attrs.items() if not is_per_batch(k)}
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
    return attrs

def sweep_attrs(batch_attrs: list[dict]) -> dict:
    """The global attributes of a sweep from those of its finished batch files: each attribute
    every batch has with the same value; for `JOINED_ATTRS` that differ, the distinct values
    joined by "; "; ``start_time`` the earliest and ``end_time`` the latest. The rest differ
    from batch to batch (`PER_BATCH_ATTRS`, ``effects`` of M = 0 and M > 0 batches, wall
    seconds, ...) and are left out."""
    keys = list(dict.fromkeys(k for a in batch_attrs for k in a))
    out = {}
    for key in keys:
        values = [a.get(key) for a in batch_attrs]
        if key in ("start_time", "end_time") and all(isinstance(v, str) for v in values):
            out[key] = min(values) if key == "start_time" else max(values)
        elif is_per_batch(key):
            continue
        elif all(_same(v, values[0]) for v in values):
            out[key] = values[0]
        elif key in JOINED_ATTRS:
            out[key] = "; ".join(sorted({str(v) for v in values if v is not None}))
    return out


def is_per_batch(key: str) -> bool:
    """Whether the batch-file attribute ``key`` describes its batch alone (never the sweep)."""
    return key in PER_BATCH_ATTRS or key.startswith(PER_BATCH_PREFIXES)


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))
