"""The analysis of a sweep into files: CSV tables, derived.nc, figures, summary.txt and
report.md (`analyze`)."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import xarray as xr

from warpvdw import units as U
from warpvdw.analysis import figures as F
from warpvdw.analysis.critical import CriticalPointFit, critical_point_fits
from warpvdw.analysis.shift_with_M import (
                                           MIN_REPLICAS,
                                           PHASES,
                                           SIGNIFICANCE,
                                           beyond_errors,
                                           n_tested,
                                           paired_lazy,
                                           shift_with_M,
)
from warpvdw.analysis.tables import (
    PROVENANCE_ATTRS,
    _coexistence_lazy,
    _compute,
    _finish_coexistence,
    _finish_histogram,
    _finish_interface,
    _finish_thermal,
    _histogram_lazy,
    _interface_lazy,
    _thermal_lazy,
    exact_critical_point,
    histogram_peaks,
)
from warpvdw.io import write_dataset_atomic
from warpvdw.scenes.coexistence import (
    STATUS_VALUES,
    VAPOUR_RESOLUTION,
    VAPOUR_STATUS_VALUES,
)
from warpvdw.schema import CONVENTIONS, REFERENCES, history_line


def format_estimate(v, e=None, digits: int = 4, missing: str = "–") -> str:
    """'v ± e' with ``digits`` significant digits for v and 2 for e; ``missing`` for NaN/None.
    Shared by the analysis, validation and accuracy reports."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v) if v is not None else missing
    if not np.isfinite(v):
        return missing
    s = f"{v:.{digits}g}"
    if e is not None:
        try:
            e = float(e)
        except (TypeError, ValueError):
            e = math.nan
        if np.isfinite(e):
            s += f" ± {e:.2g}"
    return s


_fmt = format_estimate


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _nc_attr(v):
    if v is None:
        return "none"
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (int, float, str)):
        return v
    if isinstance(v, np.ndarray):
        return v
    return str(v)


def _sanitize_attrs(obj):
    obj.attrs = {k: _nc_attr(v) for k, v in obj.attrs.items()}
    for name in obj.variables:
        obj[name].attrs = {k: _nc_attr(v) for k, v in obj[name].attrs.items()}
    return obj


def write_csv(obj: xr.Dataset, path: str) -> str:
    """``obj`` as one CSV row per coordinate combination (its attributes are not kept); returns
    ``path``."""
    df = obj.to_dataframe()
    df.to_csv(path)
    return path


def analyze(ds: xr.Dataset, out_dir: str | os.PathLike, *, fit_beta: bool = False,
            T_min: float | None = None, tail_fraction: float = 0.5,
            figures: bool = True) -> dict[str, str]:
    """Full analysis of a (possibly partial, possibly dask-backed) sweep.

    One pass over the data computes all replica/time reductions; then writes into
    ``out_dir`` (created):

    - ``coexistence.csv``: :func:`coexistence_table` flattened over (temperature, M).
    - ``critical_point.csv``: one row per M and one pooled row ("all"),
      :func:`estimate_critical_point` with beta fixed at 1/2 and, if ``fit_beta``, free.
    - ``interface.csv`` and ``interface_fit.csv`` (slab scenes only): :func:`interface_table`
      and its per-temperature power-law fit.
    - ``thermal.csv``: :func:`thermal_summary` (if time series are present).
    - ``shift_with_M.csv`` (several M only): `warpvdw.analysis.shift_with_M`, whether M moves
      the bulk densities beyond their errors.
    - ``derived.nc``: all of the above plus the replica-mean histograms and their peaks, the
      critical point fits as attributes.
    - ``phase_diagram.png``, ``density_histograms.png``, ``interface_width.png``,
      ``surface_tension.png`` (the last two for slab scenes).
    - ``report.md``: a Markdown page embedding the figures and tables and listing pending,
      unstable and not-separated points.

    Returns a dict {name: path} of the files written.
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    paths: dict[str, str] = {}
    attrs = dict(ds.attrs)
    products = _reduce(ds, tail_fraction, T_min, fit_beta)
    _write_tables(products, out_dir, paths)
    _write_derived(products, attrs, out_dir, paths)
    figs = _write_figures(products, out_dir, paths) if figures else {}
    # the summary (printed by `warpvdw analyze`) and the report
    sp = os.path.join(out_dir, "summary.txt")
    with open(sp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(summary_lines(products.table, products.fits, products.shifts)) + "\n")
    paths["summary_txt"] = sp
    rp = os.path.join(out_dir, "report.md")
    with open(rp, "w", encoding="utf-8") as fh:
        fh.write(_report(ds, products, figs, paths, out_dir))
    paths["report_md"] = rp
    return paths


@dataclasses.dataclass
class _Products:
    """The small computed products of one pass over a sweep: the coexistence table, the
    replica-mean histograms, the interface and thermal tables (None where the sweep has no
    such variables), the critical-point fits, the one drawn or refused on the figure, and the
    shift of the bulk densities with M (None for one M)."""

    table: xr.Dataset
    hist: xr.Dataset | None
    itab: xr.Dataset | None
    therm: xr.Dataset | None
    fits: list
    main_fit: object
    shifts: xr.Dataset | None = None


def _reduce(ds: xr.Dataset, tail_fraction: float, T_min, fit_beta: bool) -> _Products:
    attrs = dict(ds.attrs)
    lazy = [_coexistence_lazy(ds), _histogram_lazy(ds) if "density_histogram" in ds else None,
            _interface_lazy(ds), _thermal_lazy(ds, tail_fraction), paired_lazy(ds)]
    table, hist, itab, therm, pairs = _compute(*lazy)   # one pass over a dask-backed sweep
    table = _finish_coexistence(table, attrs)
    hist = _finish_histogram(hist, ds) if hist is not None else None
    itab = _finish_interface(itab, attrs) if itab is not None else None
    therm = _finish_thermal(therm) if therm is not None else None
    shifts = shift_with_M(ds, sums=pairs) if pairs is not None else None
    fits = critical_point_fits(table, T_min=T_min, shifts=shifts)
    if fit_beta:
        fits += critical_point_fits(table, T_min=T_min, fit_beta=True, shifts=shifts)
    return _Products(table, hist, itab, therm, fits, _main_fit(fits), shifts)


def _main_fit(fits: list):
    """The fit the phase diagram draws or whose refusal it writes: the pooled one (beta
    fixed), or when that is refused the first per-M fit that succeeded."""
    pooled = [f for f in fits if f.M is None and not f.beta_free]
    main_fit = pooled[0] if pooled else (fits[0] if fits else None)
    if main_fit is not None and not main_fit.success:
        ok = [f for f in fits if f.success and not f.beta_free]
        main_fit = ok[0] if ok else main_fit
    return main_fit


#: Variables of the coexistence table that are one number for the whole sweep (a CSV row
#: repeats them).
_SCALARS = ("density_floor",)


def read_tables(report_dir) -> _Products:
    """The products of `analyze` read back from the CSV tables it wrote in ``report_dir``:
    ``coexistence.csv``, ``critical_point.csv`` and, where present, ``interface.csv`` with
    ``interface_fit.csv``. Their numbers are those `analyze` computed (the units are not in
    a CSV); the histograms and the thermal summary are None (no CSV holds the histograms:
    they are in derived.nc)."""
    import pandas as pd

    def grid(name):
        path = os.path.join(report_dir, name)
        df = pd.read_csv(path)
        missing = [c for c in ("temperature", "M") if c not in df]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)}; allowed: a table that "
                             "`warpvdw analyze` wrote, over temperature and M")
        return xr.Dataset.from_dataframe(df.set_index(["temperature", "M"]))

    table = grid("coexistence.csv")
    for name in _SCALARS:
        if name in table and np.unique(table[name].values).size == 1:
            table[name] = table[name].values.flat[0]
    fits_csv = pd.read_csv(os.path.join(report_dir, "critical_point.csv"), dtype=str,
                           keep_default_na=False)
    fits = [CriticalPointFit.from_dict(row) for row in fits_csv.to_dict("records")]
    itab = None
    if os.path.exists(os.path.join(report_dir, "interface.csv")):
        itab = grid("interface.csv")
        fit_df = pd.read_csv(os.path.join(report_dir, "interface_fit.csv")).set_index("temperature")
        pooled = [k for k in fit_df if k.startswith("width_exponent_pooled") or
                  k == "width_exponent_theory"]
        itab.attrs = {k: float(fit_df[k].iloc[0]) for k in pooled}
        itab = itab.merge(xr.Dataset.from_dataframe(fit_df.drop(columns=pooled)))
    return _Products(table, None, itab, None, fits, _main_fit(fits))


def redraw_figures(report_dir) -> dict[str, str]:
    """Draw the figures of a report again from its CSV tables (`read_tables`), without the
    sweep: the phase diagram, and for a slab sweep the interface width and the surface
    tension (the density histograms need derived.nc or the sweep: not redrawn). Returns
    {name: path} of the figures written."""
    report_dir = os.fspath(report_dir)
    paths: dict[str, str] = {}
    _write_figures(read_tables(report_dir), report_dir, paths)
    return paths


def _write_tables(p: _Products, out_dir: str, paths: dict) -> None:
    import pandas as pd

    paths["coexistence_csv"] = write_csv(p.table, os.path.join(out_dir, "coexistence.csv"))
    cp_path = os.path.join(out_dir, "critical_point.csv")
    pd.DataFrame([f.to_dict() for f in p.fits]).to_csv(cp_path, index=False)
    paths["critical_point_csv"] = cp_path
    if p.itab is not None:
        itab = p.itab
        main_vars = [v for v in itab.data_vars if set(itab[v].dims) == {"temperature", "M"}]
        fit_vars = [v for v in itab.data_vars if itab[v].dims == ("temperature",)]
        paths["interface_csv"] = write_csv(itab[main_vars], os.path.join(out_dir, "interface.csv"))
        df = itab[fit_vars].to_dataframe()
        for k in ("width_exponent_pooled", "width_exponent_pooled_err", "width_exponent_theory"):
            df[k] = itab.attrs.get(k, math.nan)
        fp = os.path.join(out_dir, "interface_fit.csv")
        df.to_csv(fp)
        paths["interface_fit_csv"] = fp
    if p.therm is not None:
        paths["thermal_csv"] = write_csv(p.therm, os.path.join(out_dir, "thermal.csv"))
    if p.shifts is not None:
        paths["shift_with_M_csv"] = write_csv(p.shifts, os.path.join(out_dir, "shift_with_M.csv"))


def _write_derived(p: _Products, attrs: dict, out_dir: str, paths: dict) -> None:
    """derived.nc (CF-1.8, written atomically): every table of ``p`` on the (temperature, M
    [, density_bin]) grid, the critical-point fits and the width exponents as attributes."""
    parts = [p.table]
    if p.hist is not None:
        parts += [p.hist, histogram_peaks(p.hist)]
    if p.itab is not None:
        itab = p.itab.copy()
        itab.attrs = {}      # the fit's attributes are set below (variables keep theirs)
        parts.append(itab)
    if p.therm is not None:
        parts.append(p.therm)
    if p.shifts is not None:
        parts.append(p.shifts)
    derived = xr.merge(parts, combine_attrs="drop_conflicts", compat="override")
    derived.attrs = {k: attrs[k] for k in PROVENANCE_ATTRS if k in attrs}
    derived.attrs.update(title="warpvdw sweep analysis: derived quantities",
                         Conventions=CONVENTIONS, references=REFERENCES, comment=U.SYSTEM,
                         history=history_line("warpvdw analyze", str(attrs.get("history", ""))))
    Tc_ex, rhoc_ex, pc_ex = exact_critical_point()
    derived.attrs.update(T_c_exact=Tc_ex, rho_c_exact=rhoc_ex, p_c_exact=pc_ex)
    for f in p.fits:
        tag = ("all" if f.M is None else f"M{f.M:g}") + ("_beta_free" if f.beta_free else "")
        for k in ("T_c", "T_c_err", "rho_c", "rho_c_err", "beta", "beta_err", "chi2_red"):
            derived.attrs[f"critical_fit_{tag}_{k}"] = float(getattr(f, k))
        derived.attrs[f"critical_fit_{tag}_success"] = int(f.success)
    if p.itab is not None:
        for k, v in p.itab.attrs.items():
            if k.startswith("width_exponent"):
                derived.attrs[k] = v
    if p.shifts is not None:
        for k, v in p.shifts.attrs.items():
            derived.attrs[f"shift_with_M_{k}"] = v
    _sanitize_attrs(derived)
    nc = os.path.join(out_dir, "derived.nc")
    write_dataset_atomic(derived, nc)
    paths["derived_nc"] = nc


def _write_figures(p: _Products, out_dir: str, paths: dict) -> dict[str, str]:
    figs = {"phase_diagram": os.path.join(out_dir, "phase_diagram.png")}
    fit = p.main_fit
    F.phase_diagram(p.table, fit=fit if (fit and fit.success) else None,
                    refused=fit.message if (fit and not fit.success) else None,
                    path=figs["phase_diagram"])
    if p.hist is not None:
        figs["density_histograms"] = os.path.join(out_dir, "density_histograms.png")
        F.density_histograms(p.hist, path=figs["density_histograms"])
    if p.itab is not None:
        figs["interface_width"] = os.path.join(out_dir, "interface_width.png")
        F.interface_width(p.itab, path=figs["interface_width"])
        if "surface_tension_sg" in p.itab:
            figs["surface_tension"] = os.path.join(out_dir, "surface_tension.png")
            F.surface_tension(p.itab, path=figs["surface_tension"])
    for k, v in figs.items():
        paths[k + "_png"] = v
    return figs


def _verdict_counts(table: xr.Dataset, T, M) -> tuple[str, str]:
    """('ok 3, no_plateau 1', 'ok 2, floor_limited 2') for one (T, M) point: the replicas by
    status and by vapour_status (unstable and pending replicas are in the first only)."""
    r = table.sel(temperature=T, M=M)
    liquid = [("ok", int(r.n_ok))] + [(st, int(r["n_" + st])) for st in STATUS_VALUES
                                      if st != "ok" and "n_" + st in r]
    vapour = [("ok", int(r.n_vapour_resolved))] + [
        (st, int(r["n_vapour_" + st])) for st in VAPOUR_STATUS_VALUES if "n_vapour_" + st in r]

    def text(items):
        return ", ".join(f"{name} {k}" for name, k in items if k) or "–"

    return text(liquid), text(vapour)


def summary_lines(table: xr.Dataset, fits, shifts: xr.Dataset | None = None) -> list[str]:
    """What a sweep gave, in a few lines: trusted points, what was not resolved, whether M
    moves the bulk densities (``shifts``, `shift_with_M`), the critical point or why it was
    refused."""
    n_pts = table.sizes["temperature"] * table.sizes["M"]
    liquid = int((table["n_ok"] > 0).sum())
    vapour = int((table["n_vapour_resolved"] > 0).sum())
    lines = [f"liquid density trusted at {liquid} of {n_pts} (T, M) points, vapour at {vapour}"]
    floor = float(table["density_floor"]) if "density_floor" in table else math.nan
    if "n_vapour_floor_limited" in table and int(table["n_vapour_floor_limited"].sum()):
        lines.append(f"vapour below {VAPOUR_RESOLUTION:g} x the density floor m W(0, h) = "
                     f"{floor:.4g} (not resolved) in {int(table['n_vapour_floor_limited'].sum())} "
                     "replicas: lighter particles, a longer h or adaptive_h resolve it")
    for st in STATUS_VALUES:
        if st != "ok" and "n_" + st in table and int(table["n_" + st].sum()):
            lines.append(f"{int(table['n_' + st].sum())} replicas {st}")
    lines += shift_summary_lines(shifts)
    for f in fits:
        if f.beta_free:
            continue
        who = "all M" if f.M is None else f"M = {f.M:g}"
        if f.success:
            lines.append(f"critical point ({who}): T_c = {format_estimate(f.T_c, f.T_c_err, 5)}, "
                         f"rho_c = {format_estimate(f.rho_c, f.rho_c_err, 5)} (exact "
                         f"{f.T_c_exact:.6g}, {f.rho_c_exact:.6g}); {f.model}")
        else:
            lines.append(f"critical point ({who}): {f.message}")
    return lines


def shift_summary_lines(shifts: xr.Dataset | None) -> list[str]:
    """One line per M against the reference, e.g. 'M = 1 against M = 0 (paired t ..., p < 0.05): the
    liquid beyond its errors at 3 of 10 tested T; the vapour beyond its errors at 1 of 4
    tested T, untested at 2 (< 2 replicas)'."""
    if shifts is None:
        return []
    ref = float(shifts.attrs["reference_M"])
    lines = []
    for M in shifts["M"].values:
        if float(M) == ref:
            continue
        parts = []
        for name, _, phase in PHASES:
            v = shifts[name + "_shift_verdict"].sel(M=M).values
            n = {k: int((v == k).sum()) for k in ("beyond_errors", "within_errors",
                                                   "too_few_replicas")}
            tested, untested = n["beyond_errors"] + n["within_errors"], n["too_few_replicas"]
            if tested:
                text = f"the {phase} beyond its errors at {n['beyond_errors']} of {tested} tested T"
                if untested:
                    text += f", untested at {untested} (< {MIN_REPLICAS} replicas)"
            elif untested:
                text = f"the {phase} untested (< {MIN_REPLICAS} replicas at {untested} T)"
            else:
                text = f"the {phase} resolved at both M at no T"
            parts.append(text)
        lines.append(f"M = {float(M):g} against M = {ref:g} ({shifts.attrs['test']}, p < "
                     f"{SIGNIFICANCE:g}): " + "; ".join(parts))
    k = n_tested(shifts)
    if k:
        moved = beyond_errors(shifts, family_wise=True)
        found = "; ".join(f"M = {m:g} moves the {phase} at T = {', '.join(f'{t:g}' for t in ts)}"
                          for m, phase, ts in moved) or "no shift beyond its errors"
        lines.append(f"family-wise over the {k} tested points (Bonferroni, p < "
                     f"{SIGNIFICANCE:g} / {k}): {found}")
    return lines


def _report(ds, p: "_Products", figs: dict, paths: dict, out_dir: str) -> str:
    """report.md: the provenance, the summary, and one section per product."""
    L: list[str] = []
    attrs = ds.attrs
    L.append("# warpvdw sweep analysis\n")
    L.append(_md_table(["attribute", "value"],
                       [[k, f"`{attrs.get(k, '–')}`"] for k in PROVENANCE_ATTRS]))
    dims = ", ".join(f"{k} = {v}" for k, v in ds.sizes.items())
    L.append(f"\nDimensions: {dims}.\n")
    L.append("## Summary\n")
    L += [f"- {line}" for line in summary_lines(p.table, p.fits, p.shifts)]
    L.append("")

    L += _report_verdicts(p.table)
    L += _report_coexistence(p.table, figs)
    L += shift_with_M_section(p.shifts)
    L += _report_critical(p.fits)
    L += _report_histograms(figs)
    L += _report_interface(p.itab, figs)
    L += _report_thermal(p.therm)
    L += _report_files(paths, out_dir)
    return "\n".join(L) + "\n"


def _report_verdicts(table) -> list[str]:
    """The verdict counts per (T, M)."""
    L: list[str] = []
    L.append("## Verdicts\n")
    L.append("A replica's liquid density is a result only when it is `ok`: separated, with a "
             "bulk plateau, stationary over the averaging window. The vapour is judged on its "
             f"own (`vapour_status`); `floor_limited` means below {VAPOUR_RESOLUTION:g} x the "
             "density floor m W(0, h), where a vapour particle has too few neighbours to be "
             "an SPH fluid. See docs/validation.md.\n")
    rows = []
    for T in table["temperature"].values:
        for M in table["M"].values:
            liq, vap = _verdict_counts(table, T, M)
            rows.append([_fmt(T), _fmt(M), liq, vap])
    L.append(_md_table(["T", "M", "replicas by status (liquid)", "vapour"], rows))
    L.append("")
    complete = "complete" if int(table.get("n_pending", xr.DataArray(0)).sum()) == 0 \
        else "**partial**"
    L.append(f"The sweep is {complete}.\n")
    return L


def _report_coexistence(table, figs) -> list[str]:
    """The trusted densities against the exact binodal."""
    L: list[str] = []
    Tc_ex, rhoc_ex, pc_ex = exact_critical_point()
    L.append("## Coexistence densities\n")
    L.append("Mean over the replicas whose phase is a result ± the quoted error: the larger "
             "of the standard error over replicas and the one from the replicas' own "
             "time-block errors (columns `_se`, `_se_time`, `_err` of "
             "[coexistence.csv](coexistence.csv)). – : no replica gave a result. Exact van der "
             f"Waals binodal from `warpvdw.eos` (T_c = {Tc_ex:.6g}, rho_c = {rhoc_ex:.6g}).\n")
    rows = []
    for T in table["temperature"].values:
        for M in table["M"].values:
            r = table.sel(temperature=T, M=M)
            rows.append([_fmt(T), _fmt(M), f"{int(r.n_ok)}/{int(r.n_replicas)}",
                         _fmt(r.rho_liquid, r.rho_liquid_err), _fmt(r.rho_liquid_exact),
                         _fmt(100 * r.rho_liquid_rel_error, 100 * r.rho_liquid_rel_error_err, 3),
                         f"{int(r.n_vapour_resolved)}/{int(r.n_replicas)}",
                         _fmt(r.rho_gas, r.rho_gas_err), _fmt(r.rho_gas_exact),
                         _fmt(100 * r.rho_gas_rel_error, 100 * r.rho_gas_rel_error_err, 3)])
    L.append(_md_table(["T", "M", "liquid ok", "rho_liquid", "exact", "liquid err %",
                        "vapour ok", "rho_gas", "exact", "gas err %"], rows))
    L.append("")
    if "density_floor" in table:
        L.append(f"Density floor m W(0, h) = {float(table['density_floor']):.4g}; a vapour "
                 f"counts from {VAPOUR_RESOLUTION * float(table['density_floor']):.4g} up.\n")
    if "phase_diagram" in figs:
        L.append("![phase diagram](phase_diagram.png)\n")
    return L


def shift_with_M_section(shifts) -> list[str]:
    """The shift of each bulk density with M against the reference M, and its verdict."""
    if shifts is None:
        return []
    ref = float(shifts.attrs["reference_M"])
    L = ["## Does M move the bulk densities?\n",
         f"Each M against M = {ref:g} at the same T, in % of the latter, ± its error "
         f"({shifts.attrs['test']}: replica k starts from the same configuration at every M); "
         f"`beyond_errors` where the two-sided p < {SIGNIFICANCE:g}, `too_few_replicas` where "
         f"fewer than {MIN_REPLICAS} replicas have the phase resolved at both M (no spread to "
         "test against), `not_resolved` where none has "
         "([shift_with_M.csv](shift_with_M.csv); `warpvdw.analysis.shift_with_M`). "
         f"Each row is its own test: of k rows about {SIGNIFICANCE:g} k are beyond by chance "
         "when M moves nothing; the summary's family-wise line (Bonferroni) is the statement "
         "about the table, and the one the pooled critical-point fit is refused on.\n"]
    rows = []
    for T in shifts["temperature"].values:
        for M in shifts["M"].values:
            if float(M) == ref:
                continue
            r = shifts.sel(temperature=T, M=M)
            row = [_fmt(T), _fmt(M)]
            for name, _, _ in PHASES:
                row += [_fmt(100 * r[name + "_shift_rel"], 100 * r[name + "_shift_rel_err"], 2),
                        _fmt(r[name + "_shift_p_value"], digits=2),
                        str(r[name + "_shift_verdict"].values)]
            rows.append(row)
    L.append(_md_table(["T", "M", "liquid shift %", "p", "liquid", "vapour shift %", "p",
                        "vapour"], rows))
    L.append("")
    return L


def _report_critical(fits) -> list[str]:
    """The critical-point fits, or their refusals."""
    L: list[str] = []
    Tc_ex, rhoc_ex, pc_ex = exact_critical_point()
    L.append("## Critical point\n")
    L.append("Joint weighted fit of the diameter and the order parameter of the temperatures "
             "where both phases are results, or a refusal with its reason "
             "([critical_point.csv](critical_point.csv)).\n")
    rows = []
    for f in fits:
        rows.append(["all" if f.M is None else _fmt(f.M), f.model,
                     _fmt(f.T_c, f.T_c_err, 5), _fmt(f.rho_c, f.rho_c_err, 5),
                     _fmt(f.beta, f.beta_err if f.beta_free else None),
                     _fmt(f.chi2_red, None, 3), str(f.n_temperatures),
                     _fmt(f.T_c_deviation_sigma, None, 2), f.message])
    L.append(_md_table(["M", "model", "T_c", "rho_c", "beta", "chi2/dof", "n_T",
                        "(T_c - exact)/sigma", "verdict"], rows))
    L.append(f"\nExact: T_c = {Tc_ex:.6g} (32/27), rho_c = {rhoc_ex:.6g}, p_c = {pc_ex:.6g}.\n")
    return L


def _report_histograms(figs) -> list[str]:
    """The histograms figure."""
    L: list[str] = []
    if "density_histograms" in figs:
        L.append("## Density histograms\n")
        L.append("Replica-mean normalised histograms of per-particle densities (status ok or "
                 "not_separated). Dotted lines: exact coexistence densities; dashed black: the "
                 "density floor m W(0, h).\n")
        L.append("![density histograms](density_histograms.png)\n")
    return L


def _report_interface(itab, figs) -> list[str]:
    """Interface widths and tensions against square-gradient theory (slab scenes)."""
    L: list[str] = []
    L.append("## Interface and surface tension\n")
    if itab is None:
        L.append("No interface variables in this sweep (not a slab scene); skipped.\n")
    else:
        a = itab.attrs
        L.append(f"Power law w = c M^p: pooled p = {_fmt(a.get('width_exponent_pooled'), a.get('width_exponent_pooled_err'))} "
                 f"(square-gradient theory p = 1/2). Tables: [interface.csv](interface.csv), "
                 f"[interface_fit.csv](interface_fit.csv).\n")
        rows = []
        for T in itab["temperature"].values:
            r = itab.sel(temperature=T)
            rows.append([_fmt(T), _fmt(r.width_exponent, r.width_exponent_err),
                         str(int(r.width_fit_n_M)), str(r.width_fit_status.values)])
        L.append(_md_table(["T", "p", "n_M", "fit"], rows))
        L.append("")
        rows = []
        for T in itab["temperature"].values:
            for M in itab["M"].values:
                r = itab.sel(temperature=T, M=M)
                meas = _fmt(r.surface_tension, r.surface_tension_se) if "surface_tension" in itab else "–"
                field = (_fmt(r.surface_tension_field, r.surface_tension_field_se)
                         if "surface_tension_field" in itab else "–")
                rows.append([_fmt(T), _fmt(M), _fmt(r.interface_width, r.interface_width_se),
                             meas, field, _fmt(r.surface_tension_sg, r.surface_tension_sg_se)])
        L.append(_md_table(["T", "M", "width w", "gamma (pair virial)", "gamma (SPH field)",
                            "gamma SG = M Δrho²/(3w)"], rows))
        L.append("")
        L.append("The pair-virial (Kirkwood-Buff) tension includes the non-local pull of the "
                 "cohesive kernel H, which the square-gradient expression (the M term alone) "
                 "leaves out, so the two are not expected to agree; the SPH-field tension is the "
                 "closer comparison for the M dependence (docs/validation.md).\n")
        if "interface_width" in figs:
            L.append("![interface width](interface_width.png)\n")
        if "surface_tension" in figs:
            L.append("![surface tension](surface_tension.png)\n")
    return L


def _report_thermal(therm) -> list[str]:
    """The thermostat and energy bookkeeping."""
    L: list[str] = []
    if therm is not None:
        L.append("## Thermostat and energy\n")
        rows = []
        for T in therm["temperature"].values:
            for M in therm["M"].values:
                r = therm.sel(temperature=T, M=M)
                rows.append([_fmt(T), _fmt(M), _fmt(r.mean_temperature_tail, r.mean_temperature_tail_se),
                             _fmt(100 * r.temperature_rel_deviation, None, 3),
                             _fmt(r.energy_drift_max, None, 3) if "energy_drift_max" in therm else "–"])
        L.append(_md_table(["T", "M", "<T> (tail)", "deviation %", "max rel. drift of E - W"], rows))
        L.append("")
    return L


def _report_files(paths, out_dir) -> list[str]:
    """Links to every file written."""
    L: list[str] = []
    L.append("## Files\n")
    for k, v in paths.items():
        rel = os.path.relpath(v, out_dir)
        L.append(f"- `{k}`: [{rel}]({rel})")
    L.append("- `report_md`: [report.md](report.md)")
    return L
