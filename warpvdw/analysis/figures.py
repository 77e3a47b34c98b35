"""Figures for warpvdw sweep analyses (matplotlib, Agg, no display).

Figures are built with :class:`matplotlib.figure.Figure` on an Agg canvas, never through
``pyplot``: nothing is shown, no global figure registry or backend is touched, and the
functions are safe in headless workers.  Every function returns the Figure and, given
``path``, saves it there (format from the suffix, e.g. PNG).

Inputs are the small computed products of :mod:`warpvdw.analysis`:
:func:`~warpvdw.analysis.coexistence_table` (temperature, M),
:func:`~warpvdw.analysis.mean_histogram` (temperature, M, density_bin) and
:func:`~warpvdw.analysis.interface_table` (temperature, M).  Units are the reduced units of
the simulation (temperature k_B T/epsilon, mass density m/l^d).
"""
from __future__ import annotations

import os

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from warpvdw.analysis import tables as A

__all__ = ["phase_diagram", "density_histograms", "interface_width", "surface_tension",
           "new_figure"]

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def new_figure(figsize=(6.0, 4.5), **kw) -> Figure:
    """A Figure on an Agg canvas (no pyplot, no display)."""
    fig = Figure(figsize=figsize, **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path, dpi=150) -> Figure:
    if path is not None:
        d = os.path.dirname(os.fspath(path))
        if d:
            os.makedirs(d, exist_ok=True)
        fig.savefig(path, dpi=dpi)
    return fig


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


def phase_diagram(table: xr.Dataset, fit=None, *, path=None, ax=None, T_lo: float | None = None,
                  show_spinodal: bool = True, title: str | None = None,
                  refused: str | None = None) -> Figure:
    """Temperature-density phase diagram (as the paper's figures 1 right and 5).

    Exact van der Waals binodal (solid) and spinodal (dashed) from ``warpvdw.eos``, the
    exact critical point (star), and the trusted coexistence densities of ``table``
    (:func:`warpvdw.analysis.coexistence_table`, dims temperature, M): one marker per M,
    filled for the liquid, open for the vapour, horizontal error bars = the quoted errors.
    What is not a result is shown as such: the density floor m W(0, h) and the vapour
    resolution limit (vertical lines), grey "<" at the limit where the vapour was
    floor-limited, grey "x" on the right edge at temperatures below T_c without a trusted
    liquid; the legend counts them. ``fit`` (a successful
    :class:`~warpvdw.analysis.critical.CriticalPointFit`) adds the fitted critical point with its
    1-sigma errors; ``refused`` (the reason of a refused fit) is written in a corner instead.
    x: mass density, y: reduced temperature.
    """
    fig = ax.figure if ax is not None else new_figure()
    ax = ax if ax is not None else fig.add_subplot(111)
    Tc, rhoc, _ = A.exact_critical_point()
    Ts = np.asarray(table["temperature"].values, float)
    if T_lo is None:
        T_lo = (np.nanmin(Ts) - 0.05 * Tc) if Ts.size else 0.6 * Tc
    (bx, by), (sx, sy) = _exact_curves(T_lo)
    ax.plot(bx, by, "k-", lw=1.4, label="exact binodal")
    if show_spinodal and sx.size:
        ax.plot(sx, sy, "k--", lw=1.0, label="exact spinodal")
    ax.plot([rhoc], [Tc], "k*", ms=11, label=f"exact critical point ({Tc:.4g}, {rhoc:.3g})")

    Ms = table["M"].values if "M" in table.dims else [None]
    cmap = _colors(len(Ms))
    for k, M in enumerate(Ms):
        sub = table.sel(M=M) if M is not None else table
        T = np.asarray(sub["temperature"].values, float)
        lab = f"M = {float(M):g}" if M is not None else "simulation"
        for ph in ("liquid", "gas"):
            x = np.asarray(sub[f"rho_{ph}"].values, float)
            err = sub[f"rho_{ph}_err"] if f"rho_{ph}_err" in sub else sub[f"rho_{ph}_se"]
            xe = np.asarray(err.values, float)
            m = np.isfinite(x)
            if not m.any():
                continue
            name = "liquid" if ph == "liquid" else "vapour"
            ax.errorbar(x[m], T[m], xerr=np.where(np.isfinite(xe[m]), xe[m], 0.0),
                        fmt=_MARKERS[k % len(_MARKERS)], color=cmap[k], ms=5, capsize=2,
                        mfc="none" if ph == "gas" else cmap[k],
                        label=f"{lab}, {name} ({int(m.sum())} T)")
    _mark_unresolved(ax, table, Tc)
    if fit is not None and getattr(fit, "success", False):
        ax.errorbar([fit.rho_c], [fit.T_c], xerr=[fit.rho_c_err], yerr=[fit.T_c_err],
                    fmt="r*", ms=10, capsize=3,
                    label=f"fit: T_c = {fit.T_c:.4g} ± {fit.T_c_err:.2g}")
    elif refused:
        why = refused[len("refused: "):] if refused.startswith("refused: ") else refused
        ax.text(0.02, 0.98, "critical-point fit refused:\n" + _wrap(why, 38),
                transform=ax.transAxes, fontsize=6, va="top", ha="left", color="0.3")
    ax.set_xlabel(r"mass density $\rho$")
    ax.set_ylabel(r"temperature $k_B T/\epsilon$")
    ax.set_title(title or "Liquid-vapour coexistence")
    _legend(ax, fontsize=7, loc="lower center")
    fig.tight_layout()
    return _save(fig, path)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _mark_unresolved(ax, table: xr.Dataset, Tc: float) -> None:
    """Floor lines and markers for the (T, M) points without a trusted liquid or vapour."""
    floor = float(table["density_floor"]) if "density_floor" in table else np.nan
    if np.isfinite(floor):
        limit = A.VAPOUR_RESOLUTION * floor
        ax.axvline(floor, color="0.5", ls="--", lw=0.9, label=f"density floor m W(0, h) = {floor:.3g}")
        ax.axvline(limit, color="0.5", ls=":", lw=0.9,
                   label=f"vapour resolved above {A.VAPOUR_RESOLUTION:g} x floor")
    T = np.asarray(table["temperature"].values, float)
    n_ok = np.asarray(table["n_ok"].transpose("temperature", ...).values).reshape(len(T), -1)
    n_vap = np.asarray(table["n_vapour_resolved"].transpose("temperature", ...).values).reshape(len(T), -1)
    below = (T < Tc)[:, None] & np.ones_like(n_ok, bool)
    no_liquid = below & (n_ok == 0)
    if no_liquid.any():
        Ts = T[no_liquid.any(axis=1)]
        ax.plot(np.full(Ts.shape, ax.get_xlim()[1] * 0.98), Ts, "x", color="0.4", ms=6,
                label=f"no trusted liquid: {int(no_liquid.sum())} (T, M) points")
    unresolved = below & (n_ok > 0) & (n_vap == 0)
    if unresolved.any() and np.isfinite(floor):
        Ts = T[unresolved.any(axis=1)]
        ax.plot(np.full(Ts.shape, A.VAPOUR_RESOLUTION * floor), Ts, "<", color="0.4", ms=5,
                mfc="none", label=f"vapour not resolved: {int(unresolved.sum())} (T, M) points")


def _legend(ax, **kw):
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(**kw)


def _colors(n):
    from matplotlib import colormaps

    cm = colormaps["viridis"]
    return [cm(x) for x in (np.linspace(0.0, 0.9, n) if n > 1 else [0.2])]


def density_histograms(hist, *, path=None, temperatures=None, logy: bool = False,
                       title: str | None = None) -> Figure:
    """Replica-mean density histograms, one panel per M, temperatures overlaid.

    ``hist`` is :func:`warpvdw.analysis.mean_histogram` output (``density_histogram_mean``
    of dims (temperature, M, density_bin)) or a raw sweep dataset (reduced here, lazily).
    Dotted vertical lines (colour of their temperature) mark the exact coexistence densities
    for T < T_c; the dashed black line marks the density floor m W(0, h) if known.
    ``temperatures`` selects a subset; ``logy`` uses a log probability axis.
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
    fig = new_figure(figsize=(4.2 * ncol + 1.0, 3.3 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False, sharex=True)
    cols = _colors(len(Ts))
    gx, lx = A.exact_binodal(Ts)
    floor = hist["density_floor"] if "density_floor" in hist else None
    c = np.asarray(h["density_bin"].values, float)
    for k, M in enumerate(Ms):
        ax = axes[k // ncol][k % ncol]
        for i, T in enumerate(Ts):
            y = np.asarray(h.isel(temperature=i, M=k).values, float)
            if np.isfinite(y).any():
                ax.plot(c, y, "-", color=cols[i], lw=1.2, label=f"T = {T:.4g}")
            for x in (gx[i], lx[i]):
                if np.isfinite(x):
                    ax.axvline(x, color=cols[i], ls=":", lw=0.9)
        if floor is not None:
            f = floor
            if "M" in f.dims:
                f = f.isel(M=k)
            vals = np.unique(np.asarray(f.values, float).ravel())
            for j, v in enumerate(vals[np.isfinite(vals)]):
                ax.axvline(v, color="k", ls="--", lw=1.0,
                           label="density floor" if j == 0 else None)
        if logy:
            ax.set_yscale("log")
        ax.set_title(f"M = {float(M):g}" if np.isfinite(float(M)) else "")
        ax.set_xlabel(r"particle density $\rho_i$")
        ax.set_ylabel("probability density")
        if k == 0:
            _legend(ax, fontsize=6)
    for k in range(nM, nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def interface_width(itable: xr.Dataset, *, path=None, ax=None, title: str | None = None) -> Figure:
    """Interface width w against M (log-log, as the paper's figure 6).

    Points: replica means with standard errors per temperature; dashed: the fitted power law
    w = c M^p; dotted: the square-gradient theory w = c sqrt(M) (amplitude least-squares
    fitted at each temperature).  ``itable`` is :func:`warpvdw.analysis.interface_table`.
    """
    fig = ax.figure if ax is not None else new_figure()
    ax = ax if ax is not None else fig.add_subplot(111)
    Mv = np.asarray(itable["M"].values, float)
    Ts = np.asarray(itable["temperature"].values, float)
    cols = _colors(len(Ts))
    pos = Mv[np.isfinite(Mv) & (Mv > 0)]
    mgrid = np.geomspace(pos.min(), pos.max(), 50) if pos.size else np.array([])
    have = False
    for i, T in enumerate(Ts):
        w = np.asarray(itable["interface_width"].isel(temperature=i).values, float)
        we = np.asarray(itable["interface_width_se"].isel(temperature=i).values, float)
        m = np.isfinite(w) & (w > 0) & (Mv > 0)
        if not m.any():
            continue
        have = True
        lab = f"T = {T:.4g}"
        if "width_exponent" in itable:
            p = float(itable["width_exponent"].isel(temperature=i))
            pe = float(itable["width_exponent_err"].isel(temperature=i))
            if np.isfinite(p):
                lab += f": p = {p:.3f}" + (f" ± {pe:.2g}" if np.isfinite(pe) else "")
                c = float(itable["width_amplitude"].isel(temperature=i))
                ax.plot(mgrid, c * mgrid ** p, "--", color=cols[i], lw=1.0)
            cs = float(itable["width_amplitude_sqrt"].isel(temperature=i))
            if np.isfinite(cs):
                ax.plot(mgrid, cs * np.sqrt(mgrid), ":", color=cols[i], lw=1.2)
        ax.errorbar(Mv[m], w[m], yerr=np.where(np.isfinite(we[m]), we[m], 0.0),
                    fmt=_MARKERS[i % len(_MARKERS)], color=cols[i], capsize=2, label=lab)
    if have:
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.plot([], [], "k:", label=r"theory $w \propto \sqrt{M}$")
    ax.plot([], [], "k--", label=r"fit $w = c M^p$")
    pp = itable.attrs.get("width_exponent_pooled")
    ttl = title or "Interface width vs gradient coefficient"
    if pp is not None and np.isfinite(pp):
        ttl += f"\npooled p = {pp:.3f} ± {itable.attrs.get('width_exponent_pooled_err', np.nan):.2g}" \
               " (theory 0.5)"
    ax.set_title(ttl, fontsize=10)
    ax.set_xlabel("gradient coefficient M")
    ax.set_ylabel("interface width w")
    _legend(ax, fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def surface_tension(itable: xr.Dataset, *, path=None, ax=None, title: str | None = None) -> Figure:
    """Measured surface tension (filled, error bars) and the square-gradient prediction
    M (rho_l - rho_g)^2 / (3 w) from the measured profile (open, lines) against M."""
    fig = ax.figure if ax is not None else new_figure()
    ax = ax if ax is not None else fig.add_subplot(111)
    Mv = np.asarray(itable["M"].values, float)
    Ts = np.asarray(itable["temperature"].values, float)
    cols = _colors(len(Ts))
    for i, T in enumerate(Ts):
        mk = _MARKERS[i % len(_MARKERS)]
        g = np.asarray(itable["surface_tension_sg"].isel(temperature=i).values, float)
        ge = np.asarray(itable["surface_tension_sg_se"].isel(temperature=i).values, float)
        m = np.isfinite(g)
        if m.any():
            ax.errorbar(Mv[m], g[m], yerr=np.where(np.isfinite(ge[m]), ge[m], 0.0), fmt=mk + "-",
                        mfc="none", color=cols[i], capsize=2, lw=0.8,
                        label=f"T = {T:.4g} square-gradient")
        if "surface_tension" in itable:
            g = np.asarray(itable["surface_tension"].isel(temperature=i).values, float)
            ge = np.asarray(itable["surface_tension_se"].isel(temperature=i).values, float)
            m = np.isfinite(g)
            if m.any():
                ax.errorbar(Mv[m], g[m], yerr=np.where(np.isfinite(ge[m]), ge[m], 0.0), fmt=mk,
                            color=cols[i], capsize=2, label=f"T = {T:.4g} measured")
    ax.set_xlabel("gradient coefficient M")
    ax.set_ylabel(r"surface tension $\gamma$")
    ax.set_title(title or r"Surface tension: measured vs $M\,\Delta\rho^2/(3w)$", fontsize=10)
    _legend(ax, fontsize=7)
    fig.tight_layout()
    return _save(fig, path)
