"""Figures for warpvdw sweep analyses (matplotlib, Agg, no display).

Figures are built with :class:`matplotlib.figure.Figure` on an Agg canvas, never through
``pyplot``: nothing is shown, no global figure registry, backend or rcParams is touched, and
the functions are safe in headless workers.  Every function returns the Figure and, given
``path``, saves it there (format from the suffix, e.g. PNG, at `DPI`).

Inputs are the small computed products of :mod:`warpvdw.analysis`:
:func:`~warpvdw.analysis.coexistence_table` (temperature, M),
:func:`~warpvdw.analysis.mean_histogram` (temperature, M, density_bin) and
:func:`~warpvdw.analysis.interface_table` (temperature, M).

Conventions every figure of the package follows (the scene pictures of
`warpvdw.scenes.render`, the accuracy and cost studies too):

- Axis labels are `LABELS`: the quantity, its symbol and its dimension in the model's
  reduced units (a = 2, b = 0.5, k_B = 1, m = 1; `warpvdw.units`, the ``reduced_units`` the
  files carry), e.g. "temperature T (energy / k_B, reduced units)".
- Filled markers are results (with their quoted errors); open markers are what is not a
  result, the legend saying why (or, where a figure says so in its legend, a prediction).
- The exact van der Waals lines (binodal, spinodal, critical point; `warpvdw.eos`) are
  black and named in the legend.
- Legend entries come in the order the data are drawn: exact lines first, then the data by
  M, or top to bottom where series are stacked (`_top_to_bottom`), then the keys.
- Colours: `OKABE_ITO` for categories (M, runs, integrators), `ordered_colours` for ordered
  series (temperatures); both are colour-blind safe.  Text is at least `SMALL_FONT_SIZE`.
"""
from __future__ import annotations

import os
import re

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from warpvdw import units as U
from warpvdw.analysis import tables as A

__all__ = ["phase_diagram", "density_histograms", "interface_width", "surface_tension",
           "new_figure", "axis_label", "LABELS", "OKABE_ITO", "ordered_colours", "log_axes",
           "save", "DPI", "FONT_SIZE", "SMALL_FONT_SIZE"]

#: Resolution of saved figures (dots per inch).
DPI = 150
#: Axis labels and titles (points).
FONT_SIZE = 10
#: Legends, notes and annotations (points): 8 pt is 17 pixels at `DPI`.
SMALL_FONT_SIZE = 8
#: Okabe & Ito's colour-blind-safe palette ("Color Universal Design", 2008): blue, vermilion,
#: bluish green, reddish purple, orange, sky blue, yellow (black is kept for exact lines).
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442")
#: Grey of what is not a result (open markers) and of resolution limits.
NOT_A_RESULT = "0.35"

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def _math_units(dimension: str) -> str:
    """A `warpvdw.units` dimension in mathtext: "length^(d-1)" -> "length$^{d-1}$",
    "k_b" -> "$k_B$"."""
    text = re.sub(r"\^\(([^)]*)\)|\^(\w+)", lambda m: f"$^{{{m.group(1) or m.group(2)}}}$",
                  dimension)
    return text.replace("k_b", "$k_B$")


def axis_label(quantity: str, symbol: str | None, unit: dict) -> str:
    """The axis label of a quantity: "<quantity> $<symbol>$ (<dimension>, reduced units)".

    ``unit`` is a `warpvdw.units` attribute dict: its ``reduced_units`` (the dimension in the
    model's units) is the one the files write; a dimensionless one (`U.DIMENSIONLESS`) has no
    parenthesis. ``symbol`` is mathtext without the dollars, or None."""
    label = quantity + (f" ${symbol}$" if symbol else "")
    if "reduced_units" in unit:
        label += f" ({_math_units(unit['reduced_units'])}, reduced units)"
    return label


#: The axis label of each quantity the figures draw.
LABELS = {
    "temperature": axis_label("temperature", "T", U.TEMPERATURE),
    "density": axis_label("mass density", r"\rho", U.DENSITY),
    "particle_density": axis_label("particle mass density", r"\rho_i", U.DENSITY),
    "density_histogram": axis_label("probability density", r"p(\rho_i)", U.INVERSE_DENSITY),
    "M": axis_label("gradient coefficient", "M", U.GRADIENT_COEFFICIENT),
    "interface_width": axis_label("interface width", "w", U.LENGTH),
    "surface_tension": axis_label("surface tension", r"\gamma", U.SURFACE_TENSION),
    "x": axis_label("position", "x", U.LENGTH),
    "y": axis_label("position", "y", U.LENGTH),
}


def _two_lines(label: str) -> str:
    """An axis label with its unit on a second line (for a short axis)."""
    return label.replace(" (", "\n(", 1)


def new_figure(figsize=(6.0, 4.5), **kw) -> Figure:
    """A Figure on an Agg canvas (no pyplot, no display)."""
    fig = Figure(figsize=figsize, **kw)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path, dpi: int = DPI) -> Figure:
    """Save ``fig`` to ``path`` (its directory created; nothing when ``path`` is None) at
    ``dpi``; returns ``fig``."""
    if path is not None:
        d = os.path.dirname(os.fspath(path))
        if d:
            os.makedirs(d, exist_ok=True)
        fig.savefig(path, dpi=dpi)
    return fig



def ordered_colours(n: int) -> list:
    """``n`` colours of an ordered series (e.g. temperatures, low to high): viridis from
    dark purple to green (0 to 0.8; its light yellow end is hard to read on white)."""
    from matplotlib import colormaps

    cm = colormaps["viridis"]
    return [cm(x) for x in (np.linspace(0.0, 0.8, n) if n > 1 else [0.35])]



def log_axes(ax) -> None:
    """Log-log axes with ticks at 1, 2 and 5 per decade, written as plain numbers
    ("0.002", "20"), and a light grid."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
        axis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)


def _legend(ax, entries=None, **kw):
    """The legend of ``ax``: ``entries`` [(artist, label), ...] in that order, or the
    labelled artists of ``ax``; nothing when there are none. Text at `SMALL_FONT_SIZE`."""
    if entries is None:
        handles, labels = ax.get_legend_handles_labels()
    else:
        handles, labels = [h for h, _ in entries], [lab for _, lab in entries]
    if handles:
        ax.legend(handles, labels, fontsize=SMALL_FONT_SIZE, **kw)


def _key(label: str, **style) -> tuple:
    """A legend entry for a style that no single artist shows (a marker fill, a line)."""
    style.setdefault("ls", "")
    return Line2D([], [], **style), label


def _top_to_bottom(series: list) -> list:
    """``series`` [(artist, label, x values, y values), ...] as legend entries ordered as a
    reader sees the series stacked, highest first: by each series' y at one reference x,
    the largest x that most series have (interpolated in log-log, held at a series' ends;
    so a series that misses a point is still ranked where it lies)."""
    xs = [np.asarray(x, float) for _, _, x, _ in series]
    values, counts = np.unique(np.concatenate(xs) if xs else [], return_counts=True)
    if not values.size:
        return [(h, lab) for h, lab, _, _ in series]
    ref = values[counts == counts.max()].max()

    def height(s):
        x, y = np.asarray(s[2], float), np.asarray(s[3], float)
        order = np.argsort(x)
        x, y = x[order], y[order]
        if ref > 0 and np.all(x > 0) and np.all(y > 0):
            return -np.exp(np.interp(np.log(ref), np.log(x), np.log(y)))
        return -np.interp(ref, x, y)

    return [(h, lab) for h, lab, _, _ in sorted(series, key=height)]


def _exact_curves(T_lo: float, n: int = 200):
    """Exact binodal and spinodal as closed curves (rho, T) through the critical point."""
    Tc, rhoc, _ = A.exact_critical_point()
    T_lo = min(max(T_lo, 0.05 * Tc), 0.999 * Tc)
    u = np.linspace(np.sqrt(1.0 - T_lo / Tc), 1e-4, n)
    T = Tc * (1.0 - u ** 2)
    g, l = A.exact_binodal(T)
    slo, shi = A.exact_spinodal(T)

    def closed(lo, hi):
        x = np.concatenate([lo, [rhoc], hi[::-1]])
        y = np.concatenate([T, [Tc], T[::-1]])
        m = np.isfinite(x)
        return x[m], y[m]

    return closed(g, l), closed(slo, shi)


def exact_lines(ax, T_lo: float, *, show_spinodal: bool = True, colour="k") -> list:
    """Draw the exact van der Waals binodal (solid), spinodal (dashed) and critical point
    (star) down to ``T_lo``; returns their legend entries [(artist, label), ...]."""
    Tc, rhoc, _ = A.exact_critical_point()
    (bx, by), (sx, sy) = _exact_curves(T_lo)
    out = [(ax.plot(bx, by, "-", color=colour, lw=1.4)[0], "exact binodal (van der Waals)")]
    if show_spinodal and sx.size:
        out.append((ax.plot(sx, sy, "--", color=colour, lw=1.0)[0], "exact spinodal"))
    out.append((ax.plot([rhoc], [Tc], "*", color=colour, ms=11)[0],
                f"exact critical point ($\\rho_c$ = {rhoc:.4g}, $T_c$ = {Tc:.4g})"))
    for h, lab in out:
        h.set_label(lab)
    return out


def phase_diagram(table: xr.Dataset, fit=None, *, path=None, ax=None, T_lo: float | None = None,
                  show_spinodal: bool = True, title: str | None = None,
                  refused: str | None = None) -> Figure:
    """Temperature-density phase diagram (as the paper's figures 1 right and 5).

    Black: the exact van der Waals binodal (solid), spinodal (dashed) and critical point
    (star) from ``warpvdw.eos``.  Filled markers, one colour and shape per M: the trusted
    coexistence densities of ``table`` (:func:`warpvdw.analysis.coexistence_table`, dims
    temperature, M), liquid right of rho_c and vapour left, horizontal error bars = the
    quoted errors (``_err``).  Open grey markers: what is not a result, by reason, with the
    count of (T, M) points in the legend: "<" at the vapour resolution limit where the liquid
    is a result and the vapour is not, a diamond at the right edge at temperatures below
    T_c without a trusted liquid; grey vertical lines: the density floor m W(0, h) (dashed)
    and the resolution limit `VAPOUR_RESOLUTION` x floor (dotted).  ``fit`` (a successful
    :class:`~warpvdw.analysis.critical.CriticalPointFit`) adds the fitted critical point with
    its 1-sigma errors (a yellow star); ``refused`` (the reason of a refused fit) is written
    below the legend instead.  The legend (right of the axes) lists the exact lines, the data
    by M, what is not a result, the limits and the fit, in that order.
    """
    fig = ax.figure if ax is not None else new_figure(figsize=(9.0, 5.0))
    ax = ax if ax is not None else fig.add_subplot(111)
    Tc, rhoc, _ = A.exact_critical_point()
    Ts = np.asarray(table["temperature"].values, float)
    if T_lo is None:
        T_lo = (np.nanmin(Ts) - 0.05 * Tc) if Ts.size else 0.6 * Tc
    entries = exact_lines(ax, T_lo, show_spinodal=show_spinodal)
    entries.append(_key("filled: a result (± its quoted error)", color="k", marker="o",
                        mfc="k"))

    Ms = table["M"].values if "M" in table.dims else [None]
    for k, M in enumerate(Ms):
        sub = table.sel(M=M) if M is not None else table
        T = np.asarray(sub["temperature"].values, float)
        colour, marker = OKABE_ITO[k % len(OKABE_ITO)], _MARKERS[k % len(_MARKERS)]
        size = max(4.0, 9.0 - 2.0 * k)    # later M smaller: points at the same place all show
        label = f"M = {float(M):g}" if M is not None else "simulation"
        drawn, counts = None, []
        for ph, name in (("liquid", "liquid"), ("gas", "vapour")):
            x = np.asarray(sub[f"rho_{ph}"].values, float)
            err = sub[f"rho_{ph}_err"] if f"rho_{ph}_err" in sub else sub[f"rho_{ph}_se"]
            xe = np.asarray(err.values, float)
            m = np.isfinite(x)
            counts.append(f"{name} at {int(m.sum())} T")
            if not m.any():
                continue
            c = ax.errorbar(x[m], T[m], xerr=np.where(np.isfinite(xe[m]), xe[m], 0.0),
                            fmt=marker, color=colour, mfc=colour, ms=size, capsize=2,
                            label=f"{label}, {name}")
            drawn = drawn or c
        if drawn is not None:
            entries.append((drawn, f"{label}: " + ", ".join(counts)))
    entries += _mark_unresolved(ax, table, Tc)
    if fit is not None and getattr(fit, "success", False):
        c = ax.errorbar([fit.rho_c], [fit.T_c], xerr=[fit.rho_c_err], yerr=[fit.T_c_err],
                        fmt="*", color="k", mfc=OKABE_ITO[-1], mec="k", ms=12, capsize=3)
        entries.append((c, f"fitted critical point: $T_c$ = {fit.T_c:.4g} ± {fit.T_c_err:.2g}"))
    elif refused:
        why = refused[len("refused: "):] if refused.startswith("refused: ") else refused
        ax.text(1.02, 0.0, "critical-point fit refused:\n" + _wrap(why, 48),
                transform=ax.transAxes, fontsize=SMALL_FONT_SIZE, va="bottom", ha="left",
                color=NOT_A_RESULT)
    ax.set_xlabel(LABELS["density"], fontsize=FONT_SIZE)
    ax.set_ylabel(LABELS["temperature"], fontsize=FONT_SIZE)
    ax.set_title(title or "Liquid-vapour coexistence", fontsize=FONT_SIZE)
    _legend(ax, entries, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return save(fig, path)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _mark_unresolved(ax, table: xr.Dataset, Tc: float) -> list:
    """Floor lines and open markers for the (T, M) points without a trusted liquid or
    vapour; returns their legend entries [(artist, label), ...]."""
    entries = []
    floor = float(table["density_floor"]) if "density_floor" in table else np.nan
    T = np.asarray(table["temperature"].values, float)
    n_ok = np.asarray(table["n_ok"].transpose("temperature", ...).values).reshape(len(T), -1)
    n_vap = np.asarray(table["n_vapour_resolved"].transpose("temperature", ...).values).reshape(len(T), -1)
    below = (T < Tc)[:, None] & np.ones_like(n_ok, bool)
    limit = A.VAPOUR_RESOLUTION * floor
    unresolved = below & (n_ok > 0) & (n_vap == 0)
    if unresolved.any() and np.isfinite(floor):
        Ts = T[unresolved.any(axis=1)]
        h = ax.plot(np.full(Ts.shape, limit), Ts, "<", color=NOT_A_RESULT, mfc="none", ms=6)[0]
        entries.append((h, f"open: vapour not resolved (below the limit),\n"
                           f"{int(unresolved.sum())} (T, M) points"))
    no_liquid = below & (n_ok == 0)
    if no_liquid.any():
        Ts = T[no_liquid.any(axis=1)]
        h = ax.plot(np.full(Ts.shape, 0.98), Ts, "D", color=NOT_A_RESULT, mfc="none", ms=5,
                    transform=ax.get_yaxis_transform())[0]
        entries.append((h, f"open (right edge): no trusted liquid,\n"
                           f"{int(no_liquid.sum())} (T, M) points"))
    if np.isfinite(floor):
        entries.append((ax.axvline(floor, color=NOT_A_RESULT, ls="--", lw=0.9),
                        f"density floor m W(0, h) = {floor:.3g}"))
        entries.append((ax.axvline(limit, color=NOT_A_RESULT, ls=":", lw=1.1),
                        f"vapour resolution limit: {A.VAPOUR_RESOLUTION:g} x floor"))
    for h, lab in entries:
        h.set_label(lab)
    return entries


def density_histograms(hist, *, path=None, temperatures=None, logy: bool = False,
                       title: str | None = None) -> Figure:
    """Replica-mean density histograms, one panel per M, temperatures overlaid.

    ``hist`` is :func:`warpvdw.analysis.mean_histogram` output (``density_histogram_mean``
    of dims (temperature, M, density_bin)) or a raw sweep dataset (reduced here, lazily).
    Each temperature has its colour (`ordered_colours`, low to high); dotted vertical lines
    in that colour mark its exact coexistence densities for T < T_c; the dashed black line
    marks the density floor m W(0, h) if known.  One legend, right of the panels: the
    temperatures in order, then the line keys.  ``temperatures`` selects a subset; ``logy``
    uses a log probability axis.
    """
    if isinstance(hist, xr.Dataset) and "replica" in hist.dims:
        hist = A.mean_histogram(hist)
    h = hist["density_histogram_mean"]
    if "M" not in h.dims:
        h = h.expand_dims(M=[np.nan])
    if temperatures is not None:
        h = h.sel(temperature=list(temperatures), method="nearest")
    Ts = np.asarray(h["temperature"].values, float)
    Ms = h["M"].values
    nM = len(Ms)
    ncol = min(nM, 3)
    nrow = int(np.ceil(nM / ncol))
    fig = new_figure(figsize=(4.4 * ncol + 2.4, 3.6 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    cols = ordered_colours(len(Ts))
    gx, lx = A.exact_binodal(Ts)
    floor = hist["density_floor"] if "density_floor" in hist else None
    c = np.asarray(h["density_bin"].values, float)
    entries: dict[str, object] = {}
    for k, M in enumerate(Ms):
        ax = axes[k // ncol][k % ncol]
        for i, T in enumerate(Ts):
            y = np.asarray(h.isel(temperature=i, M=k).values, float)
            if np.isfinite(y).any():
                line = ax.plot(c, y, "-", color=cols[i], lw=1.2, label=f"T = {T:.4g}")[0]
                entries.setdefault(f"T = {T:.4g}", line)
            for x in (gx[i], lx[i]):
                if np.isfinite(x):
                    ax.axvline(x, color=cols[i], ls=":", lw=0.9)
        if floor is not None:
            f = floor
            if "M" in f.dims:
                f = f.isel(M=k)
            vals = np.unique(np.asarray(f.values, float).ravel())
            for v in vals[np.isfinite(vals)]:
                ax.axvline(v, color="k", ls="--", lw=1.0)
        if logy:
            ax.set_yscale("log")
        ax.set_title(f"M = {float(M):g}" if np.isfinite(float(M)) else "", fontsize=FONT_SIZE)
        ax.set_xlim(c[0] - 0.5 * (c[1] - c[0]) if c.size > 1 else None,
                    c[-1] + 0.5 * (c[-1] - c[-2]) if c.size > 1 else None)
        ax.set_xlabel(LABELS["particle_density"], fontsize=FONT_SIZE)
        ax.set_ylabel(_two_lines(LABELS["density_histogram"]), fontsize=FONT_SIZE)
    for k in range(nM, nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    keys = [_key("exact coexistence densities (dotted, colour of T)", color="k", ls=":")]
    if floor is not None:
        keys.append(_key("density floor m W(0, h)", color="k", ls="--"))
    handles = list(entries.values()) + [h for h, _ in keys]
    if handles:
        fig.legend(handles, list(entries) + [lab for _, lab in keys], loc="outside right upper",
                   fontsize=SMALL_FONT_SIZE)
    if title:
        fig.suptitle(title, fontsize=FONT_SIZE)
    return save(fig, path)


def interface_width(itable: xr.Dataset, *, path=None, ax=None, title: str | None = None) -> Figure:
    """Interface width w against M (log-log, as the paper's figure 6).

    Filled markers: replica means with standard errors, one colour per temperature;
    dashed: the fitted power law w = c M^p; dotted: the square-gradient theory
    w = c sqrt(M) (amplitude least-squares fitted at each temperature from >= 2 M; the
    power law needs >= 3 M, `warpvdw.analysis.tables.MIN_WIDTH_FIT_POINTS`).
    The legend lists the temperatures top to bottom as their points lie, then the keys of
    the lines drawn.  ``itable`` is
    :func:`warpvdw.analysis.interface_table`.
    """
    fig = ax.figure if ax is not None else new_figure(figsize=(8.5, 5.0))
    ax = ax if ax is not None else fig.add_subplot(111)
    Mv = np.asarray(itable["M"].values, float)
    Ts = np.asarray(itable["temperature"].values, float)
    cols = ordered_colours(len(Ts))
    pos = Mv[np.isfinite(Mv) & (Mv > 0)]
    mgrid = np.geomspace(pos.min(), pos.max(), 50) if pos.size else np.array([])
    series, lines = [], set()
    for i, T in enumerate(Ts):
        w = np.asarray(itable["interface_width"].isel(temperature=i).values, float)
        we = np.asarray(itable["interface_width_se"].isel(temperature=i).values, float)
        m = np.isfinite(w) & (w > 0) & (Mv > 0)
        if not m.any():
            continue
        lab = f"T = {T:.4g}"
        if "width_exponent" in itable:
            p = float(itable["width_exponent"].isel(temperature=i))
            pe = float(itable["width_exponent_err"].isel(temperature=i))
            if np.isfinite(p):
                lab += f": p = {p:.3f}" + (f" ± {pe:.2g}" if np.isfinite(pe) else "")
                c = float(itable["width_amplitude"].isel(temperature=i))
                ax.plot(mgrid, c * mgrid ** p, "--", color=cols[i], lw=1.0)
                lines.add("fit")
            cs = float(itable["width_amplitude_sqrt"].isel(temperature=i))
            if np.isfinite(cs):
                ax.plot(mgrid, cs * np.sqrt(mgrid), ":", color=cols[i], lw=1.2)
                lines.add("theory")
        mk = _MARKERS[i % len(_MARKERS)]
        h = ax.errorbar(Mv[m], w[m], yerr=np.where(np.isfinite(we[m]), we[m], 0.0), fmt=mk,
                        color=cols[i], mfc=cols[i], capsize=2, label=lab)
        series.append((h, lab, Mv[m], w[m]))
    if series:
        log_axes(ax)
    entries = _top_to_bottom(series)
    if "theory" in lines:
        entries.append(_key(r"square-gradient theory $w \propto \sqrt{M}$ (dotted)", color="k",
                            ls=":"))
    if "fit" in lines:
        entries.append(_key(r"fit $w = c M^p$ (dashed)", color="k", ls="--"))
    pp = itable.attrs.get("width_exponent_pooled")
    ttl = title or "Interface width against the gradient coefficient"
    if pp is not None and np.isfinite(pp):
        ttl += f"\npooled p = {pp:.3f} ± {itable.attrs.get('width_exponent_pooled_err', np.nan):.2g}" \
               " (theory 0.5)"
    ax.set_title(ttl, fontsize=FONT_SIZE)
    ax.set_xlabel(LABELS["M"], fontsize=FONT_SIZE)
    ax.set_ylabel(LABELS["interface_width"], fontsize=FONT_SIZE)
    _legend(ax, entries, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return save(fig, path)


def surface_tension(itable: xr.Dataset, *, path=None, ax=None, title: str | None = None) -> Figure:
    """Surface tension against M, one colour and marker shape per temperature: measured
    (pair virial, filled markers with standard errors) and the square-gradient prediction
    M (rho_l - rho_g)^2 / (3 w) from the measured profile (open markers joined by a line).
    The legend lists the temperatures top to bottom as their points lie, then the two
    marker keys."""
    fig = ax.figure if ax is not None else new_figure(figsize=(8.5, 5.0))
    ax = ax if ax is not None else fig.add_subplot(111)
    Mv = np.asarray(itable["M"].values, float)
    Ts = np.asarray(itable["temperature"].values, float)
    cols = ordered_colours(len(Ts))
    series, kinds = [], set()
    for i, T in enumerate(Ts):
        mk = _MARKERS[i % len(_MARKERS)]
        shown = []    # (artist, M, values): measured first, then the prediction
        for name, kind in (("surface_tension", "measured"), ("surface_tension_sg", "predicted")):
            if name not in itable:
                continue
            g = np.asarray(itable[name].isel(temperature=i).values, float)
            ge = np.asarray(itable[name + "_se"].isel(temperature=i).values, float)
            m = np.isfinite(g)
            if not m.any():
                continue
            style = (dict(fmt=mk, mfc=cols[i]) if kind == "measured" else
                     dict(fmt=mk + "-", mfc="none", lw=0.8))
            h = ax.errorbar(Mv[m], g[m], yerr=np.where(np.isfinite(ge[m]), ge[m], 0.0),
                            color=cols[i], capsize=2, label=f"T = {T:.4g}, {kind}", **style)
            shown.append((h, Mv[m], g[m]))
            kinds.add(kind)
        if shown:
            series.append((shown[0][0], f"T = {T:.4g}", *shown[0][1:]))
    entries = _top_to_bottom(series)
    if "measured" in kinds:
        entries.append(_key("filled: measured (pair virial)", color="k", marker="o", mfc="k"))
    if "predicted" in kinds:
        entries.append(_key(r"open, joined: square-gradient $M\,\Delta\rho^2/(3w)$",
                            color="k", marker="o", mfc="none", ls="-", lw=0.8))
    ax.set_xlabel(LABELS["M"], fontsize=FONT_SIZE)
    ax.set_ylabel(LABELS["surface_tension"], fontsize=FONT_SIZE)
    ax.set_title(title or r"Surface tension: measured and $M\,\Delta\rho^2/(3w)$",
                 fontsize=FONT_SIZE)
    _legend(ax, entries, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return save(fig, path)
