"""Writing datasets safely: a file that exists under its final name is complete."""

import os
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr


def _encodable(ds: xr.Dataset) -> xr.Dataset:
    """Object (string) variables become fixed strings netCDF4 stores as variable-length str."""
    ds = ds.copy()
    for name, var in ds.variables.items():
        if var.dtype == object:
            ds[name] = var.astype(str)
    return ds


def write_dataset_atomic(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to netCDF at ``path`` via a temporary file in the same directory and an
    atomic rename, so a reader never sees a partial file under the final name, and an existing
    file is replaced only by a complete one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        _encodable(ds).to_netcdf(tmp, engine="netcdf4")
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o644 & ~umask)  # mkstemp makes 0600; results are shared (cluster filesystems)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path
