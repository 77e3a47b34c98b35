"""Analysis of warpvdw phase-diagram sweeps.

Every function here takes the sweep dataset described in the sweep schema (see
``analysis/README.md``): dimensions ``temperature`` (T), ``M`` (gradient coefficient),
``replica`` (R), ``density_bin`` (B) and ``time``; per-replica estimates ``rho_liquid``,
``rho_gas`` and ``status`` of shape (T, M, R); normalised ``density_histogram`` of shape
(T, M, R, B); optional slab-interface variables ``interface_width``, ``surface_tension``,
``rho_liquid_profile``, ``rho_gas_profile`` of shape (T, M, R); time series of shape
(T, M, R, time).

The dataset may be lazily loaded (dask-backed, e.g. from ``xr.open_mfdataset``), partial
(points with status ``"pending"`` are all NaN) and larger than memory.  Nothing here calls
``.load()``/``.values`` on a full-size variable: every reduction over ``replica`` (and
``time``) is built lazily and only the small reduced results, of shape (T, M) or (T, M, B),
are computed.

Units are the reduced units of the model (a = 2, b = 0.5, k_B = 1, m = 1; `warpvdw.units`):
temperature in energy / k_B, mass density in mass / length^d (d = 2 by default), the
gradient coefficient M in the units of the capillary pressure tensor (eq. 3), interface width
in length, surface tension in energy / length^(d-1); every derived variable copies its
source's ``units`` and ``reduced_units``.  The van der Waals reference (binodal, spinodal, critical point) is
``warpvdw.eos`` with its default parameters (a = 2, b = 0.5, k_B = 1).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr
from scipy.optimize import curve_fit

from warpvdw import eos
from warpvdw import units as U
from warpvdw.scenes.coexistence import (
    STATUS_VALUES,
    VAPOUR_RESOLUTION,
    VAPOUR_STATUS_VALUES,
)

__all__ = [
    "STATUS_VALUES",
    "coexistence_table",
    "exact_binodal",
    "exact_spinodal",
    "exact_critical_point",
    "mean_histogram",
    "histogram_peaks",
    "interface_table",
    "fit_interface_width",
    "thermal_summary",
]


REPLICA = "replica"
#: Unit attributes of a density and a temperature when the sweep's variables carry none.
DENSITY_UNITS_DEFAULT = U.DENSITY
TEMPERATURE_UNITS_DEFAULT = U.TEMPERATURE

#: Global attributes of the sweep dataset that are carried into derived products.
PROVENANCE_ATTRS = ("warpvdw_version", "git_commit", "config_hash", "warp_version",
                    "device", "scene")


# ----------------------------------------------------------------------------------------
# van der Waals reference (warpvdw.eos)
# ----------------------------------------------------------------------------------------

def exact_critical_point() -> tuple[float, float, float]:
    """Exact van der Waals critical point (T_c, rho_c, p_c) from ``warpvdw.eos``.

    For a = 2, b = 0.5, k_B = 1: T_c = 32/27 (reduced temperature), rho_c = 2/3 (mass
    density).
    """
    Tc, rhoc, pc = eos.critical_point()
    return float(Tc), float(rhoc), float(pc)


def _apply_below_tc(func, T, n_out):
    """Evaluate the vectorised ``func(T)`` for T < T_c only; NaN elsewhere.

    Returns ``n_out`` float arrays of the shape of ``T``.  Falls back to a per-element
    evaluation if ``func`` is not vectorised or fails on some element.
    """
    T = np.asarray(T, dtype=float)
    Tc = exact_critical_point()[0]
    out = [np.full(T.shape, np.nan) for _ in range(n_out)]
    mask = np.isfinite(T) & (T > 0) & (T < Tc)
    if not mask.any():
        return out
    try:
        res = func(T[mask])
        for o, r in zip(out, res):
            o[mask] = np.asarray(r, dtype=float)
    except Exception:  # per element, skipping points the EOS cannot solve
        for idx in zip(*np.nonzero(mask)):
            try:
                res = func(float(T[idx]))
                for o, r in zip(out, res):
                    o[idx] = float(np.asarray(r, dtype=float).reshape(-1)[0])
            except Exception:
                pass
    return out


def exact_binodal(T) -> tuple[np.ndarray, np.ndarray]:
    """Exact coexistence densities (rho_gas, rho_liquid) at temperatures ``T``.

    ``T`` is any array-like of reduced temperatures; the outputs have its shape and are NaN
    where T >= T_c.
    """
    def f(t):
        c = eos.coexistence(t)
        return c.rho_gas, c.rho_liquid
    g, l = _apply_below_tc(f, T, 2)
    return g, l


def exact_spinodal(T) -> tuple[np.ndarray, np.ndarray]:
    """Exact spinodal densities (rho_low, rho_high) at temperatures ``T`` (NaN for T >= T_c)."""
    def f(t):
        lo, hi = eos.spinodal(t)
        return lo, hi
    lo, hi = _apply_below_tc(f, T, 2)
    return lo, hi


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------

def _status_eq(status: xr.DataArray, value: str) -> xr.DataArray:
    """Lazy boolean ``status == value`` robust to str, bytes and object encodings."""
    kind = status.dtype.kind
    if kind == "S":
        return status == value.encode()
    if kind == "O":
        return (status == value) | (status == value.encode())
    return status == value


def _ok_mask(ds: xr.Dataset, *variables: str) -> xr.DataArray:
    """Lazy mask (T, M, R): status is "ok" and every named variable is finite."""
    if "status" in ds:
        mask = _status_eq(ds["status"], "ok")
    else:
        mask = None
    for v in variables:
        fin = np.isfinite(ds[v])
        mask = fin if mask is None else (mask & fin)
    return mask


def _mean_se(x: xr.DataArray, n: xr.DataArray, dim: str = REPLICA):
    """Lazy mean and standard error std(ddof=1)/sqrt(n) over ``dim`` of an already-masked
    array; the mean is NaN for n = 0 and the error NaN for n < 2."""
    mean = x.mean(dim, skipna=True).where(n >= 1)
    std = x.std(dim, ddof=1, skipna=True)
    se = (std / np.sqrt(n.where(n >= 2))).where(n >= 2)
    return mean, se


def _compute(*objs):
    """Compute xarray objects together (one pass over a dask-backed dataset)."""
    import dask

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return dask.compute(*objs)


def _density_units(ds: xr.Dataset) -> dict:
    """The unit attributes (`warpvdw.units.UNIT_KEYS`) of the sweep's densities."""
    for name in ("rho_liquid", "density_bin"):
        if name in ds.variables and "units" in ds[name].attrs:
            return U.unit_attrs(ds[name].attrs)
    return dict(DENSITY_UNITS_DEFAULT)


def _replica_dim(ds) -> str:
    return REPLICA


def _set(da: xr.DataArray, units: str | dict | None, long_name: str, **extra) -> xr.DataArray:
    """``da`` with only ``long_name``, its units (a CF unit string, or unit attributes as
    `warpvdw.units` gives them) and ``extra`` as attributes."""
    attrs = {"long_name": long_name}
    if isinstance(units, dict):
        attrs.update(units)
    elif units is not None:
        attrs["units"] = units
    attrs.update(extra)
    da.attrs = attrs
    return da


# ----------------------------------------------------------------------------------------
# 1. coexistence table
# ----------------------------------------------------------------------------------------

def phase_masks(ds: xr.Dataset) -> tuple[xr.DataArray, xr.DataArray]:
    """Lazy (T, M, R) masks of the replicas whose liquid / vapour density is a result: status
    (vapour_status) "ok" and a finite value. Files without ``vapour_status`` (written before
    the vapour verdict existed) count a vapour only above VAPOUR_RESOLUTION x the floor."""
    liquid = _ok_mask(ds, "rho_liquid")
    if "vapour_status" in ds:
        vapour = _status_eq(ds["vapour_status"], "ok") & np.isfinite(ds["rho_gas"])
    else:
        vapour = _ok_mask(ds, "rho_gas")
        if "density_floor" in ds:
            vapour = vapour & (ds["rho_gas"] >= VAPOUR_RESOLUTION * ds["density_floor"])
    return liquid, vapour


def _time_se(err: xr.DataArray, n: xr.DataArray, dim: str) -> xr.DataArray:
    """Error of a replica mean from the replicas' own (time-block) errors: sqrt(sum e^2) / n."""
    return (np.sqrt((err ** 2).sum(dim, skipna=True)) / n.where(n >= 1)).where(n >= 1)


def quoted_error(se: xr.DataArray, se_time: xr.DataArray) -> xr.DataArray:
    """The error a table quotes: the larger of the standard error over replicas (``se``,
    NaN for one replica) and the one from the replicas' own time-block errors (``se_time``)."""
    return xr.where(np.isfinite(se) & (se >= se_time.fillna(-1.0)), se, se_time)


def _coexistence_lazy(ds: xr.Dataset) -> xr.Dataset:
    """The lazy (not yet computed) part of :func:`coexistence_table`."""
    r = _replica_dim(ds)
    units = _density_units(ds)
    liquid_ok, vapour_ok = phase_masks(ds)
    both = liquid_ok & vapour_ok
    rl, rg = ds["rho_liquid"], ds["rho_gas"]
    el = ds["rho_liquid_err"] if "rho_liquid_err" in ds else xr.full_like(rl, np.nan)
    eg = ds["rho_gas_err"] if "rho_gas_err" in ds else xr.full_like(rg, np.nan)
    out = {}
    for name, x, err, mask, lname, who in (
        ("rho_liquid", rl, el, liquid_ok, "liquid coexistence density", "status ok"),
        ("rho_gas", rg, eg, vapour_ok, "vapour coexistence density", "vapour_status ok"),
        ("diameter", (rl + rg) / 2, np.sqrt(el ** 2 + eg ** 2) / 2, both,
         "coexistence diameter (rho_liquid + rho_gas) / 2", "both phases ok"),
        ("order_parameter", rl - rg, np.sqrt(el ** 2 + eg ** 2), both,
         "order parameter rho_liquid - rho_gas", "both phases ok"),
    ):
        n = mask.sum(r)
        m, se = _mean_se(x.where(mask), n, r)
        out[name] = _set(m, units, f"mean {lname} over the replicas with {who}")
        out[name + "_se"] = _set(se, units, f"standard error of the mean {lname} over replicas "
                                 "(std ddof=1 / sqrt(n); NaN for n < 2)")
        out[name + "_se_time"] = _set(_time_se(err.where(mask), n, r), units,
                                      f"standard error of the mean {lname} from the replicas' "
                                      "own time-block errors, sqrt(sum err^2) / n")
    out["n_ok"] = _set(liquid_ok.sum(r).astype("int32"), "1",
                       "replicas whose liquid density is a result (status ok)")
    out["n_vapour_resolved"] = _set(vapour_ok.sum(r).astype("int32"), "1",
                                    "replicas whose vapour density is a result (vapour_status ok)")
    out["n_both"] = _set(both.sum(r).astype("int32"), "1",
                         "replicas with both densities results (diameter, order parameter)")
    if "status" in ds:
        known = _status_eq(ds["status"], "ok")
        for st in STATUS_VALUES:
            if st in ("ok", "pending"):
                continue
            m = _status_eq(ds["status"], st)
            known = known | m
            out["n_" + st] = _set(m.sum(r).astype("int32"), "1",
                                  f"number of replicas with status '{st}'")
        # "pending", or no valid status at all (a point missing from a partial sweep)
        out["n_pending"] = _set((~known).sum(r).astype("int32"), "1",
                                "number of replicas with status 'pending' (or missing)")
    if "vapour_status" in ds:
        for st in VAPOUR_STATUS_VALUES:
            if st in ("ok", "unstable", "pending"):   # counted as n_vapour_resolved / above
                continue
            out["n_vapour_" + st] = _set(
                _status_eq(ds["vapour_status"], st).sum(r).astype("int32"), "1",
                f"number of replicas with vapour_status '{st}'")
    nrep = xr.zeros_like(liquid_ok.sum(r), dtype="int32") + ds.sizes[r]
    out["n_replicas"] = _set(nrep, "1", "number of replicas")
    table = xr.Dataset(out)
    if "density_floor" in ds:
        df = ds["density_floor"]
        if r not in df.dims:
            table["density_floor"] = df
    return table


def _finish_coexistence(table: xr.Dataset, ds_attrs: dict) -> xr.Dataset:
    units = U.unit_attrs(table["rho_liquid"].attrs, DENSITY_UNITS_DEFAULT)
    T = table["temperature"]
    g, l = exact_binodal(T.values)
    table["rho_gas_exact"] = _set(xr.DataArray(g, coords={"temperature": T}, dims=("temperature",)),
                                  units, "exact van der Waals binodal gas density (NaN for T >= T_c)")
    table["rho_liquid_exact"] = _set(xr.DataArray(l, coords={"temperature": T}, dims=("temperature",)),
                                     units, "exact van der Waals binodal liquid density "
                                     "(NaN for T >= T_c)")
    for name in ("rho_liquid", "rho_gas", "diameter", "order_parameter"):
        se, st = table[name + "_se"], table[name + "_se_time"]
        table[name + "_err"] = _set(quoted_error(se, st), units,
                                    f"quoted error of {name}: the larger of the standard "
                                    "error over replicas (_se) and the one from the replicas' "
                                    "time-block errors (_se_time)")
    for ph in ("liquid", "gas"):
        ex = table[f"rho_{ph}_exact"]
        table[f"rho_{ph}_rel_error"] = _set((table[f"rho_{ph}"] - ex) / ex, "1",
                                            f"relative deviation of the {ph} density from the "
                                            "exact binodal, (sim - exact) / exact")
        table[f"rho_{ph}_rel_error_err"] = _set(table[f"rho_{ph}_err"] / abs(ex), "1",
                                                f"quoted error of rho_{ph}_rel_error")
    Tc, rhoc, pc = exact_critical_point()
    table.attrs = {k: ds_attrs[k] for k in PROVENANCE_ATTRS if k in ds_attrs}
    table.attrs.update({
        "title": "warpvdw coexistence table",
        "T_c_exact": Tc, "rho_c_exact": rhoc, "p_c_exact": pc,
        "comment": "liquid: means over replicas with status 'ok'; vapour: over replicas with "
                   "vapour_status 'ok'; _se over replicas (std ddof=1 / sqrt(n)), _se_time from "
                   "the replicas' time-block errors, _err the larger of the two",
    })
    if "temperature" in table.coords and "units" not in table["temperature"].attrs:
        table["temperature"].attrs.update(**TEMPERATURE_UNITS_DEFAULT,
                                          long_name="thermostat target temperature")
    return table


def coexistence_table(ds: xr.Dataset) -> xr.Dataset:
    """Coexistence densities per (temperature, M), averaged over replicas.

    Parameters
    ----------
    ds : sweep dataset (may be dask-backed and partial) with ``rho_liquid``, ``rho_gas`` and
        ``status`` of shape (T, M, R).

    Returns
    -------
    xr.Dataset over (temperature, M), computed (numpy-backed, small), with

    - ``rho_liquid``: mean over the replicas with status "ok"; ``rho_gas``: over the replicas
      with vapour_status "ok" [mass density]; NaN where none.
    - ``*_se``: standard error over replicas, std(ddof=1)/sqrt(n), NaN for n < 2; ``*_se_time``:
      from the replicas' own time-block errors (``rho_liquid_err``), sqrt(sum err^2)/n;
      ``*_err``: the larger of the two (what the report, the figures and the fits use).
    - ``diameter``, ``order_parameter`` (+ errors): per-replica (rho_l + rho_g)/2 and
      rho_l - rho_g over the replicas with both phases "ok" (their errors include the l/g
      correlation).
    - ``n_ok``, ``n_vapour_resolved``, ``n_both``, ``n_<status>`` for every other status of
      `warpvdw.scenes.coexistence.STATUS_VALUES`, ``n_vapour_<status>`` for floor_limited,
      not_separated, no_plateau and not_equilibrated, ``n_replicas``.
    - ``rho_liquid_exact``, ``rho_gas_exact`` (temperature,): van der Waals binodal from
      ``warpvdw.eos``, NaN for T >= T_c.
    - ``rho_{liquid,gas}_rel_error`` (+ ``_se``): (sim - exact) / exact, dimensionless.
    - ``density_floor`` if the sweep has it.
    """
    (table,) = _compute(_coexistence_lazy(ds))
    return _finish_coexistence(table, dict(ds.attrs))


# ----------------------------------------------------------------------------------------
# 2. critical point: warpvdw.analysis.critical (re-exported here)
# ----------------------------------------------------------------------------------------

def _fill_sigma(sig: np.ndarray, scale: np.ndarray | None = None):
    """Replace missing/non-positive standard errors by the median of the others.

    Returns (sigma or None if no error is usable, bool weighted).
    """
    sig = np.asarray(sig, dtype=float).copy()
    good = np.isfinite(sig) & (sig > 0)
    if not good.any():
        return None, False
    if not good.all():
        if scale is not None:  # fill with the median relative error times the value
            rel = np.median(sig[good] / np.abs(scale[good]))
            sig[~good] = rel * np.abs(scale[~good])
            still = ~(np.isfinite(sig) & (sig > 0))
            sig[still] = np.median(sig[good])
        else:
            sig[~good] = np.median(sig[good])
    return sig, True


# ----------------------------------------------------------------------------------------
# density histograms
# ----------------------------------------------------------------------------------------

def _bin_widths(ds: xr.Dataset) -> xr.DataArray:
    """Widths (density_bin,) of the density bins, from the bounds if present."""
    b = ds["density_bin"]
    bname = b.attrs.get("bounds", "density_bin_bounds")
    if bname in ds.variables:
        bounds = ds[bname]
        nv = [dim for dim in bounds.dims if dim != "density_bin"][0]
        w = bounds.isel({nv: 1}) - bounds.isel({nv: 0})
        return abs(w).drop_vars([c for c in w.coords if c != "density_bin"])
    c = np.asarray(b.values, dtype=float)
    return xr.DataArray(np.abs(np.gradient(c)) if len(c) > 1 else np.ones_like(c),
                        coords={"density_bin": b}, dims=("density_bin",))


def _histogram_lazy(ds: xr.Dataset) -> xr.Dataset:
    r = _replica_dim(ds)
    h = ds["density_histogram"]
    finite = np.isfinite(h).all("density_bin")
    if "status" in ds:
        use = finite & (_status_eq(ds["status"], "ok") | _status_eq(ds["status"], "not_separated"))
    else:
        use = finite
    n = use.sum(r)
    mean = h.where(use).mean(r, skipna=True).where(n >= 1)
    out = xr.Dataset({
        "density_histogram_mean": _set(mean, U.unit_attrs(h.attrs, U.INVERSE_DENSITY),
                                       "replica-mean normalised probability density of "
                                       "per-particle densities (status ok or not_separated)"),
        "n_histograms": _set(n.astype("int32"), "1", "number of replica histograms averaged"),
    })
    return out


def mean_histogram(ds: xr.Dataset) -> xr.Dataset:
    """Replica-averaged density histograms.

    Averages ``density_histogram`` (T, M, R, B) over replicas whose status is "ok" or
    "not_separated" (pending and unstable replicas are excluded).  Returns a computed
    Dataset with ``density_histogram_mean`` (T, M, B) [1 / mass density, normalised so that
    sum(h * bin_width) = 1], ``n_histograms`` (T, M), ``density_bin_bounds`` and
    ``density_bin_width`` (B,), and ``density_floor`` if present.
    """
    (h,) = _compute(_histogram_lazy(ds))
    return _finish_histogram(h, ds)


def _finish_histogram(h: xr.Dataset, ds: xr.Dataset) -> xr.Dataset:
    h = h.copy()
    w = _bin_widths(ds)
    (w,) = _compute(w)
    h["density_bin_width"] = _set(w, _density_units(ds), "width of the density bin")
    bname = ds["density_bin"].attrs.get("bounds", "density_bin_bounds")
    if bname in ds.variables:
        (bnd,) = _compute(ds[bname])
        h[bname] = bnd
    if "density_floor" in ds and _replica_dim(ds) not in ds["density_floor"].dims:
        (df,) = _compute(ds["density_floor"])
        h["density_floor"] = df
    return h


def histogram_peaks(hist: xr.Dataset | xr.DataArray, rho_split: float | None = None) -> xr.Dataset:
    """Gas and liquid peak positions of (replica-mean) density histograms.

    ``hist`` is the output of :func:`mean_histogram` (or its ``density_histogram_mean``
    DataArray, dims (..., density_bin)).  The gas peak is the most probable bin below
    ``rho_split`` (default the exact critical density rho_c), the liquid peak the most
    probable bin above it.  Returns ``rho_gas_peak`` and ``rho_liquid_peak`` of shape (T, M)
    [mass density], NaN for empty histograms.  Crude (bin-centre resolution) and only
    meaningful below T_c; a cross-check of the slab/cluster estimates.
    """
    h = hist["density_histogram_mean"] if isinstance(hist, xr.Dataset) else hist
    if rho_split is None:
        rho_split = exact_critical_point()[1]
    c = np.asarray(h["density_bin"].values, dtype=float)
    vals = np.asarray(h.transpose(..., "density_bin").values, dtype=float)
    out = {}
    for name, sel in (("rho_gas_peak", c < rho_split), ("rho_liquid_peak", c >= rho_split)):
        part = np.where(sel, vals, -np.inf)
        part = np.where(np.isfinite(part), part, -np.inf)
        idx = np.argmax(part, axis=-1)
        peak = c[idx]
        empty = ~np.isfinite(np.take_along_axis(part, idx[..., None], -1)[..., 0]) | \
            (np.take_along_axis(part, idx[..., None], -1)[..., 0] <= 0)
        peak = np.where(empty, np.nan, peak)
        dims = [d for d in h.transpose(..., "density_bin").dims if d != "density_bin"]
        out[name] = _set(xr.DataArray(peak, dims=dims,
                                      coords={d: h[d] for d in dims if d in h.coords}),
                         U.unit_attrs(h["density_bin"].attrs, DENSITY_UNITS_DEFAULT),
                         f"density of the most probable bin {'below' if 'gas' in name else 'above'}"
                         f" rho = {rho_split:.6g}")
    return xr.Dataset(out)


# ----------------------------------------------------------------------------------------
# 3. interface vs square-gradient theory
# ----------------------------------------------------------------------------------------

def _interface_lazy(ds: xr.Dataset) -> xr.Dataset | None:
    if "interface_width" not in ds:
        return None
    r = _replica_dim(ds)
    units = _density_units(ds)
    wunits = U.unit_attrs(ds["interface_width"].attrs, U.LENGTH)
    valid = _ok_mask(ds, "interface_width")
    w = ds["interface_width"].where(valid)
    n = valid.sum(r)
    out = {}
    m, se = _mean_se(w, n, r)
    out["interface_width"] = _set(m, wunits, "mean tanh-profile interface width w "
                                  "(rho = (rl+rg)/2 - (rl-rg)/2 tanh((x-x0)/w), w = 2/kappa)")
    out["interface_width_se"] = _set(se, wunits, "standard error of the mean interface width")
    out["n_interface"] = _set(n.astype("int32"), "1", "number of replicas with a fitted interface")
    # profile densities: prefer the profile fit, else the coexistence estimates
    lname = "rho_liquid_profile" if "rho_liquid_profile" in ds else "rho_liquid"
    gname = "rho_gas_profile" if "rho_gas_profile" in ds else "rho_gas"
    dens_ok = valid & np.isfinite(ds[lname]) & np.isfinite(ds[gname])
    drho = (ds[lname] - ds[gname]).where(dens_ok)
    nd = dens_ok.sum(r)
    for name, x, ln in (("rho_liquid_profile", ds[lname].where(dens_ok), "liquid density of the profile"),
                        ("rho_gas_profile", ds[gname].where(dens_ok), "gas density of the profile")):
        mm, ee = _mean_se(x, nd, r)
        out[name] = _set(mm, units, f"mean {ln} (from {lname if 'liquid' in name else gname})")
        out[name + "_se"] = _set(ee, units, f"standard error of the mean {ln}")
    Mda = ds["M"].astype(float)
    gsg = (Mda * drho ** 2 / (3.0 * w)).where(dens_ok)
    m, se = _mean_se(gsg, nd, r)
    gunits = U.unit_attrs(ds["surface_tension"].attrs if "surface_tension" in ds else {},
                          U.SURFACE_TENSION)
    out["surface_tension_sg"] = _set(m, gunits, "square-gradient surface tension "
                                     "M (rho_l - rho_g)^2 / (3 w) from the measured profile, "
                                     "replica mean")
    out["surface_tension_sg_se"] = _set(se, gunits, "standard error of surface_tension_sg")
    # surface_tension: the mechanical (Kirkwood-Buff pair-virial) tension, which includes the
    # non-local pull of the cohesive kernel H; surface_tension_field: the tension of the SPH
    # pressure-tensor field, closer to the square-gradient (M) part alone
    for name, what in (("surface_tension", "measured (pair-virial, Kirkwood-Buff) surface tension"),
                       ("surface_tension_field", "surface tension of the SPH pressure-tensor field")):
        if name not in ds:
            continue
        vs = valid & np.isfinite(ds[name])
        ns = vs.sum(r)
        m, se = _mean_se(ds[name].where(vs), ns, r)
        out[name] = _set(m, gunits, f"mean {what}")
        out[name + "_se"] = _set(se, gunits, f"standard error of the mean {what}")
        out["n_" + name] = _set(ns.astype("int32"), "1", f"number of replicas with a {name}")
    return xr.Dataset(out)


def _finish_interface(it: xr.Dataset, ds_attrs: dict, fit: bool = True) -> xr.Dataset:
    if "surface_tension" in it:
        it["surface_tension_ratio"] = _set(it["surface_tension"] / it["surface_tension_sg"], "1",
                                           "measured (pair-virial) / square-gradient surface "
                                           "tension; > 1 by the non-local cohesive part")
    if "surface_tension_field" in it:
        it["surface_tension_field_ratio"] = _set(
            it["surface_tension_field"] / it["surface_tension_sg"], "1",
            "SPH-field / square-gradient surface tension")
    it.attrs = {k: ds_attrs[k] for k in PROVENANCE_ATTRS if k in ds_attrs}
    it.attrs["title"] = "warpvdw interface table (square-gradient theory comparison)"
    if fit:
        fitds = fit_interface_width(it)
        it = xr.merge([it, fitds], combine_attrs="override")
        it.attrs.update(fitds.attrs)
    return it


def interface_table(ds: xr.Dataset, *, fit: bool = True) -> xr.Dataset | None:
    """Interface widths and surface tensions vs (temperature, M) and square-gradient theory.

    Parameters
    ----------
    ds : sweep dataset with ``interface_width`` (T, M, R) [length] and optionally
        ``surface_tension`` (T, M, R), ``rho_liquid_profile``, ``rho_gas_profile``.
    fit : also fit w = c M^p (see :func:`fit_interface_width`).

    Returns
    -------
    None if the sweep has no ``interface_width`` (bulk scene).  Otherwise a computed Dataset
    over (temperature, M): replica means and standard errors (std ddof=1 / sqrt(n)) of
    ``interface_width``, ``surface_tension``, the profile densities, and of the
    square-gradient prediction ``surface_tension_sg`` = M (rho_l - rho_g)^2 / (3 w)
    (gamma = M int (drho/dz)^2 dz for the tanh profile) computed per replica from the
    measured width and profile densities; ``surface_tension_ratio`` = measured / predicted;
    plus the per-temperature power-law fit variables and pooled exponent attributes of
    :func:`fit_interface_width`.
    """
    lazy = _interface_lazy(ds)
    if lazy is None:
        return None
    (it,) = _compute(lazy)
    return _finish_interface(it, dict(ds.attrs), fit=fit)


def _powerlaw_fit(M, w, sw):
    """curve_fit of w = c M^p; returns (c, c_err, p, p_err, chi2_red, weighted)."""

    M, w = np.asarray(M, float), np.asarray(w, float)
    if len(M) < 2:
        return (math.nan,) * 5 + (False,)
    p1, lc = np.polyfit(np.log(M), np.log(w), 1)
    sigma, weighted = _fill_sigma(sw, scale=w)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            popt, pcov = curve_fit(lambda m, c, p: c * m ** p, M, w, p0=[math.exp(lc), p1],
                                   sigma=sigma, absolute_sigma=weighted, maxfev=20000)
    except Exception:  # pragma: no cover
        return math.exp(lc), math.nan, p1, math.nan, math.nan, False
    dof = len(M) - 2
    resid = w - popt[0] * M ** popt[1]
    chi2 = float(np.sum((resid / sigma) ** 2)) if weighted else float(np.sum(resid ** 2))
    chi2_red = chi2 / dof if dof > 0 else math.nan
    if dof <= 0:
        perr = [math.nan, math.nan]
    else:
        if weighted and chi2_red > 1:
            pcov = pcov * chi2_red
        perr = np.sqrt(np.clip(np.diag(pcov), 0, None))
    return float(popt[0]), float(perr[0]), float(popt[1]), float(perr[1]), chi2_red, weighted


def _pooled_width_exponent(pooled: list, exponents: np.ndarray, amplitudes: np.ndarray) -> dict:
    """One exponent p shared by all temperatures, a separate amplitude each (weighted
    least squares): the ``width_exponent_pooled*`` attributes of `fit_interface_width`.
    ``pooled``: (temperature index, M, w, sigma) per temperature with >= 2 points (refused,
    NaN, unless they leave a degree of freedom: more points than amplitudes + 1);
    ``exponents``, ``amplitudes``: the per-temperature fits, the starting point."""
    attrs = {"width_exponent_theory": 0.5,
             "width_exponent_pooled": math.nan, "width_exponent_pooled_err": math.nan,
             "width_exponent_pooled_chi2_red": math.nan, "width_exponent_pooled_n_points": 0}
    npts = sum(len(p[1]) for p in pooled)
    if pooled and npts > len(pooled) + 1:
        Ms = np.concatenate([p[1] for p in pooled])
        Ws = np.concatenate([p[2] for p in pooled])
        Ss = np.concatenate([p[3] for p in pooled])
        grp = np.concatenate([np.full(len(p[1]), k) for k, p in enumerate(pooled)])
        sigma, weighted = _fill_sigma(Ss, scale=Ws)
        K = len(pooled)
        p0 = [np.nanmedian(exponents[[p[0] for p in pooled]])] + \
            [amplitudes[p[0]] for p in pooled]
        p0 = [0.5 if not np.isfinite(v) else v for v in p0]

        def model(_x, p, *cs):
            return np.asarray(cs)[grp] * Ms ** p

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                popt, pcov = curve_fit(model, np.arange(len(Ws)), Ws, p0=p0, sigma=sigma,
                                       absolute_sigma=weighted, maxfev=20000)
            resid = Ws - model(None, *popt)
            chi2 = float(np.sum((resid / sigma) ** 2)) if weighted else float(np.sum(resid ** 2))
            dof = len(Ws) - (K + 1)
            chi2_red = chi2 / dof if dof > 0 else math.nan
            if weighted and dof > 0 and chi2_red > 1:
                pcov = pcov * chi2_red
            attrs.update(width_exponent_pooled=float(popt[0]),
                         width_exponent_pooled_err=float(np.sqrt(max(pcov[0, 0], 0.0))),
                         width_exponent_pooled_chi2_red=float(chi2_red),
                         width_exponent_pooled_n_points=int(len(Ws)))
        except Exception:  # pragma: no cover
            pass

    return attrs


#: M values with a measured width a power-law exponent needs: two fix c and p exactly, with no
#: degree of freedom left for an uncertainty, so a two-point "fit" is refused.
MIN_WIDTH_FIT_POINTS = 3


def fit_interface_width(itable: xr.Dataset, min_points: int = MIN_WIDTH_FIT_POINTS) -> xr.Dataset:
    """Fit the interface width to w = c M^p (square-gradient theory: p = 1/2).

    Parameters
    ----------
    itable : output of :func:`interface_table` (needs ``interface_width``, optionally
        ``interface_width_se``; dims temperature, M).
    min_points : M values with a finite width a temperature needs for the power-law fit
        (`MIN_WIDTH_FIT_POINTS`, at least 3: one degree of freedom for the uncertainty).

    Returns
    -------
    Dataset over temperature: ``width_exponent`` p and ``width_exponent_err`` (1 sigma),
    ``width_amplitude`` c (+ ``_err``), all NaN where the fit is refused, ``width_fit_status``
    ("ok" or why it was refused), ``width_amplitude_sqrt`` (the least-squares c of
    w = c sqrt(M), the theory line, from >= 2 M), ``width_fit_chi2_red`` and
    ``width_fit_n_M``.  Attributes: ``width_exponent_pooled`` (+ ``_err``), one exponent
    shared by all temperatures with a separate amplitude per temperature;
    ``width_exponent_theory`` = 0.5.  Fits use ``scipy.optimize.curve_fit`` weighted by the
    standard errors (covariance inflated by chi^2/dof when > 1).
    """
    w = itable["interface_width"].transpose("temperature", "M")
    sw = itable["interface_width_se"].transpose("temperature", "M") \
        if "interface_width_se" in itable else xr.full_like(w, np.nan)
    Mv = np.asarray(itable["M"].values, float)
    W, SW = np.asarray(w.values, float), np.asarray(sw.values, float)
    nT = W.shape[0]
    names = ("width_exponent", "width_exponent_err", "width_amplitude", "width_amplitude_err",
             "width_fit_chi2_red")
    res = {k: np.full(nT, np.nan) for k in names}
    res["width_amplitude_sqrt"] = np.full(nT, np.nan)
    nM = np.zeros(nT, dtype="int32")
    status = np.full(nT, "ok", dtype=object)
    if int(min_points) < MIN_WIDTH_FIT_POINTS:
        raise ValueError(f"min_points: got {min_points}; allowed: >= {MIN_WIDTH_FIT_POINTS} "
                         "(two points leave the exponent no uncertainty)")
    pooled = []  # (temperature index, M, w, sigma)
    for i in range(nT):
        m = np.isfinite(W[i]) & (W[i] > 0) & np.isfinite(Mv) & (Mv > 0)
        nM[i] = int(m.sum())
        if nM[i] < min_points:
            have = ", ".join(f"{x:g}" for x in Mv[m]) or "none"
            status[i] = (f"refused: the power law needs widths at >= {min_points} M, "
                         f"has {nM[i]} (M = {have})")
        if nM[i] < 2:       # the theory line's one amplitude needs a degree of freedom too
            continue
        sig, weighted = _fill_sigma(SW[i][m], scale=W[i][m])
        wt = 1.0 / sig ** 2 if weighted else np.ones(nM[i])
        x = np.sqrt(Mv[m])
        res["width_amplitude_sqrt"][i] = np.sum(wt * x * W[i][m]) / np.sum(wt * x * x)
        # the pooled fit (one p, an amplitude per temperature) keeps a degree of freedom from
        # two temperatures of 2 M each; `_pooled_width_exponent` refuses it without one
        pooled.append((i, Mv[m], W[i][m], SW[i][m]))
        if nM[i] < min_points:
            continue
        c, ce, p, pe, chi, _ = _powerlaw_fit(Mv[m], W[i][m], SW[i][m])
        res["width_amplitude"][i], res["width_amplitude_err"][i] = c, ce
        res["width_exponent"][i], res["width_exponent_err"][i] = p, pe
        res["width_fit_chi2_red"][i] = chi

    attrs = _pooled_width_exponent(pooled, res["width_exponent"], res["width_amplitude"])

    T = itable["temperature"]
    wunits = itable["interface_width"].attrs.get("reduced_units", "length")
    out = xr.Dataset(coords={"temperature": T})
    out["width_exponent"] = _set(xr.DataArray(res["width_exponent"], dims="temperature", coords={"temperature": T}), "1",
                                 "exponent p of the fit w = c M^p (square-gradient theory: 1/2)")
    out["width_exponent_err"] = _set(xr.DataArray(res["width_exponent_err"], dims="temperature", coords={"temperature": T}), "1",
                                     "1-sigma uncertainty of width_exponent")
    out["width_amplitude"] = _set(xr.DataArray(res["width_amplitude"], dims="temperature", coords={"temperature": T}), None,
                                  "amplitude c of the fit w = c M^p")
    out["width_amplitude_err"] = _set(xr.DataArray(res["width_amplitude_err"], dims="temperature", coords={"temperature": T}), None,
                                      "1-sigma uncertainty of width_amplitude")
    out["width_amplitude_sqrt"] = _set(xr.DataArray(res["width_amplitude_sqrt"], dims="temperature", coords={"temperature": T}), None,
                                       f"least-squares c of w = c sqrt(M) (theory line; w in {wunits})")
    out["width_fit_chi2_red"] = _set(xr.DataArray(res["width_fit_chi2_red"], dims="temperature", coords={"temperature": T}), "1",
                                     "reduced chi^2 of the power-law fit")
    out["width_fit_n_M"] = _set(xr.DataArray(nM, dims="temperature", coords={"temperature": T}), "1",
                                "M values with a finite width (the power-law fit needs >= 3)")
    out["width_fit_status"] = _set(xr.DataArray(status.astype(str), dims="temperature",
                                                coords={"temperature": T}), None,
                                   "ok, or why the power-law fit was refused")
    out.attrs = attrs
    return out


# ----------------------------------------------------------------------------------------
# equilibration / energy bookkeeping from the time series
# ----------------------------------------------------------------------------------------

def _thermal_lazy(ds: xr.Dataset, tail_fraction: float) -> xr.Dataset | None:
    if "time" not in ds.dims or "mean_temperature" not in ds:
        return None
    r = _replica_dim(ds)
    nt = ds.sizes["time"]
    start = min(int(nt * (1.0 - tail_fraction)), nt - 1)
    tail = ds.isel(time=slice(start, None))
    Tm = tail["mean_temperature"]
    out = {}
    per_rep = Tm.mean("time", skipna=True)
    n = np.isfinite(per_rep).sum(r)
    m, se = _mean_se(per_rep, n, r)
    tunits = U.unit_attrs(ds["temperature"].attrs, TEMPERATURE_UNITS_DEFAULT)
    out["mean_temperature_tail"] = _set(m, tunits, f"time average over the last {tail_fraction:g} "
                                        "of the run of the mean particle temperature, replica mean")
    out["mean_temperature_tail_se"] = _set(se, tunits, "standard error over replicas")
    out["n_time_series"] = _set(n.astype("int32"), "1", "replicas with a temperature time series")
    if "total_energy" in ds and "thermostat_work" in ds:
        # E - W_thermostat is conserved (thermostat work is cumulative, energy added)
        c = ds["total_energy"] - ds["thermostat_work"]
        c0 = c.isel(time=0, drop=True)
        scale = abs(ds["total_energy"]).max("time", skipna=True)
        drift = (abs(c - c0).max("time", skipna=True) / scale)
        drift = drift.where(np.isfinite(c0))
        out["energy_drift_max"] = _set(drift.max(r, skipna=True), "1",
                                       "max over replicas and time of |(E - W) - (E - W)(t0)| / "
                                       "max|E| (E total energy, W cumulative thermostat work)")
    return xr.Dataset(out)


def thermal_summary(ds: xr.Dataset, tail_fraction: float = 0.5) -> xr.Dataset | None:
    """Equilibration check from the time series, over (temperature, M).

    ``mean_temperature_tail`` (+ ``_se``): the mean particle temperature averaged over the
    last ``tail_fraction`` of the time series and over replicas [reduced temperature];
    ``temperature_rel_deviation`` = (that - target) / target; ``energy_drift_max``: the
    largest relative change of E_total - W_thermostat (conserved when the thermostat work
    is cumulative).  Returns None if the time series are absent.
    """
    lazy = _thermal_lazy(ds, tail_fraction)
    if lazy is None:
        return None
    (th,) = _compute(lazy)
    return _finish_thermal(th)


def _finish_thermal(th: xr.Dataset) -> xr.Dataset:
    th["temperature_rel_deviation"] = _set(
        (th["mean_temperature_tail"] - th["temperature"]) / th["temperature"], "1",
        "(mean_temperature_tail - target temperature) / target temperature")
    return th


# ----------------------------------------------------------------------------------------
# 4. analyze: tables, derived netCDF, figures, report
# ----------------------------------------------------------------------------------------


