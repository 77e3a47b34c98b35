"""Names, units and provenance of the output datasets (the contract of DESIGN.md).

Coordinates: ``temperature``, ``M``, ``replica``, ``density_bin`` (centres, CF bounds
``density_bin_bounds``) and ``time``. Per-replica variables over (temperature, M, replica):
``rho_liquid`` (NaN unless ``status`` is "ok"), ``rho_gas`` (NaN unless ``vapour_status`` is
"ok", i.e. ``vapour_resolved`` is 1), their errors ``rho_liquid_err`` / ``rho_gas_err``,
``status`` and ``vapour_status`` (the verdicts of `warpvdw.scenes.coexistence`), ``status_reason``,
``failure_step``, ``failure_reason``, ``seed``; the particle-histogram peaks
``rho_liquid_peak`` / ``rho_gas_peak`` (diagnostics); histograms over (..., density_bin); time
series over (..., time). Units: `warpvdw.units` (CF "1" and ``reduced_units``).

Files: `encode_dataset` gives the CF-1.8 form every dataset file of the package is written in
(verdicts as integer flags, the time axis as `FILE_TIME`, string axes as labels; `write_dataset`
writes it: sweep batch files, a consolidated sweep, the files of ``warpvdw scene`` and
``warpvdw verify``), `decode_dataset` and `open_dataset` the form above again, for files of
either layout.
"""

import datetime as _dt
import hashlib
import json
import subprocess
from pathlib import Path

import numpy as np
import xarray as xr

from warpvdw import __version__
from warpvdw import units as U
from warpvdw.engine.device import device_description
from warpvdw.io import write_dataset_atomic
from warpvdw.scenes.coexistence import STATUS_VALUES, VAPOUR_STATUS_VALUES

ATTRS = {
    "temperature": dict(long_name="thermostat target temperature k_b T", **U.TEMPERATURE),
    "M": dict(long_name="gradient coefficient M of the capillary term (eq. 3, or its energy)",
              **U.GRADIENT_COEFFICIENT),
    "replica": dict(long_name="replica index within a grid point (seed = base seed + replica)",
                    **U.DIMENSIONLESS),
    "density_bin": dict(long_name="particle mass density (bin centre)", **U.DENSITY,
                        bounds="density_bin_bounds"),
    # CF 7.1: a bounds variable inherits its coordinate's attributes (none that differ)
    "density_bin_bounds": dict(**U.DENSITY),
    "time": dict(long_name="simulated time since the start of production", **U.TIME),
    "x_bin": dict(long_name="position along the slab normal x (bin centre), as a fraction of "
                  "the box length", **U.DIMENSIONLESS),
    "density_histogram": dict(long_name="normalised distribution of particle densities "
                              "(sum of histogram x bin width = 1)", **U.INVERSE_DENSITY),
    "rho_liquid": dict(long_name="liquid coexistence density: mean SPH density field over the "
                       "bulk liquid, time mean over the averaging window (NaN unless status is ok)",
                       **U.DENSITY),
    "rho_liquid_err": dict(long_name="standard error of rho_liquid over time (autocorrelation-"
                           "corrected, within the replica)", **U.DENSITY),
    "rho_gas": dict(long_name="vapour coexistence density: mean SPH density field over the bulk "
                    "vapour, time mean over the averaging window (NaN unless vapour_status is ok)",
                    **U.DENSITY),
    "rho_gas_err": dict(long_name="standard error of rho_gas over time (autocorrelation-"
                        "corrected, within the replica)", **U.DENSITY),
    "rho_liquid_series": dict(long_name="bulk liquid density of the SPH field at each sample "
                              "(NaN where that sample has no liquid plateau)", **U.DENSITY),
    "rho_gas_series": dict(long_name="bulk vapour density of the SPH field at each sample (NaN "
                           "where that sample has no vapour plateau)", **U.DENSITY),
    "phase_samples": dict(long_name="per-sample measurements of the SPH field the verdicts are "
                          "taken from (warpvdw.scenes.coexistence.SAMPLE_QUANTITIES; re-judge a window "
                          "with warpvdw.scenes.coexistence.judge_samples); densities and tilts in mass "
                          "/ length^d, the width in length, flags and counts dimensionless"),
    "phase_quantity": dict(long_name="name of the quantity in phase_samples"),
    "rho_liquid_peak": dict(long_name="liquid peak of the particle-density histogram "
                            "(diagnostic; not the coexistence estimate)", **U.DENSITY),
    "rho_gas_peak": dict(long_name="vapour peak of the particle-density histogram (diagnostic: "
                         "cannot fall below the density floor m W(0, h))", **U.DENSITY),
    "status": dict(long_name="replica verdict (separation, liquid plateau, equilibration; "
                   "see warpvdw.scenes.coexistence)", flag_meanings=" ".join(STATUS_VALUES)),
    "vapour_status": dict(long_name="verdict on the vapour phase (floor_limited: below "
                          "VAPOUR_RESOLUTION x density_floor)",
                          flag_meanings=" ".join(VAPOUR_STATUS_VALUES)),
    "vapour_resolved": dict(long_name="1 where the vapour density is a result "
                            "(vapour_status ok), else 0", flag_values=np.array([0, 1], np.int8),
                            flag_meanings="not_resolved resolved"),
    "status_reason": dict(long_name="why a replica's liquid or vapour is not a result"),
    "failure_step": dict(long_name="step at which an unstable replica was frozen (-1: none)",
                         **U.DIMENSIONLESS),
    "failure_reason": dict(long_name="why an unstable replica was frozen"),
    "seed": dict(long_name="random seed of the replica's initial condition", **U.DIMENSIONLESS),
    "mean_temperature": dict(long_name="mass-weighted mean particle temperature",
                             **U.TEMPERATURE),
    "kinetic_energy": dict(long_name="kinetic energy sum m v^2 / 2", **U.ENERGY),
    "internal_energy": dict(long_name="internal energy sum m u", **U.ENERGY),
    "total_energy": dict(long_name="total energy (kinetic + internal + core potential)",
                         **U.ENERGY),
    "thermostat_work": dict(long_name="energy added by the thermostat since the start",
                            **U.ENERGY),
    "density_floor": dict(long_name="lowest density a particle can have, m W(0, h)",
                          **U.DENSITY),
    "dt": dict(long_name="time step of the batch", **U.TIME),
    "replica_dt": dict(long_name="time step the replica's results were run at (dt, or a fraction "
                       "of it after retries)", **U.TIME),
    "retries": dict(long_name="times the replica was run again alone at half the step after the "
                    "health check froze it (retry_unstable)", **U.DIMENSIONLESS),
}


#: The conventions every netCDF file of the package follows (global attribute Conventions).
CONVENTIONS = "CF-1.8"

#: The paper the model and its scenes follow (global attribute references).
REFERENCES = "Charles and Daivis, Smooth Particle Methods for Vapour Liquid Coexistence"

#: Verdict variables, written as CF flag variables: int8 codes indexing these names
#: (attributes flag_values, flag_meanings); `decode_dataset` gives the names back.
FLAGS = {"status": STATUS_VALUES, "vapour_status": VAPOUR_STATUS_VALUES}

#: The name of the time axis in the files. CF (4.4) takes a coordinate called "time" for a
#: time axis, whose units must be "<unit> since <date>"; the simulated time is a reduced
#: (dimensionless) number, so the files hold it as a plain coordinate under this name and
#: `decode_dataset` calls it ``time`` again.
FILE_TIME = "sample_time"

#: A string-valued axis X (``phase_quantity``) is written as the CF label variable
#: ``X_name`` (an auxiliary coordinate along dimension X; CF 6.1), since CF coordinate
#: variables are numeric.
LABEL_SUFFIX = "_name"


def encode_dataset(ds):
    """The CF-1.8 form in which a dataset of this schema is written; `decode_dataset` undoes it.

    - ``status`` / ``vapour_status`` (strings over (temperature, M, replica)) become int8 flag
      variables (`FLAGS`), lazily for dask-backed data;
    - a string-valued dimension coordinate X becomes the auxiliary label variable ``X_name``;
    - the dimension ``time`` is renamed `FILE_TIME`.

    The dtype and fill-value rules that apply to any file are `warpvdw.io`'s (it writes).
    Raises ValueError for a verdict that is not one of its names.
    """
    ds = ds.copy()
    for name, values in FLAGS.items():
        if name in ds.variables and ds[name].dtype.kind in "OUS":
            ds[name] = _flag_codes(ds[name], values, name)
    for name in [n for n in ds.dims if n in ds.coords and ds[n].dtype.kind in "OUS"]:
        label = ds[name].variable.to_base_variable()
        ds = ds.drop_vars(name).assign_coords(
            {name + LABEL_SUFFIX: xr.Variable((name,), np.asarray(label.values).astype(str),
                                              label.attrs)})
    if "time" in ds.dims and FILE_TIME not in ds.variables:
        ds = ds.rename({"time": FILE_TIME})
    return ds


def decode_dataset(ds):
    """A dataset as written by `encode_dataset` back in the schema's form (verdict names,
    string axes, ``time``); a file written before the encoding existed passes unchanged."""
    ds = ds.copy()
    for name in FLAGS:
        if name in ds.variables and ds[name].dtype.kind in "iu" and \
                "flag_meanings" in ds[name].attrs:
            ds[name] = _flag_names(ds[name])
    for name in [n for n in ds.coords if n.endswith(LABEL_SUFFIX)]:
        axis = name[:-len(LABEL_SUFFIX)]
        if ds[name].dims == (axis,) and axis not in ds.variables:
            label = ds[name]
            ds = ds.drop_vars(name).assign_coords(
                {axis: xr.Variable((axis,), np.asarray(label.values).astype(str), label.attrs)})
    if FILE_TIME in ds.dims and "time" not in ds.variables:
        ds = ds.rename({FILE_TIME: "time"})
    return ds


def write_dataset(ds, path) -> Path:
    """Write a dataset of this schema to the netCDF file ``path`` in its CF-1.8 form
    (`encode_dataset`), atomically (`warpvdw.io.write_dataset_atomic`); `open_dataset` reads
    it back. Returns ``path``."""
    return write_dataset_atomic(encode_dataset(ds), path)


def open_dataset(path, chunks=None):
    """A netCDF file of this schema (a batch file, a scene's file, a consolidated sweep),
    decoded (`decode_dataset`). ``chunks`` as for `xarray.open_dataset` (None: not dask);
    closing the result closes the file."""
    raw = xr.open_dataset(path, chunks=chunks)
    ds = decode_dataset(raw)
    ds.set_close(raw.close)
    return ds


def _lookup(a, table: dict, dtype, name: str):
    """``a`` mapped element by element through ``table`` (a ValueError names what is not in it)."""
    a = np.asarray(a)
    out = np.empty(a.shape, dtype=dtype)
    for idx, v in np.ndenumerate(a):
        key = v.decode() if isinstance(v, bytes) else v
        if key not in table:
            raise ValueError(f"{name}: {key!r} is not one of {sorted(map(str, table))}")
        out[idx] = table[key]
    return out


def _mapped(var, table: dict, dtype, name: str, attrs: dict):
    """``var`` through `_lookup`, lazily when it is dask-backed, with ``attrs``."""
    data = var.data
    if hasattr(data, "map_blocks"):
        data = data.map_blocks(_lookup, table, dtype, name, dtype=dtype)
    else:
        data = _lookup(data, table, dtype, name)
    return xr.Variable(var.dims, data, attrs)


def _flag_codes(var, values: tuple, name: str):
    """String verdicts as an int8 CF flag variable over the names ``values``."""
    attrs = {**var.attrs, "flag_values": np.arange(len(values), dtype=np.int8),
             "flag_meanings": " ".join(values)}
    return _mapped(var, {v: i for i, v in enumerate(values)}, np.int8, name, attrs)


def _flag_names(var):
    """An integer CF flag variable as its names (object strings), by its own flag_meanings."""
    meanings = str(var.attrs["flag_meanings"]).split()
    codes = np.asarray(var.attrs.get("flag_values", np.arange(len(meanings)))).ravel()
    attrs = {k: v for k, v in var.attrs.items() if k != "flag_values"}
    table = {int(c): m for c, m in zip(codes, meanings)}
    return _mapped(var, table, object, var.name, attrs)


def config_hash(config: dict) -> str:
    """SHA-256 (first 16 hex digits) of a canonical JSON rendering of ``config``."""
    text = json.dumps(config, sort_keys=True, default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _json_default(obj):
    if isinstance(obj, (np.integer, np.floating)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return str(obj)


def git_commit() -> str:
    """The warpvdw commit the running code comes from, where that is really known, else
    "unknown" (the version then says what it is).

    - An install from a VCS URL: the commit its PEP 610 ``direct_url.json`` records.
    - An editable install, or code run from a source tree (e.g. ``PYTHONPATH``): ``git`` in
      that tree, and only when the tree is warpvdw's own checkout (its top level holds this
      package and a pyproject.toml naming warpvdw), with "-dirty" for uncommitted changes.
    - A wheel or a copy from a directory: "unknown". Never the commit of whatever git
      repository the package happens to be installed in."""
    here = Path(__file__).resolve().parent
    info = _direct_url()
    if info is not None and "vcs_info" in info:
        return str(info["vcs_info"].get("commit_id", "unknown"))
    if info is not None and not info.get("dir_info", {}).get("editable", False) and \
            _installed_here():
        return "unknown"          # copied at install time: the tree may have moved on since
    return _checkout_commit(here.parent)


def _direct_url() -> dict | None:
    from importlib import metadata

    try:
        text = metadata.distribution("warpvdw").read_text("direct_url.json")
    except metadata.PackageNotFoundError:
        return None
    try:
        return json.loads(text) if text else None
    except ValueError:
        return None


def _installed_here() -> bool:
    """Whether this module is the installed distribution's copy (not a tree on sys.path)."""
    from importlib import metadata

    try:
        dist = metadata.distribution("warpvdw")
        mine = Path(__file__).resolve()
        return any(Path(dist.locate_file(f)).resolve() == mine for f in dist.files or ())
    except Exception:
        return False


def _checkout_commit(root: Path) -> str:
    """HEAD of ``root`` if ``root`` is the top of warpvdw's own git checkout, else unknown."""
    try:
        pyproject = (root / "pyproject.toml").read_text()
    except OSError:
        return "unknown"
    if 'name = "warpvdw"' not in pyproject:
        return "unknown"
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=root,
                             capture_output=True, text=True, timeout=5)
        if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root.resolve():
            return "unknown"
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=5)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=5).stdout.strip()
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(device: str, config: dict, started: _dt.datetime) -> dict:
    """Global attributes: package and Warp versions, git commit, config hash, device, times,
    and the CF ones (Conventions, source, references, comment: the unit system)."""
    import warp as wp

    return {
        "warpvdw_version": __version__,
        "git_commit": git_commit(),
        "warp_version": wp.config.version,
        "device": device_description(device),
        "config_hash": config_hash(config),
        "config": json.dumps(config, sort_keys=True, default=_json_default),
        "start_time": started.isoformat(timespec="seconds"),
        "end_time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "Conventions": CONVENTIONS,
        "source": f"warpvdw {__version__} (NVIDIA Warp {wp.config.version})",
        "references": REFERENCES,
        "comment": U.SYSTEM,
    }


def now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


def history_line(what: str, earlier: str = "") -> str:
    """CF ``history``: ``earlier`` (the lines of the data it was made from, if any) and a
    line "<UTC time>: <what> (warpvdw <version>)"."""
    line = f"{now().isoformat(timespec='seconds')}: {what} (warpvdw {__version__})"
    return f"{earlier.rstrip()}\n{line}" if earlier.strip() else line
