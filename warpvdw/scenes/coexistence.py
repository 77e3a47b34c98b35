"""Coexistence densities from the SPH density field, and the verdicts that make them results.

A particle's summation density carries its own weight m W(0, h) (the density floor), so the
vapour peak of the particle-density histogram cannot fall below the floor whatever the vapour
really is. The SPH field sampled on a grid, away from the particles, has no such term: its
mean over a region is the mass in the region over its volume. Every scene's coexistence
densities are measured on that field:

1. The field rho(g) = sum_j m_j W(|g - x_j|, h) on a periodic grid of spacing h/4
   (`warpvdw.scenes.measurements.replica_field`).
2. The two phases are split at the isodata threshold (midway between the means of the two
   classes, iterated from Otsu's) of the field smoothed once more by a Gaussian of width h, so that single
   particles neither punch holes into the liquid nor lift spots of vapour into the dense
   class; each grid point gets its signed distance s to the phase boundary (positive in the
   dense phase; periodic Euclidean distance transform).
3. The interface profile rho(s), the mean field at distance s, is fitted to
   rho_v + (rho_l - rho_v)/2 [1 + tanh((s - s0)/w)]. That is the planar eq. (4) for a slab, and
   the radial profile for a droplet, a bubble or the domains of a quench.
4. The bulk of a phase is where |s - s0| >= BULK_DEPTH w (there the tanh is within 0.5 % of
   the phase contrast of its limit). A phase has a plateau when its bulk is at least
   PLATEAU_DEPTH h deep and flat: its deeper half and its half next to the interface differ
   by less than FLATNESS of its density over the window (the non-local cohesion can bend
   the profile over a range H that the tanh width does not see). Its density for the sample
   is the mean field over its bulk.
5. The phases are separated when the contrast between the cores of the phases (farther than w
   from the boundary) exceeds CONTRAST_SIGMA times the field's own spread there: split noise
   of a homogeneous fluid has no contrast.

Over the averaging window (`warpvdw.timeseries.averaging_window_start`), `judge` turns the
samples into a verdict per replica and per phase. The liquid's verdict is the replica's
``status``; the vapour has its own ``vapour_status`` and the flag ``vapour_resolved``:

==================  =======================================================================
status              meaning
==================  =======================================================================
ok                  separated, the liquid has a plateau, and its density is stationary over
                    the window: ``rho_liquid`` is a result (error: ``rho_liquid_err``)
not_separated       fewer than half the window's samples hold two phases
no_plateau          separated, but the liquid has no bulk region (interfaces too wide for
                    the box: make it larger, see `warpvdw.scenes.bulk_geometry_problems`)
coarsening          a quench whose domains are still too small to hold a bulk liquid, or
                    whose liquid density still drifts
not_equilibrated    the liquid density drifts over the window beyond its error and beyond
                    DRIFT_TOLERANCE of its value
unstable            the replica was frozen by the health check
pending             not yet run (sweeps)
==================  =======================================================================

``vapour_status`` takes the same values for the vapour phase (``coarsening`` reads as
``not_equilibrated``), plus ``floor_limited``: the measured vapour density is below
VAPOUR_RESOLUTION times the density floor m W(0, h). There a vapour particle has on average
fewer than 5 x VAPOUR_RESOLUTION neighbours within h (2D), so it is not an SPH fluid, and its
density is set by how few particles are left, not by coexistence. The value is NaN unless the
verdict is ``ok``.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt, gaussian_filter, label
from scipy.optimize import curve_fit

from warpvdw.scenes.measurement import Measurement
from warpvdw.timeseries import (
    MIN_WINDOW_SAMPLES,
    averaging_window_start,
    standard_error,
    stationarity,
)

#: The phase mask is drawn on the field smoothed by a Gaussian of this many h.
MASK_SMOOTHING = 1.0
#: Bulk starts this many interface widths w from the fitted boundary s0 (1 - tanh(2.65) = 1 %:
#: the profile is within 0.5 % of the contrast of its plateau).
BULK_DEPTH = 2.65
#: A plateau is a bulk region at least this many h deep.
PLATEAU_DEPTH = 1.0
#: Separated when the contrast exceeds this many standard deviations of the bulk field.
CONTRAST_SIGMA = 4.0
#: The vapour is resolved when its density is at least this multiple of the floor m W(0, h).
VAPOUR_RESOLUTION = 1.5
#: A phase needs a plateau in at least this share of the window's separated samples.
PLATEAU_SHARE = 0.75
#: A bulk region is flat when its density changes from its edge half to its deep half by
#: less than this share of its value, or by less than three errors of that change over the
#: window. The bulk mean then lies within about half of it of the deep value: within half
#: the accuracy asked of each phase (1 % liquid, 5 % vapour).
FLATNESS = {"liquid": 0.01, "vapour": 0.05}
#: A drift between the window's halves that the drift test finds significant is still no
#: reason to refuse a phase's density when it is below this share of it: a tenth of the
#: accuracy asked of each phase (1 % liquid, 5 % vapour). The test alone grows ever stricter
#: with run length, and the slow fluctuations of the interfaces then fail long runs that drift
#: by 1e-4 of their density. The quoted error of such a density includes the drift.
DRIFT_TOLERANCE = {"liquid": 0.001, "vapour": 0.005}

STATUS_VALUES = ("ok", "unstable", "not_separated", "no_plateau", "coarsening",
                 "not_equilibrated", "pending")
VAPOUR_STATUS_VALUES = ("ok", "floor_limited", "unstable", "not_separated", "no_plateau",
                        "not_equilibrated", "pending")


# ----------------------------------------------------------------------------- one field
def phase_threshold(values, tol: float = 1e-9) -> float:
    """Threshold between the two phases of a field: the isodata (Ridler-Calvard) iteration
    t = (mean below t + mean above t) / 2, started from Otsu's threshold. Otsu alone drifts
    into the tail of the larger, narrower class (a vapour that fills most of the box)."""
    v = np.asarray(values, float).ravel()
    v = v[np.isfinite(v)]
    t = otsu_threshold(v)
    for _ in range(100):
        lo, hi = v[v <= t], v[v > t]
        if not (lo.size and hi.size):
            return t
        new = 0.5 * (lo.mean() + hi.mean())
        if abs(new - t) <= tol * max(abs(t), 1.0):
            return float(new)
        t = new
    return float(t)


def otsu_threshold(values, bins: int = 256) -> float:
    """Otsu's threshold of a set of values: the split maximising the between-class variance."""
    v = np.asarray(values, float).ravel()
    v = v[np.isfinite(v)]
    lo, hi = float(v.min()), float(v.max())
    if not hi > lo:
        return lo
    counts, edges = np.histogram(v, bins=bins, range=(lo, hi))
    centres = 0.5 * (edges[1:] + edges[:-1])
    w0 = np.cumsum(counts)
    w1 = w0[-1] - w0
    s0 = np.cumsum(counts * centres)
    with np.errstate(invalid="ignore", divide="ignore"):
        m0 = s0 / w0
        m1 = (s0[-1] - s0) / w1
        between = w0 * w1 * (m0 - m1) ** 2
    between[~np.isfinite(between)] = -1.0
    return float(edges[int(np.argmax(between)) + 1])


def signed_distance(dense, cell) -> np.ndarray:
    """Signed distance of every grid point to the boundary between ``dense`` (True) and the
    rest on a periodic grid: > 0 inside the dense phase, < 0 outside, in length units.

    Args:
        dense: (n_1, ..., n_d) bool.
        cell: (d,) grid spacing along each axis.
    Distances are exact up to half the box along each axis (the grid is padded by wrapping).
    """
    dense = np.asarray(dense, bool)
    pad = [(n // 2, n // 2) for n in dense.shape]
    crop = tuple(slice(p[0], p[0] + n) for p, n in zip(pad, dense.shape))
    big = np.pad(dense, pad, mode="wrap")
    cell = np.asarray(cell, float)
    inside = distance_transform_edt(big, sampling=cell)[crop]
    outside = distance_transform_edt(~big, sampling=cell)[crop]
    half = 0.5 * float(np.min(cell))   # the boundary lies between the grid points
    return np.where(dense, inside - half, -(outside - half))


def interface_model(s, rho_l, rho_v, s0, w):
    """rho_v + (rho_l - rho_v)/2 [1 + tanh((s - s0)/w)]."""
    return rho_v + 0.5 * (rho_l - rho_v) * (1.0 + np.tanh((np.asarray(s, float) - s0) / w))


def interface_model_jacobian(s, rho_l, rho_v, s0, w):
    """(len(s), 4) derivatives of `interface_model` by (rho_l, rho_v, s0, w), for the fit
    (analytic: the fit needs no finite-difference evaluations)."""
    z = (np.asarray(s, float) - s0) / w
    t = np.tanh(z)
    slope = -0.5 * (rho_l - rho_v) * (1.0 - t * t) / w
    return np.column_stack([0.5 * (1.0 + t), 0.5 * (1.0 - t), slope, slope * z])


def count_domains(dense) -> int:
    """Connected regions of ``dense`` (True) on a periodic grid (face neighbours)."""
    labels, n = label(dense)
    if n < 2:
        return int(n)
    parent = list(range(n + 1))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for axis in range(dense.ndim):
        first = np.take(labels, 0, axis=axis).ravel()
        last = np.take(labels, -1, axis=axis).ravel()
        for a, b in zip(first, last):
            if a and b:
                parent[root(a)] = root(b)
    return len({root(k) for k in range(1, n + 1)})


@dataclass(frozen=True)
class PhaseSample:
    """What one field says about the phases (lengths in reduced units, densities mass
    densities). NaN where a quantity does not exist; ``rho_liquid`` / ``rho_vapour`` are NaN
    unless that phase has a plateau.

    Attributes:
        separated: two phases whose contrast stands above the field's spread.
        rho_liquid, rho_vapour: mean field over the bulk of each phase.
        width: w of the interface fit.
        contrast, spread: core contrast and the pooled standard deviation of the field there.
        liquid_depth, vapour_depth: how deep each bulk region is (plateau when >= PLATEAU_DEPTH h).
        liquid_tilt, vapour_tilt: mean field of the deeper half of each bulk region minus that
            of its half next to the interface (0 on a flat plateau).
        n_domains: connected regions of the dense phase (periodic).
    """

    separated: bool
    rho_liquid: float
    rho_vapour: float
    width: float
    contrast: float
    spread: float
    liquid_depth: float
    vapour_depth: float
    liquid_tilt: float
    vapour_tilt: float
    n_domains: int


_NO_PHASES = PhaseSample(False, *(math.nan,) * 9, 0)


def _bulk(field, depth, plateau: float) -> tuple[float, float, float]:
    """(mean, tilt, thickness) of the field over the points of depth >= 0 (depth: distance
    beyond the start of the bulk); mean and tilt NaN unless the region is ``plateau`` deep."""
    inside = depth >= 0.0
    thickness = float(depth.max())
    if not inside.any() or thickness < plateau:
        return math.nan, math.nan, thickness
    d, f = depth[inside], field[inside]
    deep = d >= np.median(d)
    tilt = float(f[deep].mean() - f[~deep].mean()) if (~deep).any() else 0.0
    return float(f.mean()), tilt, thickness


def fit_interface(s, field, bin_width: float):
    """Fit `interface_model` to the mean field in bins of the signed distance s.

    Returns (rho_l, rho_v, s0, w), or None when the fit fails."""
    s = np.asarray(s, float).ravel()
    f = np.asarray(field, float).ravel()
    edges = np.arange(s.min(), s.max() + bin_width, bin_width)
    if len(edges) < 6:
        return None
    k = np.clip(np.digitize(s, edges) - 1, 0, len(edges) - 2)
    counts = np.bincount(k, minlength=len(edges) - 1)
    sums = np.bincount(k, weights=f, minlength=len(edges) - 1)
    use = counts > 0
    sc = 0.5 * (edges[1:] + edges[:-1])[use]
    prof = sums[use] / counts[use]
    hi, lo = float(prof[sc > 0].mean()) if np.any(sc > 0) else prof.max(), \
        float(prof[sc < 0].mean()) if np.any(sc < 0) else prof.min()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            popt, _ = curve_fit(interface_model, sc, prof, p0=[hi, lo, 0.0, 2.0 * bin_width],
                                sigma=1.0 / np.sqrt(counts[use]), maxfev=5000,
                                jac=interface_model_jacobian,
                                bounds=([-np.inf, -np.inf, sc.min(), 1e-3 * bin_width],
                                        [np.inf, np.inf, sc.max(), sc.max() - sc.min()]))
    except (RuntimeError, ValueError):
        return None
    return tuple(float(p) for p in popt)


def sample_phases(field, cell, h: float) -> PhaseSample:
    """Split one periodic density field into its phases and measure their bulk densities
    (steps 2-5 of the module docstring).

    Args:
        field: (n_1, ..., n_d) SPH mass-density field on a periodic grid.
        cell: (d,) grid spacing.
        h: support radius of the field's kernel (sets the plateau depth).
    """
    field = np.asarray(field, float)
    # the phases are told apart on the field smoothed over h once more, so that the noise of
    # single particles neither punches holes into the liquid nor lifts spots of the vapour
    # into the dense class (which would bias the vapour's mean low)
    smooth = gaussian_filter(field, sigma=MASK_SMOOTHING * h / np.asarray(cell, float), mode="wrap")
    dense = smooth > phase_threshold(smooth)
    if dense.all() or not dense.any():
        return _NO_PHASES
    s = signed_distance(dense, cell)
    fit = fit_interface(s, field, float(np.min(cell)))
    if fit is None:
        return _NO_PHASES
    _, _, s0, w = fit
    n_domains = count_domains(dense)
    # separation is judged on the cores (beyond one width from the boundary), which exist in
    # a thin slab too; the densities only on the bulk (BULK_DEPTH widths)
    core_l, core_v = field[s >= s0 + w], field[s <= s0 - w]
    if not (core_l.size and core_v.size):
        return PhaseSample(False, *(math.nan,) * 2, w, *(math.nan,) * 6, n_domains)
    contrast = float(core_l.mean() - core_v.mean())
    spread = math.sqrt(0.5 * (core_l.var() + core_v.var()))
    separated = bool(contrast > CONTRAST_SIGMA * spread)
    plateau = PLATEAU_DEPTH * h
    rl, tilt_l, depth_l = _bulk(field, s - (s0 + BULK_DEPTH * w), plateau)
    rv, tilt_v, depth_v = _bulk(field, (s0 - BULK_DEPTH * w) - s, plateau)
    return PhaseSample(separated, rl, rv, w, contrast, spread, depth_l, depth_v, tilt_l, tilt_v,
                       n_domains)


def phase_row(field, cell, shot, h: float) -> tuple:
    """One replica's SAMPLE_QUANTITIES from its field (`sample_phases`; ``shot`` not used): a
    `CoexistenceObserver`'s row."""
    p = sample_phases(field, cell, h)
    return (float(p.separated), p.rho_liquid, p.rho_vapour, p.width, p.n_domains, p.liquid_tilt,
            p.vapour_tilt)


# ----------------------------------------------------------------------------- verdicts
@dataclass(frozen=True)
class Verdict:
    """The verdict on one phase of one replica over the averaging window."""

    status: str
    value: float
    error: float
    reason: str


def judge_phase(series, separated, phase: str, *, quench: bool = False, domains=None,
                widths=None, tilts=None, h: float | None = None,
                floor: float | None = None) -> Verdict:
    """Verdict on one phase from its per-sample bulk densities over the averaging window.

    Args:
        series: (S,) bulk density of the phase per sample (NaN: no plateau in that sample).
        separated: (S,) bool, whether each sample held two phases.
        phase: "liquid" or "vapour" (for the messages).
        quench: the scene is a quench: a drift, or a missing plateau while the dense phase is
            still in several domains, reads ``coarsening``.
        domains: (S,) dense domains per sample (for ``quench``).
        widths: (S,) fitted interface widths w, and h: the kernel support, to say how thick a
            phase must be for a plateau.
        tilts: (S,) deep-half minus edge-half density of the bulk region (`PhaseSample`): a
            bulk whose mean tilt exceeds FLATNESS[phase] of its density, and three of its
            errors, is no plateau.
        floor: the density floor m W(0, h); with it, a density below VAPOUR_RESOLUTION x floor
            is ``floor_limited``.
    """
    series = np.asarray(series, float)
    separated = np.asarray(separated, bool)
    n = len(series)
    if n == 0 or separated.sum() < 0.5 * n:
        return Verdict("not_separated", math.nan, math.nan,
                       f"two phases in {int(separated.sum())} of {n} samples of the window")
    have = np.isfinite(series) & separated
    if have.sum() < PLATEAU_SHARE * separated.sum():
        several = quench and domains is not None and \
            np.median(np.asarray(domains, float)[separated]) > 1
        need = ""
        if widths is not None and h is not None:
            w = float(np.nanmedian(np.asarray(widths, float)[separated]))
            need = (f" (a plateau needs the {phase} {2 * (BULK_DEPTH * w + PLATEAU_DEPTH * h):.3g} "
                    f"thick: 2 x ({BULK_DEPTH:g} w + {PLATEAU_DEPTH:g} h), w = {w:.3g})")
        what = "; the dense phase is still in several domains" if several else ""
        return Verdict("coarsening" if several else "no_plateau", math.nan, math.nan,
                       f"the {phase} has a bulk plateau in {int(have.sum())} of "
                       f"{int(separated.sum())} separated samples{need}{what}")
    st = stationarity(series[have])
    # below the resolution limit the phase is no SPH fluid, equilibrated or not: say that first
    if floor is not None and st.mean < VAPOUR_RESOLUTION * floor:
        return Verdict("floor_limited", math.nan, math.nan,
                       f"{phase} density {st.mean:.4g} < {VAPOUR_RESOLUTION:g} x the density floor "
                       f"m W(0, h) = {floor:.4g}")
    if tilts is not None:
        tilt = np.asarray(tilts, float)[have]
        tilt = tilt[np.isfinite(tilt)]
        mean_tilt = float(tilt.mean()) if tilt.size else 0.0
        err = standard_error(tilt) if tilt.size >= 2 else 0.0
        if abs(mean_tilt) > FLATNESS[phase] * abs(st.mean) and \
                not abs(mean_tilt) <= 3.0 * err:
            return Verdict("no_plateau", math.nan, math.nan,
                           f"the {phase}'s bulk region is not flat: its deeper half differs from "
                           f"its edge by {mean_tilt:+.3g} ({100 * mean_tilt / st.mean:+.2g} %; "
                           f"allowed {100 * FLATNESS[phase]:g} %)")
    if st.stationary:
        return Verdict("ok", st.mean, st.error, "")
    reason = f"{phase} density {st.reason}"
    if math.isfinite(st.drift):
        if abs(st.drift) <= DRIFT_TOLERANCE[phase] * abs(st.mean):
            return Verdict("ok", st.mean, math.hypot(st.error, st.drift), "")
        reason += (f", {100 * st.drift / st.mean:+.2g} % of its value (allowed "
                   f"{100 * DRIFT_TOLERANCE[phase]:g} %)")
    return Verdict("coarsening" if quench and phase == "liquid" else "not_equilibrated",
                   math.nan, math.nan, reason)


def judge(liquid, vapour, separated, floor: float, *, quench: bool = False, domains=None,
          widths=None, tilts=None, h: float | None = None) -> dict:
    """Verdicts for R replicas from S samples of the averaging window.

    Args:
        liquid, vapour: (S, R) bulk densities per sample (NaN: no plateau).
        separated: (S, R) bool.
        floor: density floor m W(0, h).
        quench, domains (S, R), widths (S, R), h: see `judge_phase`; tilts: (liquid, vapour)
            pair of (S, R) arrays.
    Returns:
        dict of (R,) arrays: status, vapour_status, status_reason (object), rho_liquid,
        rho_liquid_err, rho_gas, rho_gas_err (float), vapour_resolved (int8).
    """
    liquid, vapour = np.asarray(liquid, float), np.asarray(vapour, float)
    separated = np.asarray(separated, bool)
    R = liquid.shape[1]
    out = {k: np.full(R, np.nan) for k in ("rho_liquid", "rho_liquid_err", "rho_gas", "rho_gas_err")}
    for k in ("status", "vapour_status", "status_reason"):
        out[k] = np.empty(R, dtype=object)
    for r in range(R):
        extra = dict(domains=None if domains is None else np.asarray(domains)[:, r],
                     widths=None if widths is None else np.asarray(widths)[:, r], h=h)
        tl, tv = (None, None) if tilts is None else (np.asarray(t)[:, r] for t in tilts)
        lv = judge_phase(liquid[:, r], separated[:, r], "liquid", quench=quench, tilts=tl, **extra)
        vv = judge_phase(vapour[:, r], separated[:, r], "vapour", floor=floor, tilts=tv, **extra)
        out["status"][r], out["vapour_status"][r] = lv.status, vv.status
        out["rho_liquid"][r], out["rho_liquid_err"][r] = lv.value, lv.error
        out["rho_gas"][r], out["rho_gas_err"][r] = vv.value, vv.error
        reasons = [lv.reason] + ([vv.reason] if vv.reason != lv.reason else [])
        out["status_reason"][r] = "; ".join(x for x in reasons if x)
    out["vapour_resolved"] = (out["vapour_status"] == "ok").astype(np.int8)
    return out


# ----------------------------------------------------------------------------- observer
#: What `CoexistenceObserver` records per replica and sample (the ``phase_quantity``
#: coordinate of ``phase_samples``): what the verdicts are taken from.
SAMPLE_QUANTITIES = ("separated", "rho_liquid", "rho_vapour", "width", "n_domains",
                     "liquid_tilt", "vapour_tilt")


def judge_samples(samples, floor: float, h: float, quench: bool = False, start: int | None = None,
                  stop: int | None = None) -> dict:
    """`judge` over samples [start, stop) of recorded ``phase_samples`` ((R, S, Q) with Q the
    SAMPLE_QUANTITIES; default window: the second half of [0, stop)). Re-takes a run's
    verdict on another window, e.g. that of a run stopped at ``stop``."""
    samples = np.asarray(samples, float)
    stop = samples.shape[1] if stop is None else int(stop)
    start = averaging_window_start(stop) if start is None else int(start)
    w = np.moveaxis(samples[:, start:stop], 0, 1)          # (S, R, Q)
    q = {name: w[:, :, k] for k, name in enumerate(SAMPLE_QUANTITIES)}
    return judge(q["rho_liquid"], q["rho_vapour"], q["separated"] > 0.5, floor, quench=quench,
                 domains=q["n_domains"], widths=q["width"],
                 tilts=(q["liquid_tilt"], q["vapour_tilt"]), h=h)


class CoexistenceObserver:
    """Samples the phases of every replica at every sample and judges them over the averaging
    window at the end (see the module docstring). Runs for every scene
    (`warpvdw.scenes.runner.run_scene`). Everything the verdicts read goes into the dataset as
    ``phase_samples`` (replica, time, phase_quantity), so a verdict can be re-taken on any
    window (`judge_samples`); the bulk densities also as ``rho_liquid_series`` /
    ``rho_gas_series``."""

    def __init__(self, scene: str, params):
        self.quench = scene == "quench"
        self.h = params.h
        self.floor = params.physics().density_floor(params.mass)
        self.n_samples = params.steps // params.sample_every + 1
        self.rows = {}     # sample index -> (R, len(SAMPLE_QUANTITIES))

    #: a field observer (`warpvdw.scenes.field_analysis`), at every sample, not only the
    #: window's: the series shows how the phases got there
    spectrum = False

    def field_function(self, batch):
        return functools.partial(phase_row, h=self.h)

    def take(self, index, rows) -> None:
        row = np.full((len(rows), len(SAMPLE_QUANTITIES)), np.nan)
        row[:, 0] = 0.0
        for r, values in enumerate(rows):
            if values is not None:
                row[r] = values
        self.rows[index] = row

    def finish(self, batch) -> dict:
        samples = np.full((batch.n_replicas, self.n_samples, len(SAMPLE_QUANTITIES)), np.nan)
        for k, row in self.rows.items():
            samples[:, k] = row
        v = judge_samples(samples, self.floor, self.h, self.quench)
        out = {name: Measurement(v[name]) for name in
               ("rho_liquid", "rho_liquid_err", "rho_gas", "rho_gas_err", "status",
                "vapour_status", "status_reason", "vapour_resolved")}
        out["rho_liquid_series"] = Measurement(samples[:, :, 1], ("time",))
        out["rho_gas_series"] = Measurement(samples[:, :, 2], ("time",))
        out["phase_samples"] = Measurement(samples, ("time", "phase_quantity"),
                                           {"phase_quantity": list(SAMPLE_QUANTITIES)})
        return out


def window_size(params) -> int:
    """Samples in the averaging window of a run with these parameters."""
    n = params.steps // params.sample_every + 1
    return n - averaging_window_start(n)


def window_problems(params) -> list[str]:
    """Why the averaging window of these run settings is too short to judge, if it is."""
    n = window_size(params)
    if n < MIN_WINDOW_SAMPLES:
        return [f"steps / sample_every: the averaging window (second half of the samples) holds "
                f"{n} samples; the equilibrium verdicts need >= {MIN_WINDOW_SAMPLES} (steps >= "
                f"{2 * MIN_WINDOW_SAMPLES - 2} x sample_every = "
                f"{(2 * MIN_WINDOW_SAMPLES - 2) * params.sample_every})"]
    return []
