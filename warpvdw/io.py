"""Writing safely: an output directory that can be written, and files that exist under their
final name only when complete."""

import contextlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr


class OutputError(ValueError):
    """An output path that cannot be used; the message names the option and the path."""


def prepare_output_dir(path, option: str = "--out") -> Path:
    """Create the directory ``path`` (and its parents) if needed and check that files can be
    written in it; an OutputError names ``option``, the path and why, before anything runs."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option}: {path} is a file; allowed: a directory (created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test.", dir=path)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise OutputError(f"{option}: cannot write in {path} ({exc.strerror or exc}); allowed: "
                          "a directory you can write") from None
    return path


def _encodable(ds: xr.Dataset) -> xr.Dataset:
    """The encoding every netCDF file of the package gets (CF-1.8, whatever it holds):

    - object (string) variables as netCDF variable-length strings (dask-backed ones are
      computed first: they are per-point labels, and a lazy ``astype(str)`` would truncate);
    - 64-bit integers as int32 (CF 2.2 has no 64-bit type); a value that does not fit
      raises ValueError instead of wrapping;
    - no ``_FillValue`` on coordinate variables and bounds variables (CF 2.5.1, 7.1).
    """
    ds = ds.copy()
    bounds = {str(v.attrs["bounds"]) for v in ds.variables.values() if "bounds" in v.attrs}
    for name, var in list(ds.variables.items()):
        if var.dtype == object:
            ds[name] = var.compute().astype(str)
        elif var.dtype.kind in "iu" and var.dtype.itemsize > 4:
            ds[name] = _as_int32(name, var)
    for name in set(ds.dims) & set(ds.variables) | bounds & set(ds.variables):
        ds.variables[name].encoding["_FillValue"] = None
    return ds


def _as_int32(name: str, var: xr.Variable) -> xr.Variable:
    """``var`` (64-bit integers) as int32, refused when a value lies outside int32's range."""
    info = np.iinfo(np.int32)
    if var.size:
        lo, hi = int(var.min().values), int(var.max().values)
        if lo < info.min or hi > info.max:
            raise ValueError(f"{name}: values {lo}..{hi} do not fit the int32 a CF file holds")
    out = var.astype(np.int32)
    out.encoding = {k: v for k, v in var.encoding.items() if k != "dtype"}
    return out


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in ``path``'s directory; when the block succeeds, the file is
    synced, given shared permissions (0644 less the umask; mkstemp makes 0600) and renamed onto
    ``path`` atomically. On any error the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o644 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` via `atomic_path`."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return Path(path)


def write_json_atomic(path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path`` via `atomic_path` (non-JSON values as str)."""
    return write_text_atomic(path, json.dumps(obj, indent=1, default=str))


def write_dataset_atomic(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to netCDF at ``path`` via `atomic_path`, so a reader never sees a partial
    file under the final name, and an existing file is replaced only by a complete one."""
    with atomic_path(path) as tmp:
        _encodable(ds).to_netcdf(tmp, engine="netcdf4")
    return Path(path)
