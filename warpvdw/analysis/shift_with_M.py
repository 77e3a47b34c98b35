"""Whether the gradient coefficient M moves the bulk coexistence densities beyond their errors.

Per temperature and phase (liquid, vapour), each M's replica mean against the reference M's
(default the smallest M of the table, normally 0):

    shift = rho(T, M) - rho(T, M_ref),      err = sqrt(e_M^2 + e_ref^2),

with e the table's quoted error of each mean (``rho_*_err``: the larger of the replica and the
time-block standard errors). Welch's test gives its two-sided p-value: t = shift / err against
Student's t with the Welch-Satterthwaite degrees of freedom

    nu = (e_M^2 + e_ref^2)^2 / (e_M^4 / (n_M - 1) + e_ref^4 / (n_ref - 1)),

n the replicas whose phase is a result (``n_ok`` for the liquid, ``n_vapour_resolved`` for the
vapour). Verdict per (T, M, phase):

- ``within_errors`` / ``beyond_errors``: p >= / < SIGNIFICANCE;
- ``too_few_replicas``: fewer than MIN_REPLICAS on either side (no replica error to test
  against; the shift is still given, its p-value is NaN);
- ``not_resolved``: either density is not a result (NaN shift);
- ``reference``: the reference M itself.

Each point's verdict is a test at SIGNIFICANCE on its own: over k tested points about
SIGNIFICANCE x k are ``beyond_errors`` by chance alone when M moves nothing. A statement about
the whole table (`beyond_errors` with ``family_wise``, which the pooled critical-point fit of
`warpvdw.analysis.critical` is refused on: pooling several M assumes M leaves the bulk
densities alone) uses Bonferroni's SIGNIFICANCE / k instead.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from scipy.stats import t as student_t

__all__ = ["MIN_REPLICAS", "PHASES", "SIGNIFICANCE", "VERDICTS", "beyond_errors", "shift_with_M"]

#: A shift with a two-sided p-value below this is beyond the errors.
SIGNIFICANCE = 0.05
#: Fewest replicas on each side for a test (a replica standard error needs two).
MIN_REPLICAS = 2
#: (density variable, count of the replicas whose value is a result, phase name).
PHASES = (("rho_liquid", "n_ok", "liquid"), ("rho_gas", "n_vapour_resolved", "vapour"))
VERDICTS = ("within_errors", "beyond_errors", "too_few_replicas", "not_resolved", "reference")


def _welch(shift, e, e_ref, n, n_ref):
    """Two-sided p-value of ``shift`` (arrays) with errors e, e_ref from n, n_ref replicas."""
    var = e ** 2 + e_ref ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = var ** 2 / (e ** 4 / (n - 1) + e_ref ** 4 / (n_ref - 1))
        p = 2.0 * student_t.sf(np.abs(shift) / np.sqrt(var), nu)
    return np.where(var > 0, p, np.where(shift == 0, 1.0, 0.0))


def shift_with_M(table: xr.Dataset, reference_M: float | None = None) -> xr.Dataset | None:
    """Shift of the liquid and vapour densities with M against ``reference_M``, and its test.

    Args:
        table: `warpvdw.analysis.coexistence_table` output over (temperature, M) with
            ``rho_liquid``, ``rho_gas``, their ``_err``, ``n_ok`` and ``n_vapour_resolved``.
        reference_M: the M compared against (nearest in the table); default the smallest.

    Returns:
        None for a table with fewer than two M; else a Dataset over (temperature, M) with, for
        ``rho_liquid`` and ``rho_gas``: ``*_shift`` (mass density, rho(M) - rho(M_ref)),
        ``*_shift_err`` (same units), ``*_shift_rel`` (shift / rho(M_ref), 1) with its
        ``*_shift_rel_err``,
        ``*_shift_p_value`` (Welch, NaN where untested) and ``*_shift_verdict`` (str, one of
        VERDICTS); attributes ``reference_M``, ``significance`` and ``min_replicas``.
    """
    if "M" not in table.dims or table.sizes["M"] < 2:
        return None
    Ms = table["M"].values
    ref = float(Ms.min()) if reference_M is None else float(Ms[np.argmin(np.abs(Ms - reference_M))])
    out = {}
    for name, count, phase in PHASES:
        x, e, n = table[name], table[name + "_err"], table[count].astype(float)
        x_ref, e_ref, n_ref = (a.sel(M=ref, drop=True) for a in (x, e, n))
        shift = x - x_ref
        err = np.sqrt(e ** 2 + e_ref ** 2).where(np.isfinite(shift))
        tested = (n >= MIN_REPLICAS) & (n_ref >= MIN_REPLICAS) & np.isfinite(shift) \
            & np.isfinite(err)
        p = xr.apply_ufunc(_welch, shift, e, e_ref, n, n_ref).where(tested)
        is_ref = table["M"] == ref
        verdict = xr.where(p < SIGNIFICANCE, "beyond_errors", "within_errors")
        verdict = xr.where(tested, verdict, "too_few_replicas")
        verdict = xr.where(np.isfinite(shift), verdict, "not_resolved")
        verdict = xr.where(is_ref, "reference", verdict).transpose(*x.dims)
        units = {k: v for k, v in x.attrs.items() if k != "long_name"}
        out[name + "_shift"] = (shift.where(~is_ref)).assign_attrs(
            long_name=f"{phase} density at M minus at M = {ref:g}", **units)
        out[name + "_shift_err"] = err.where(~is_ref).assign_attrs(
            long_name=f"error of the {phase} shift, sqrt(err_M^2 + err_ref^2)", **units)
        out[name + "_shift_rel"] = (shift / x_ref).where(~is_ref).assign_attrs(
            long_name=f"{phase} shift relative to the density at M = {ref:g}", units="1")
        out[name + "_shift_rel_err"] = (err / abs(x_ref)).where(~is_ref).assign_attrs(
            long_name=f"error of the relative {phase} shift", units="1")
        out[name + "_shift_p_value"] = p.where(~is_ref).assign_attrs(
            long_name=f"two-sided Welch p-value of the {phase} shift (NaN: untested)",
            units="1")
        out[name + "_shift_verdict"] = verdict.astype(str).assign_attrs(
            long_name=f"whether M moves the {phase} density beyond its errors: p < "
                      f"{SIGNIFICANCE:g} ({', '.join(VERDICTS)})")
    return xr.Dataset(out, attrs=dict(reference_M=ref, significance=SIGNIFICANCE,
                                      min_replicas=MIN_REPLICAS))


def beyond_errors(shifts: xr.Dataset | None, family_wise: bool = False
                  ) -> list[tuple[float, str, list[float]]]:
    """[(M, phase, [T, ...]), ...]: where ``shifts`` (`shift_with_M`) finds M moving a bulk
    density beyond its errors, point by point (p < SIGNIFICANCE, the verdicts) or, with
    ``family_wise``, at Bonferroni's p < SIGNIFICANCE / k over all k tested points; empty for
    None or where no tested shift is beyond."""
    if shifts is None:
        return []
    names = [name for name, _, _ in PHASES]
    k = sum(int(np.isfinite(shifts[n + "_shift_p_value"]).sum()) for n in names)
    level = SIGNIFICANCE / max(k, 1) if family_wise else SIGNIFICANCE
    found = []
    for M in shifts["M"].values:
        for name, _, phase in PHASES:
            p = shifts[name + "_shift_p_value"].sel(M=M)
            temps = [float(T) for T in p["temperature"].values[p.values < level]]
            if temps:
                found.append((float(M), phase, temps))
    return found
