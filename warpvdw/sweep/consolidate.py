"""A sweep directory into one netCDF file (`consolidate_sweep`, ``warpvdw consolidate DIR --out FILE``).

The file holds the dataset `warpvdw.sweep.open_sweep` gives (every point of the grid, pending
ones NaN with status "pending"; its global attributes are the sweep's), plus the per-batch
provenance that is not the sweep's: one row per batch of the manifest along the dimension
``batch`` (`batch_table`). It is written in the package's CF-1.8 form
(`warpvdw.schema.write_dataset`: atomically); `warpvdw.schema.open_dataset` reads it back.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from warpvdw.io import OutputError, prepare_output_dir
from warpvdw.schema import history_line, write_dataset
from warpvdw.sweep.directory import (
    BATCHES_DIR,
    MANIFEST,
    _read_manifest,
    _scan,
    batch_path,
)
from warpvdw.sweep.open import is_per_batch, open_sweep, sweep_attrs

#: Batch-file attributes the table leaves out: the id is its coordinate, ``complete`` is
#: ``batch_state``, the replica range comes from the manifest for every batch.
_NOT_IN_TABLE = ("batch_id", "complete", "replica_start", "replica_stop")


class ConsolidateError(ValueError):
    """A directory that cannot be consolidated (no sweep, no finished batch); one line."""


def consolidate_sweep(out_dir, path) -> Path:
    """Write every batch of the sweep in ``out_dir`` into the netCDF file ``path``.

    Args:
        out_dir: a sweep directory written by `warpvdw.sweep.run_sweep` (finished or partial).
        path: the file to write (created or replaced atomically; its directory is created).
    Returns:
        ``path``.
    Raises:
        ConsolidateError: ``out_dir`` holds no sweep, or no batch of it has finished.
        OutputError: ``path`` is a directory, lies in the sweep's batches directory, or
            cannot be written.
    """
    out, path = Path(out_dir), Path(path)
    if not (out / MANIFEST).is_file():
        raise ConsolidateError(f"{out}: no sweep here (no {MANIFEST}); allowed: a directory "
                               "written by `warpvdw run`")
    _check_output(out, path)
    ds = open_sweep(out)
    if not ds.attrs.get("batches_finished"):
        raise ConsolidateError(f"{out}: no batch has finished yet (0 of "
                               f"{ds.attrs.get('batches_total', '?')}); run `warpvdw run` first")
    prepare_output_dir(path.parent, option="--out")   # the first thing created
    table = batch_table(out)
    merged = xr.merge([ds, table], combine_attrs="drop_conflicts", compat="override")
    attrs = dict(ds.attrs)
    attrs.update(title=f"{ds.attrs.get('title', 'warpvdw sweep')} ({ds.attrs['batches_finished']}"
                       f" of {ds.attrs['batches_total']} batches), consolidated",
                 history=history_line(f"warpvdw consolidate {out}"))
    merged.attrs = attrs
    try:
        return write_dataset(merged, path)
    except OSError as exc:      # e.g. the disk full: one line, nothing left under the name
        raise OutputError(f"--out: cannot write {path} ({exc.strerror or exc})") from None


def _check_output(out: Path, path: Path) -> None:
    """Refuse, before anything is read or created, an output that is a directory, sits among
    the batch files (a later run or status would take it for a batch), or exists and cannot
    be written (a directory that cannot be written: `prepare_output_dir`, later)."""
    if path.is_dir():
        raise OutputError(f"--out: {path} is a directory; allowed: a netCDF file name")
    parent = path.parent.resolve()
    if parent == (out / BATCHES_DIR).resolve():
        raise OutputError(f"--out: {path} is in the sweep's {BATCHES_DIR}/ directory, where "
                          "every .nc file is taken for a batch; allowed: a file elsewhere")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"--out: {path} exists and is not writable; allowed: a new file or "
                          "one you can write")


def batch_table(out_dir) -> xr.Dataset:
    """The per-batch provenance of a sweep directory, over the dimension ``batch`` (every batch
    of the manifest, in its order; coordinate ``batch``: the batch ids).

    Variables: ``batch_state`` (finished, failed, pending), ``batch_reason`` (why a batch
    failed, first line), ``batch_replica_start`` / ``batch_replica_stop`` (the replica range,
    stop exclusive), and ``batch_<key>`` for every global attribute ``key`` of the finished
    batch files that is not the sweep's (`warpvdw.sweep.open.is_per_batch`: times, config,
    wall seconds ``seconds_<phase>`` [s], ...; and every one whose value differs between
    batches, e.g. ``effects`` of M = 0 and M > 0 batches): strings ("" where a batch has no file), numbers (NaN, or -1 for integers).
    """
    out = Path(out_dir)
    manifest = _read_manifest(out)
    states = _scan(out, manifest)
    attrs = [_file_attrs(batch_path(out, st.spec.batch_id)) if st.state == "finished" else None
             for st in states]
    finished = [a for a in attrs if a is not None]
    shared = {k for k in sweep_attrs(finished) if not is_per_batch(k)}
    keys = [k for k in dict.fromkeys(k for a in finished for k in a)
            if k not in shared and k not in _NOT_IN_TABLE]
    data = {
        "batch_state": ("batch", np.array([st.state for st in states], dtype=object),
                        {"long_name": "state of the batch: finished, failed or pending"}),
        "batch_reason": ("batch", np.array([st.reason.splitlines()[0] if st.reason else ""
                                            for st in states], dtype=object),
                         {"long_name": "why the batch failed, or what is pending about it"}),
        "batch_replica_start": ("batch", np.array([st.spec.replica_start for st in states],
                                                  np.int32),
                                {"long_name": "first replica of the batch", "units": "1"}),
        "batch_replica_stop": ("batch", np.array([st.spec.replica_stop for st in states],
                                                 np.int32),
                               {"long_name": "replica after the last of the batch", "units": "1"}),
    }
    for key in keys:
        data["batch_" + key] = ("batch", _column([None if a is None else a.get(key)
                                                  for a in attrs]), _column_attrs(key))
    return xr.Dataset(data, coords={"batch": ("batch", np.array([st.spec.batch_id for st in states],
                                                                 dtype=object),
                                              {"long_name": "batch id (its file: batches/<id>.nc)"})})


def _file_attrs(path: Path) -> dict:
    """The global attributes of a netCDF file (attributes only, no data read)."""
    import netCDF4

    with netCDF4.Dataset(path, "r") as nc:
        return {k: nc.getncattr(k) for k in nc.ncattrs()}


def _column(values: list) -> np.ndarray:
    """One attribute over the batches: float64 (NaN where missing) when every present value is
    a number, int32 (-1) when every one is an integer, else strings ("")."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                       for v in present):
        return np.array([-1 if v is None else int(v) for v in values], np.int32)
    if present and all(isinstance(v, (int, float, np.integer, np.floating)) for v in present):
        return np.array([np.nan if v is None else float(v) for v in values], np.float64)
    return np.array(["" if v is None else str(v) for v in values], dtype=object)


def _column_attrs(key: str) -> dict:
    attrs = {"long_name": f"global attribute {key} of the batch's file"}
    if key.startswith("seconds_"):
        attrs.update(long_name=f"wall seconds of the batch's {key[len('seconds_'):]} (from its "
                               f"file's attribute {key})", units="s")
    return attrs
