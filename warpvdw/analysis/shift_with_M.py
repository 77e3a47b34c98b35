"""Whether the gradient coefficient M moves the bulk coexistence densities beyond their errors.

Per temperature and phase (liquid, vapour), each M against the reference M (default the
smallest of the sweep, normally 0). Replica k of every (T, M) point starts from the same
configuration (seed + k, `warpvdw.scenes.initial`), so from a sweep dataset the test is
**paired**: over the n replicas whose phase is a result at both M,

    d_k = rho_k(T, M) - rho_k(T, M_ref),   shift = mean_k d_k,
    err = max(std(d) / sqrt(n), sqrt(sum_k (e_k,M^2 + e_k,ref^2)) / n),

(the larger of the pairs' spread and their own time-block errors e, as the coexistence table
quotes its errors) and the two-sided p-value of t = shift / err against Student's t with n - 1
degrees of freedom. The pairing removes what a start gives both M alike; it is what makes two
to four replicas a point enough to see a shift of a tenth of a percent.

From a coexistence table alone (CSV read back, no replicas) the test is Welch's, unpaired:
err = sqrt(e_M^2 + e_ref^2) from the table's quoted errors, with the Welch-Satterthwaite
degrees of freedom of the replica counts; it is weaker where the replicas are correlated.

Verdict per (T, M, phase):

- ``within_errors`` / ``beyond_errors``: p >= / < SIGNIFICANCE;
- ``too_few_replicas``: fewer than MIN_REPLICAS pairs (or replicas on a side, unpaired): no
  spread to test against; the shift is still given, its p-value is NaN;
- ``not_resolved``: no replica with the phase a result at both M (NaN shift);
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

from warpvdw.analysis.tables import (
                                     REPLICA,
                                     _density_units,
                                     _mean_se,
                                     _time_se,
                                     phase_masks,
                                     quoted_error,
)

__all__ = ["MIN_REPLICAS", "PHASES", "SIGNIFICANCE", "VARIABLES", "VERDICTS", "beyond_errors",
           "join_tables", "n_tested", "paired_lazy", "pair_sweeps", "shift_with_M"]

#: A shift with a two-sided p-value below this is beyond the errors.
SIGNIFICANCE = 0.05
#: Fewest pairs (or replicas on each side) for a test: a spread needs two.
MIN_REPLICAS = 2
#: (density variable, the coexistence table's count of replicas whose value is a result, phase).
PHASES = (("rho_liquid", "n_ok", "liquid"), ("rho_gas", "n_vapour_resolved", "vapour"))
VERDICTS = ("within_errors", "beyond_errors", "too_few_replicas", "not_resolved", "reference")
#: The per-replica variables the paired test reads from a sweep dataset.
VARIABLES = (*(name for name, _, _ in PHASES), *(name + "_err" for name, _, _ in PHASES),
             "status", "vapour_status")
#: The two tests, as the dataset's ``test`` attribute names them.
PAIRED = "paired t over replicas with the same start"
WELCH = "Welch, unpaired, from the table's errors"


def reference_M(Ms, reference: float | None = None) -> float:
    """The reference M: the nearest to ``reference`` among ``Ms``, default the smallest."""
    Ms = np.asarray(Ms, float)
    return float(Ms.min()) if reference is None else float(Ms[np.argmin(np.abs(Ms - reference))])


def paired_lazy(ds: xr.Dataset, reference: float | None = None) -> xr.Dataset | None:
    """The lazy per-(T, M) sums of the paired test over a sweep dataset ``ds`` (T, M, R):
    for each phase ``<name>_pairs`` (n), ``<name>_shift``, ``<name>_shift_se`` (spread),
    ``<name>_shift_se_time`` and ``<name>_ref`` (the reference's mean over the same pairs).
    None for fewer than two M."""
    if "M" not in ds.dims or ds.sizes["M"] < 2:
        return None
    ref = reference_M(ds["M"].values, reference)
    liquid_ok, vapour_ok = phase_masks(ds)
    out = {}
    for (name, _, _), ok in zip(PHASES, (liquid_ok, vapour_ok)):
        x = ds[name]
        e = ds[name + "_err"] if name + "_err" in ds else xr.full_like(x, np.nan)
        both = ok & ok.sel(M=ref, drop=True)
        d = (x - x.sel(M=ref, drop=True)).where(both)
        n = both.sum(REPLICA)
        out[name + "_pairs"] = n
        out[name + "_shift"], out[name + "_shift_se"] = _mean_se(d, n, REPLICA)
        pair_err = np.hypot(e, e.sel(M=ref, drop=True)).where(both)
        out[name + "_shift_se_time"] = _time_se(pair_err, n, REPLICA)
        out[name + "_ref"] = x.sel(M=ref, drop=True).where(both).mean(REPLICA, skipna=True)
    return xr.Dataset(out, attrs={"reference_M": ref})


def _p_value(shift, err, dof):
    """Two-sided p of t = shift / err with ``dof`` degrees of freedom (arrays); 1 or 0 for a
    zero error."""
    with np.errstate(divide="ignore", invalid="ignore"):
        p = 2.0 * student_t.sf(np.abs(shift) / err, dof)
    return np.where(err > 0, p, np.where(shift == 0, 1.0, 0.0))


def _welch_stats(table: xr.Dataset, ref: float) -> xr.Dataset:
    """Per phase: shift, err, dof, tested mask and the reference mean, from a table."""
    out = {}
    for name, count, _ in PHASES:
        x, e, n = table[name], table[name + "_err"], table[count].astype(float)
        x_ref, e_ref, n_ref = (a.sel(M=ref, drop=True) for a in (x, e, n))
        var = e ** 2 + e_ref ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            dof = var ** 2 / (e ** 4 / (n - 1) + e_ref ** 4 / (n_ref - 1))
        out[name + "_shift"] = x - x_ref
        out[name + "_err"] = np.sqrt(var)
        out[name + "_dof"] = dof
        out[name + "_tested"] = (n >= MIN_REPLICAS) & (n_ref >= MIN_REPLICAS)
        out[name + "_ref"] = x_ref.broadcast_like(x)
    return xr.Dataset(out)


def _paired_stats(sums: xr.Dataset) -> xr.Dataset:
    """Per phase: shift, err, dof, tested mask and the reference mean, from `paired_lazy`."""
    out = {}
    for name, _, _ in PHASES:
        n = sums[name + "_pairs"]
        se, st = sums[name + "_shift_se"], sums[name + "_shift_se_time"]
        out[name + "_shift"] = sums[name + "_shift"]
        out[name + "_err"] = quoted_error(se, st)
        out[name + "_dof"] = (n - 1).astype(float)
        out[name + "_tested"] = n >= MIN_REPLICAS
        out[name + "_ref"] = sums[name + "_ref"]
    return xr.Dataset(out)


def _verdicts(stats: xr.Dataset, ref: float, test: str, units: dict) -> xr.Dataset:
    """The output of `shift_with_M` from the per-phase statistics ``stats``; ``units``: the
    densities' unit attributes."""
    out = {}
    for name, _, phase in PHASES:
        shift, ref_rho = stats[name + "_shift"], stats[name + "_ref"]
        err = stats[name + "_err"].where(np.isfinite(shift))
        tested = stats[name + "_tested"] & np.isfinite(shift) & np.isfinite(err)
        p = xr.apply_ufunc(_p_value, shift, err, stats[name + "_dof"]).where(tested)
        is_ref = stats["M"] == ref
        verdict = xr.where(p < SIGNIFICANCE, "beyond_errors", "within_errors")
        verdict = xr.where(tested, verdict, "too_few_replicas")
        verdict = xr.where(np.isfinite(shift), verdict, "not_resolved")
        verdict = xr.where(is_ref, "reference", verdict).transpose(*shift.dims)
        named = {
            "_shift": (shift, dict(long_name=f"{phase} density at M minus at M = {ref:g} "
                                             f"({test})", **units)),
            "_shift_err": (err, dict(long_name=f"error of the {phase} shift", **units)),
            "_shift_rel": (shift / ref_rho, dict(
                long_name=f"{phase} shift relative to the density at M = {ref:g}", units="1")),
            "_shift_rel_err": (err / abs(ref_rho), dict(
                long_name=f"error of the relative {phase} shift", units="1")),
            "_shift_p_value": (p, dict(
                long_name=f"two-sided p-value of the {phase} shift (NaN: untested)", units="1")),
        }
        for suffix, (value, attrs) in named.items():
            value = value.where(~is_ref).transpose(*shift.dims)
            value.attrs = attrs     # only these: the operands' attributes do not apply
            out[name + suffix] = value
        verdict = verdict.astype(str)
        verdict.attrs = dict(long_name=f"whether M moves the {phase} density beyond its errors: "
                                       f"p < {SIGNIFICANCE:g} ({', '.join(VERDICTS)})")
        out[name + "_shift_verdict"] = verdict
    return xr.Dataset(out, attrs=dict(reference_M=ref, test=test, significance=SIGNIFICANCE,
                                      min_replicas=MIN_REPLICAS))


def shift_with_M(data: xr.Dataset, reference: float | None = None, *,
                 sums: xr.Dataset | None = None) -> xr.Dataset | None:
    """Shift of the liquid and vapour densities with M against the reference M, and its test.

    Args:
        data: a sweep dataset (T, M, replica: the paired test) or a coexistence table (T, M)
            with ``rho_liquid``, ``rho_gas``, their ``_err``, ``n_ok`` and
            ``n_vapour_resolved`` (Welch's test).
        reference: the M compared against (nearest in the data); default the smallest.
        sums: `paired_lazy` of ``data`` already computed (`warpvdw.analysis.analyze` computes
            it in its one pass over the sweep).

    Returns:
        None with fewer than two M; else a Dataset over (temperature, M) with, for
        ``rho_liquid`` and ``rho_gas``: ``*_shift`` (mass density, rho(M) - rho(M_ref)),
        ``*_shift_err`` (same units), ``*_shift_rel`` (shift / rho(M_ref), 1) with its
        ``*_shift_rel_err``, ``*_shift_p_value`` (NaN where untested) and
        ``*_shift_verdict`` (str, one of VERDICTS); attributes ``reference_M``, ``test``,
        ``significance`` and ``min_replicas``.
    """
    if "M" not in data.dims or data.sizes["M"] < 2:
        return None
    if REPLICA in data.dims:
        if sums is None:
            sums = paired_lazy(data, reference).compute()
        return _verdicts(_paired_stats(sums), float(sums.attrs["reference_M"]), PAIRED,
                         _density_units(data))
    ref = reference_M(data["M"].values, reference)
    return _verdicts(_welch_stats(data, ref), ref, WELCH, _density_units(data))


def pair_sweeps(reference: xr.Dataset, other: xr.Dataset) -> xr.Dataset:
    """The smallest M of the sweep dataset ``reference`` joined along M with every M of
    ``other`` (both (T, M, replica), as `warpvdw.open_sweep` gives them), for the paired test
    of `shift_with_M` across two sweeps: M = 0 of one capillary form against M > 0 of the
    other (M = 0 is the same physics in both), or two runs that differ only in M. Replica k
    pairs with replica k, so both must have the same replicas, seeds and temperatures.

    Returns:
        A dataset of `VARIABLES` over (temperature, M, replica), the reference M first.
    Raises:
        ValueError: one line naming what does not pair (the reference M also in ``other``,
            other replicas or seeds, other temperatures).
    """
    M_ref = _refuse_overlap_or_other_temperatures(reference, other, "sweeps")

    def seeds(ds):
        return ds["seed"].isel(temperature=0, M=0).values.tolist() if "seed" in ds else None

    if reference.sizes[REPLICA] != other.sizes[REPLICA] or seeds(reference) != seeds(other):
        raise ValueError("other: the replicas do not pair (different replica counts or seeds); "
                         "allowed: the same replicas and seeds")
    return xr.concat([reference.sel(M=[M_ref])[list(VARIABLES)], other[list(VARIABLES)]], "M",
                     join="exact")


def _refuse_overlap_or_other_temperatures(reference, other, what: str) -> float:
    """The reference M of ``reference``; ValueError where it is also in ``other`` or the
    two do not have the same temperatures (``what``: 'sweeps' or 'tables')."""
    M_ref = reference_M(reference["M"].values)
    if M_ref in other["M"].values:
        raise ValueError(f"other: M = {M_ref:g} is in both {what}; allowed: the other "
                         f"{what[:-1]} without the reference M")
    temps, ref_temps = other["temperature"].values, reference["temperature"].values
    if not np.array_equal(temps, ref_temps):
        raise ValueError(f"other: temperatures {temps.tolist()}, the reference's "
                         f"{ref_temps.tolist()}; allowed: the same temperatures")
    return M_ref


def join_tables(reference: xr.Dataset, other: xr.Dataset) -> xr.Dataset:
    """The smallest M of the coexistence table ``reference`` joined along M with every M of
    the table ``other`` (both over (temperature, M), as `coexistence_table` gives them or
    `warpvdw.analysis.report.read_tables` reads them back), for Welch's unpaired test of
    `shift_with_M` between two runs whose replicas do not pair: other boxes (each run's
    ``n_particles: auto`` sized for its own M) or other seeds.

    Returns:
        A dataset over (temperature, M) of the densities, their ``_err`` and the counts of
        replicas whose phase is a result (`PHASES`), the reference M first.
    Raises:
        ValueError: one line naming what does not join (a column missing, the reference M
            also in ``other``, other temperatures).
    """
    names = [v for name, count, _ in PHASES for v in (name, name + "_err", count)]
    for which, table in (("reference", reference), ("other", other)):
        missing = [name for name in names if name not in table]
        if missing:
            raise ValueError(f"{which} table: no {', '.join(missing)}; allowed: a coexistence "
                             f"table of `warpvdw analyze` (columns {', '.join(names)})")
    M_ref = _refuse_overlap_or_other_temperatures(reference, other, "tables")
    return xr.concat([reference.sel(M=[M_ref])[names], other[names]], "M", join="exact")


def n_tested(shifts: xr.Dataset | None) -> int:
    """How many (T, M, phase) shifts of ``shifts`` were tested (a finite p-value)."""
    if shifts is None:
        return 0
    return sum(int(np.isfinite(shifts[name + "_shift_p_value"]).sum()) for name, _, _ in PHASES)


def beyond_errors(shifts: xr.Dataset | None, family_wise: bool = False
                  ) -> list[tuple[float, str, list[float]]]:
    """[(M, phase, [T, ...]), ...]: where ``shifts`` (`shift_with_M`) finds M moving a bulk
    density beyond its errors, point by point (p < SIGNIFICANCE, the verdicts) or, with
    ``family_wise``, at Bonferroni's p < SIGNIFICANCE / k over all k tested points; empty for
    None or where no tested shift is beyond."""
    if shifts is None:
        return []
    level = SIGNIFICANCE / max(n_tested(shifts), 1) if family_wise else SIGNIFICANCE
    found = []
    for M in shifts["M"].values:
        for name, _, phase in PHASES:
            p = shifts[name + "_shift_p_value"].sel(M=M)
            temps = [float(T) for T in p["temperature"].values[p.values < level]]
            if temps:
                found.append((float(M), phase, temps))
    return found
