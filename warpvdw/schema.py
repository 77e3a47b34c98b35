"""Names, units and provenance of the output datasets (the contract of DESIGN.md).

Coordinates: ``temperature``, ``M``, ``replica``, ``density_bin`` (centres, CF bounds
``density_bin_bounds``) and ``time``. Per-replica variables over (temperature, M, replica):
``rho_liquid`` (NaN unless ``status`` is "ok"), ``rho_gas`` (NaN unless ``vapour_status`` is
"ok", i.e. ``vapour_resolved`` is 1), their errors ``rho_liquid_err`` / ``rho_gas_err``,
``status`` and ``vapour_status`` (the verdicts of `warpvdw.scenes.coexistence`), ``status_reason``,
``failure_step``, ``failure_reason``, ``seed``; the particle-histogram peaks
``rho_liquid_peak`` / ``rho_gas_peak`` (diagnostics); histograms over (..., density_bin); time
series over (..., time).
"""

import datetime as _dt
import hashlib
import json
import subprocess
from pathlib import Path

import numpy as np

from warpvdw import __version__
from warpvdw.engine.device import device_description
from warpvdw.scenes.coexistence import STATUS_VALUES, VAPOUR_STATUS_VALUES

UNITS = "reduced (a = 2, b = 0.5, k_b = 1, m = 1)"

ATTRS = {
    "temperature": dict(long_name="thermostat target temperature", units="reduced temperature k_b T"),
    "M": dict(long_name="gradient coefficient of the capillary tensor (eq. 3)", units=UNITS),
    "replica": dict(long_name="replica index within a grid point (seed = base seed + replica)"),
    "density_bin": dict(long_name="particle mass density (bin centre)", units="mass / volume",
                        bounds="density_bin_bounds"),
    "density_bin_bounds": dict(long_name="density bin edges", units="mass / volume"),
    "time": dict(long_name="simulated time since the start of production", units=UNITS),
    "density_histogram": dict(long_name="normalised distribution of particle densities "
                              "(sum of histogram x bin width = 1)", units="volume / mass"),
    "rho_liquid": dict(long_name="liquid coexistence density: mean SPH density field over the "
                       "bulk liquid, time mean over the averaging window (NaN unless status is ok)",
                       units="mass / volume"),
    "rho_liquid_err": dict(long_name="standard error of rho_liquid over time (autocorrelation-"
                           "corrected, within the replica)", units="mass / volume"),
    "rho_gas": dict(long_name="vapour coexistence density: mean SPH density field over the bulk "
                    "vapour, time mean over the averaging window (NaN unless vapour_status is ok)",
                    units="mass / volume"),
    "rho_gas_err": dict(long_name="standard error of rho_gas over time (autocorrelation-"
                        "corrected, within the replica)", units="mass / volume"),
    "rho_liquid_series": dict(long_name="bulk liquid density of the SPH field at each sample "
                              "(NaN where that sample has no liquid plateau)",
                              units="mass / volume"),
    "rho_gas_series": dict(long_name="bulk vapour density of the SPH field at each sample (NaN "
                           "where that sample has no vapour plateau)", units="mass / volume"),
    "phase_samples": dict(long_name="per-sample measurements of the SPH field the verdicts are "
                          "taken from (warpvdw.scenes.coexistence.SAMPLE_QUANTITIES; re-judge a window "
                          "with warpvdw.scenes.coexistence.judge_samples); densities and tilts in mass "
                          "/ volume, the width in length, flags and counts dimensionless"),
    "rho_liquid_peak": dict(long_name="liquid peak of the particle-density histogram "
                            "(diagnostic; not the coexistence estimate)", units="mass / volume"),
    "rho_gas_peak": dict(long_name="vapour peak of the particle-density histogram (diagnostic: "
                         "cannot fall below the density floor m W(0, h))", units="mass / volume"),
    "status": dict(long_name="replica verdict (separation, liquid plateau, equilibration; "
                   "see warpvdw.scenes.coexistence)", flag_meanings=" ".join(STATUS_VALUES)),
    "vapour_status": dict(long_name="verdict on the vapour phase (floor_limited: below "
                          "VAPOUR_RESOLUTION x density_floor)",
                          flag_meanings=" ".join(VAPOUR_STATUS_VALUES)),
    "vapour_resolved": dict(long_name="1 where the vapour density is a result "
                            "(vapour_status ok), else 0", flag_values=np.array([0, 1], np.int8),
                            flag_meanings="not_resolved resolved"),
    "status_reason": dict(long_name="why a replica's liquid or vapour is not a result"),
    "failure_step": dict(long_name="step at which an unstable replica was frozen (-1: none)"),
    "failure_reason": dict(long_name="why an unstable replica was frozen"),
    "seed": dict(long_name="random seed of the replica's initial condition"),
    "mean_temperature": dict(long_name="mass-weighted mean particle temperature", units="reduced"),
    "kinetic_energy": dict(long_name="kinetic energy sum m v^2 / 2", units="reduced energy"),
    "internal_energy": dict(long_name="internal energy sum m u", units="reduced energy"),
    "total_energy": dict(long_name="total energy (kinetic + internal + core potential)",
                         units="reduced energy"),
    "thermostat_work": dict(long_name="energy added by the thermostat since the start",
                            units="reduced energy"),
    "density_floor": dict(long_name="lowest density a particle can have, m W(0, h)",
                          units="mass / volume"),
    "dt": dict(long_name="time step of the batch", units=UNITS),
    "replica_dt": dict(long_name="time step the replica's results were run at (dt, or a fraction "
                       "of it after retries)", units=UNITS),
    "retries": dict(long_name="times the replica was run again alone at half the step after the "
                    "health check froze it (retry_unstable)", units="1"),
}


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
    """Global attributes: package and Warp versions, git commit, config hash, device, times."""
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
        "Conventions": "CF-1.8",
    }


def now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)
