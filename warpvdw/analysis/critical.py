"""The critical point from a coexistence table, fitted only where the data can support it.

The model, fitted jointly (``scipy.optimize.curve_fit``, weighted by the quoted errors) to the
diameter d(T) = (rho_l + rho_g)/2 and the order parameter s(T) = rho_l - rho_g of the
temperatures where both phases are results, with tau = T_c - T:

    form "corrected" (default):  d = rho_c + A tau + A2 tau^2,   s = B tau^beta (1 + B1 tau)
    form "leading":              d = rho_c + A tau,              s = B tau^beta

beta = 1/2 (mean field: the SPH van der Waals fluid is a mean-field fluid at these sizes)
unless ``fit_beta``. The leading form is the law of rectilinear diameters with the asymptotic
scaling law; fitted to the exact van der Waals binodal over 0.6 <= T <= 1.1 it gives T_c 3 %
high, because the binodal is not yet asymptotic there. The first analytic corrections (A2,
B1) bring that to 0.05 % (T_c) and 0.03 % (rho_c) over 0.5 <= T <= 1.15, so they are the
default.

A fit is refused (``success`` False, ``message`` says why, the numbers NaN) when

- fewer temperatures than the form needs have trusted points (``min_temperatures``: two
  more than half the parameters), or they span less than MIN_SPAN of the highest one;
- the fit does not converge, or puts T_c on its lower bound (the highest trusted temperature:
  the data do not show where s vanishes);
- T_c lies further above the highest trusted temperature than the data span (extrapolation);
- the model does not describe the data: chi^2/dof has a p-value below MIN_P_VALUE. The quoted
  errors are themselves estimated, from n replicas, so chi^2/dof is compared with Snedecor's
  F(dof, n - 1) (n the fewest replicas behind a point, at least 3), not with chi^2/dof: with
  6 replicas a chi^2/dof of 25 is refused, with 16 one of 5;
- it is unstable: dropping any one temperature moves T_c by more than MAX_SHIFT_SIGMA of its
  own error (a T_c that the data's own trend does not support);
- it pools several M (``M=None``) while M moves a bulk density beyond its errors, family-wise
  over the table (`warpvdw.analysis.shift_with_M`): the pooled points are then not one curve.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np
import xarray as xr
from scipy.optimize import curve_fit
from scipy.stats import f as f_dist

from warpvdw.analysis.shift_with_M import PHASES, beyond_errors, shift_with_M
from warpvdw.eos import VanDerWaals

__all__ = ["CriticalPointFit", "estimate_critical_point", "critical_point_fits", "FORMS"]

FORMS = ("corrected", "leading")
#: The trusted temperatures must span at least this share of the highest one.
MIN_SPAN = 0.1
#: A chi^2 with a smaller p-value refuses the model.
MIN_P_VALUE = 1e-3
#: Dropping one temperature may move T_c by at most this many of its standard errors.
MAX_SHIFT_SIGMA = 3.0


@dataclasses.dataclass
class CriticalPointFit:
    """Result of :func:`estimate_critical_point` (temperatures and mass densities in the
    reduced units, `warpvdw.units`; errors are 1 sigma from the covariance, inflated by
    chi^2/dof when that exceeds 1). ``success`` False means refused: ``message`` says why and
    the fitted numbers are NaN."""

    success: bool
    message: str
    M: float | None
    form: str = "corrected"
    model: str = ""
    T_c: float = math.nan
    T_c_err: float = math.nan
    rho_c: float = math.nan
    rho_c_err: float = math.nan
    A: float = math.nan
    A_err: float = math.nan
    B: float = math.nan
    B_err: float = math.nan
    A2: float = math.nan
    A2_err: float = math.nan
    B1: float = math.nan
    B1_err: float = math.nan
    beta: float = 0.5
    beta_err: float = math.nan
    beta_free: bool = False
    chi2: float = math.nan
    dof: int = 0
    chi2_red: float = math.nan
    p_value: float = math.nan
    covariance_scaled: bool = False
    max_shift_sigma: float = math.nan
    n_temperatures: int = 0
    n_points: int = 0
    T_min_used: float = math.nan
    T_max_used: float = math.nan
    T_c_exact: float = math.nan
    rho_c_exact: float = math.nan
    covariance: np.ndarray | None = dataclasses.field(default=None, repr=False)
    parameter_names: tuple = dataclasses.field(default=(), repr=False)

    @property
    def T_c_deviation_sigma(self) -> float:
        """(T_c - T_c_exact) / T_c_err."""
        return (self.T_c - self.T_c_exact) / self.T_c_err if self.T_c_err > 0 else math.nan

    @property
    def rho_c_deviation_sigma(self) -> float:
        """(rho_c - rho_c_exact) / rho_c_err."""
        return (self.rho_c - self.rho_c_exact) / self.rho_c_err if self.rho_c_err > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        """Flat dict of scalars (no covariance), for CSV rows and netCDF attributes."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name not in ("covariance", "parameter_names")}
        d["M"] = "all" if self.M is None else self.M
        d["T_c_deviation_sigma"] = self.T_c_deviation_sigma
        d["rho_c_deviation_sigma"] = self.rho_c_deviation_sigma
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CriticalPointFit":
        """The fit of a `to_dict` row, e.g. one of ``critical_point.csv`` read as strings
        (empty: NaN; ``M`` "all": None); the covariance is not in it (None)."""
        out = {}
        for f in dataclasses.fields(cls):
            if f.name not in d or f.name in ("covariance", "parameter_names"):
                continue
            v = d[f.name]
            if f.name == "M":
                v = None if v in ("all", None) else float(v)
            elif f.type in ("bool", bool):
                v = v if isinstance(v, bool) else str(v).strip().lower() in ("true", "1")
            elif f.type in ("int", int):
                v = int(float(v)) if str(v).strip() else 0
            elif f.type in ("float", float):
                v = float(v) if str(v).strip() else math.nan
            else:
                v = "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
            out[f.name] = v
        return cls(**out)


def _names(form: str, fit_beta: bool) -> tuple:
    return ("T_c", "rho_c", "A", "B") + (("A2", "B1") if form == "corrected" else ()) \
        + (("beta",) if fit_beta else ())


def _model_text(form: str, beta: float, fit_beta: bool) -> str:
    b = "beta fitted" if fit_beta else f"beta = {beta:g} fixed"
    if form == "corrected":
        return f"d = rho_c + A tau + A2 tau^2, s = B tau^beta (1 + B1 tau), tau = T_c - T, {b}"
    return f"d = rho_c + A tau, s = B tau^beta, tau = T_c - T, {b}"


def _points(table: xr.Dataset, M, min_replicas: int, T_min, T_max):
    """(T, d, d_err, s, s_err, n_both) of the usable (T, M) points, and the M fitted."""
    sub, Mval = table, None
    if M is not None and "M" in table.dims:
        sub = table.sel(M=M, method="nearest")
        Mval = float(sub["M"])

    def flat(name):
        da = sub[name] if name in sub else xr.full_like(sub["diameter"], np.nan)
        T, v = xr.broadcast(sub["temperature"], da)
        return np.asarray(T, float).ravel(), np.asarray(v, float).ravel()

    T, d = flat("diameter")
    _, s = flat("order_parameter")
    _, de = flat("diameter_err")
    _, se = flat("order_parameter_err")
    _, n = flat("n_both")
    use = np.isfinite(T) & np.isfinite(d) & np.isfinite(s) & (s > 0) & (n >= min_replicas)
    if T_min is not None:
        use &= T >= T_min
    if T_max is not None:
        use &= T <= T_max
    return (T[use], d[use], de[use], s[use], se[use], n[use]), Mval


def _sigma(err: np.ndarray) -> np.ndarray:
    """Errors for the weights: a missing or zero error takes the median of the others."""
    err = np.asarray(err, float).copy()
    good = np.isfinite(err) & (err > 0)
    if not good.any():
        return np.ones_like(err)
    err[~good] = np.median(err[good])
    return err


def _fit(T, d, de, s, se, form: str, beta: float, fit_beta: bool):
    """One weighted least-squares fit; returns (popt, pcov, chi2, dof, lower bound of T_c)."""
    names = _names(form, fit_beta)
    corrected = form == "corrected"

    def model(_x, Tc, rc, A, B, *rest):
        rest = list(rest)
        A2, B1 = (rest.pop(0), rest.pop(0)) if corrected else (0.0, 0.0)
        bet = rest.pop(0) if fit_beta else beta
        tau = np.clip(Tc - T, 0.0, None)
        return np.concatenate([rc + A * tau + A2 * tau ** 2, B * tau ** bet * (1.0 + B1 * tau)])

    Tmax = float(T.max())
    span = max(float(T.max() - T.min()), 1e-3)
    y = s ** (1.0 / beta)                      # s^(1/beta) is linear in T near T_c
    a1, a0 = np.polyfit(T, y, 1)
    Tc0 = -a0 / a1 if a1 < 0 else Tmax + 0.1 * span
    if not np.isfinite(Tc0) or Tc0 <= Tmax:
        Tc0 = Tmax + 0.1 * span
    B0 = max(float(np.median(s / (Tc0 - T) ** beta)), 1e-12)
    A0, rc0 = np.polyfit(Tc0 - T, d, 1)
    p0 = [Tc0, rc0, A0, B0] + ([0.0, 0.0] if corrected else []) + ([beta] if fit_beta else [])
    lower_Tc = Tmax * (1.0 + 1e-9) + 1e-12
    lo = [lower_Tc, -np.inf, -np.inf, 0.0] + ([-np.inf, -np.inf] if corrected else []) \
        + ([0.05] if fit_beta else [])
    hi = [np.inf] * (len(names) - (1 if fit_beta else 0)) + ([1.5] if fit_beta else [])
    ydata = np.concatenate([d, s])
    sigma = _sigma(np.concatenate([de, se]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        popt, pcov = curve_fit(model, np.arange(len(ydata)), ydata, p0=p0, sigma=sigma,
                               absolute_sigma=True, bounds=(lo, hi), maxfev=20000)
    resid = (ydata - model(None, *popt)) / sigma
    return popt, pcov, float(np.sum(resid ** 2)), len(ydata) - len(names), lower_Tc


def estimate_critical_point(table: xr.Dataset, M: float | None = None, *, form: str = "corrected",
                            beta: float = 0.5, fit_beta: bool = False, T_min: float | None = None,
                            T_max: float | None = None, min_replicas: int = 1,
                            min_temperatures: int | None = None,
                            shifts: xr.Dataset | None = None) -> CriticalPointFit:
    """Fit (T_c, rho_c) to a coexistence table, or refuse with the reason (module docstring).

    Args:
        table: `warpvdw.analysis.coexistence_table` output (dims temperature, M) with
            ``diameter``, ``order_parameter``, their ``_err`` and ``n_both``.
        M: the gradient coefficient to fit (nearest in the table); None pools every M (each
            (T, M) point one datum: valid only when M does not move the bulk densities, so
            refused where `warpvdw.analysis.shift_with_M` finds that it does, when the table
            has the densities and their counts).
        form: "corrected" or "leading" (see the module docstring).
        beta, fit_beta: the exponent, fixed (mean field 1/2) unless fitted in (0.05, 1.5).
        T_min, T_max: restrict the temperatures used.
        min_replicas: fewest replicas with both phases trusted for a (T, M) point to count.
        min_temperatures: fewest temperatures (default: two more than half the parameters).
        shifts: with ``M=None``, `warpvdw.analysis.shift_with_M` of the sweep (the paired
            test); default its unpaired test from ``table``.
    """
    if form not in FORMS:
        raise ValueError(f"form: got {form!r}; allowed: {FORMS}")
    fluid = VanDerWaals()
    names = _names(form, fit_beta)
    (T, d, de, s, se, n_rep), Mval = _points(table, M, min_replicas, T_min, T_max)
    res = CriticalPointFit(success=False, message="", M=Mval, form=form,
                           model=_model_text(form, beta, fit_beta), beta=beta, beta_free=fit_beta,
                           T_c_exact=fluid.critical_temperature, rho_c_exact=fluid.critical_density,
                           parameter_names=names)
    temps = np.unique(T)
    res.n_temperatures, res.n_points = len(temps), len(T)
    has_densities = all(v in table for name, n, _ in PHASES for v in (name, name + "_err", n))
    if M is None and shifts is None and has_densities:
        shifts = shift_with_M(table)
    if M is None:
        moved = beyond_errors(shifts, family_wise=True)
        if moved:
            where = "; ".join(f"M = {m:g} the {phase} at T = {', '.join(f'{t:g}' for t in ts)}"
                              for m, phase, ts in moved)
            res.message = (f"refused: pooling the M assumes M leaves the bulk densities alone, "
                           f"but it moves them beyond their errors, family-wise ({where}; "
                           "shift_with_M.csv): read each M's own fit")
            return res
    need = min_temperatures if min_temperatures is not None else len(names) // 2 + 2
    if len(temps) < need:
        listed = ", ".join(f"{t:g}" for t in temps) or "none"
        res.message = (f"refused: needs trusted points (both phases results) at >= {need} "
                       f"temperatures for the {form} form, has {len(temps)} (T = {listed})")
        return res
    res.T_min_used, res.T_max_used = float(T.min()), float(T.max())
    span = float(T.max() - T.min())
    if span < MIN_SPAN * float(T.max()):
        res.message = (f"refused: the trusted temperatures span {span:.3g}, less than "
                       f"{MIN_SPAN:g} x the highest ({T.max():.4g})")
        return res
    try:
        popt, pcov, chi2, dof, lower_Tc = _fit(T, d, de, s, se, form, beta, fit_beta)
    except (RuntimeError, ValueError) as exc:
        res.message = f"refused: the fit did not converge ({exc})"
        return res
    res.chi2, res.dof = chi2, dof
    res.chi2_red = chi2 / dof if dof > 0 else math.nan
    error_dof = max(float(n_rep.min()) - 1.0, 2.0)
    res.p_value = float(f_dist.sf(res.chi2_red, dof, error_dof)) if dof > 0 else math.nan
    if dof > 0 and res.chi2_red > 1:
        pcov = pcov * res.chi2_red
        res.covariance_scaled = True
    perr = np.sqrt(np.clip(np.diag(pcov), 0, None))
    Tc, Tc_err = float(popt[0]), float(perr[0])

    def refuse(why: str) -> CriticalPointFit:
        res.message = "refused: " + why
        return res

    if abs(Tc - lower_Tc) <= 1e-6 * max(abs(lower_Tc), 1.0):
        return refuse(f"T_c is pinned at the highest trusted temperature {T.max():.4g}: the data "
                      "do not show where the order parameter vanishes")
    if Tc - T.max() > span:
        return refuse(f"T_c = {Tc:.4g} lies {Tc - T.max():.3g} above the highest trusted "
                      f"temperature, more than the data span ({span:.3g}): an extrapolation")
    if dof > 0 and res.p_value < MIN_P_VALUE:
        return refuse(f"the model does not describe the data (chi2/dof = {res.chi2_red:.3g}, "
                      f"p = {res.p_value:.2g} < {MIN_P_VALUE:g} for F({dof}, {error_dof:g}))")
    shifts = []
    if len(temps) - 1 >= need:
        for t in temps:
            keep = T != t
            try:
                p_k = _fit(T[keep], d[keep], de[keep], s[keep], se[keep], form, beta, fit_beta)[0]
            except (RuntimeError, ValueError):
                return refuse(f"without T = {t:g} the fit does not converge")
            shifts.append((abs(p_k[0] - Tc) / Tc_err if Tc_err > 0 else math.inf, t, p_k[0]))
        worst = max(shifts)
        res.max_shift_sigma = float(worst[0])
        if worst[0] > MAX_SHIFT_SIGMA:
            return refuse(f"unstable: without T = {worst[1]:g} T_c moves from {Tc:.4g} to "
                          f"{worst[2]:.4g} ({worst[0]:.1f} of its error {Tc_err:.2g}; allowed "
                          f"{MAX_SHIFT_SIGMA:g})")
    for name, v, e in zip(names, popt, perr):
        setattr(res, name, float(v))
        setattr(res, name + "_err", float(e))
    res.covariance = pcov
    res.success = True
    res.message = "ok" + ("" if shifts else "; too few temperatures to test stability by "
                          "leaving one out")
    return res


def critical_point_fits(table: xr.Dataset, **kwargs) -> list[CriticalPointFit]:
    """:func:`estimate_critical_point` for every M separately, then pooled over M (last; only
    when there are several M). ``kwargs`` are passed on."""
    if "M" not in table.dims:
        return [estimate_critical_point(table, M=None, **kwargs)]
    fits = [estimate_critical_point(table, M=float(m), **kwargs) for m in table["M"].values]
    if table.sizes["M"] > 1:
        fits.append(estimate_critical_point(table, M=None, **kwargs))
    return fits
