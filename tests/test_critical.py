"""warpvdw.analysis.critical: the critical point from trusted coexistence points, or a refusal."""

import numpy as np
import pytest
import xarray as xr

from warpvdw.analysis.critical import estimate_critical_point
from warpvdw.eos import VanDerWaals

FLUID = VanDerWaals()
TC, RHOC = FLUID.critical_temperature, FLUID.critical_density


def table(T, liquid, gas, err=0.003, n=6):
    """A coexistence table (one M) with the columns the fit reads."""
    T = np.asarray(T, float)
    liquid, gas = np.asarray(liquid, float), np.asarray(gas, float)

    def col(v):
        return xr.DataArray(np.broadcast_to(np.asarray(v, float), T.shape)[:, None],
                            dims=("temperature", "M"), coords={"temperature": T, "M": [1.0]})

    return xr.Dataset(dict(diameter=col((liquid + gas) / 2), order_parameter=col(liquid - gas),
                           diameter_err=col(err / np.sqrt(2)), order_parameter_err=col(err * np.sqrt(2)),
                           n_both=col(n)))


def binodal(T, noise=0.0, seed=0):
    c = FLUID.coexistence(np.asarray(T, float))
    rng = np.random.default_rng(seed)
    return (c.rho_liquid + noise * rng.standard_normal(len(T)),
            c.rho_gas + noise * rng.standard_normal(len(T)))


@pytest.mark.parametrize("T", [np.linspace(0.5, 1.15, 11), np.linspace(0.8, 1.1, 7)])
def test_exact_binodal_gives_the_exact_critical_point(T):
    """The default (corrected) form on the exact van der Waals binodal: T_c within 0.1 % of
    32/27 and rho_c within 1 % of 2/3, with errors that cover them."""
    fit = estimate_critical_point(table(T, *binodal(T, noise=0.002)), M=1.0)
    assert fit.success, fit.message
    assert abs(fit.T_c / TC - 1) < 1e-3 and abs(fit.rho_c / RHOC - 1) < 1e-2
    assert abs(fit.T_c - TC) < 3 * fit.T_c_err + 1e-4
    assert abs(fit.rho_c - RHOC) < 3 * fit.rho_c_err + 1e-4
    assert "beta = 0.5 fixed" in fit.model


def test_the_issue_quench_numbers_are_refused():
    """The three 'ok' points of the issue (liquid 1.47, 1.10, 0.649 at T = 0.75, 0.8, 0.85,
    vapour near the floor) once gave T_c = 0.860 +- 0.003 'ok'. Too few temperatures for any
    form: refused, and the message says what is missing."""
    T = [0.75, 0.8, 0.85]
    for form in ("corrected", "leading"):
        fit = estimate_critical_point(table(T, [1.475, 1.10, 0.649], [0.365, 0.289, 0.318]),
                                      form=form)
        assert not fit.success and fit.message.startswith("refused: needs trusted points")
        assert "has 3" in fit.message and np.isnan(fit.T_c)


def test_pinned_at_the_highest_temperature_is_refused():
    """An order parameter that does not close towards T_c: the fit puts T_c on its bound."""
    T = np.linspace(0.6, 1.0, 6)
    liquid, gas = binodal(T)
    liquid = liquid.copy()
    liquid[-1] = gas[-1] + 0.002       # the last point has (almost) no contrast at all
    fit = estimate_critical_point(table(T, liquid, gas, err=0.03))
    assert not fit.success and "pinned at the highest trusted temperature" in fit.message
    assert np.isnan(fit.T_c) and np.isnan(fit.T_c_err)


def test_a_far_extrapolation_is_refused():
    """Points only at 0.5-0.62 say little about T_c = 1.185: the extrapolation beyond the
    data exceeds their span."""
    T = np.linspace(0.5, 0.62, 6)
    fit = estimate_critical_point(table(T, *binodal(T)), form="leading")
    assert not fit.success
    assert "extrapolation" in fit.message or "span" in fit.message


def test_a_bad_point_that_moves_T_c_is_refused():
    """One point far off the trend (a coarsening replica's liquid at the top temperature):
    leaving it out moves T_c by many of its errors, or chi^2 refuses the model."""
    T = np.linspace(0.6, 1.1, 11)
    liquid, gas = binodal(T, noise=0.001)
    liquid[-1] -= 0.08
    fit = estimate_critical_point(table(T, liquid, gas, err=0.001, n=16))
    assert not fit.success
    assert "unstable" in fit.message or "does not describe" in fit.message


def test_too_narrow_a_temperature_range_is_refused():
    T = np.linspace(0.80, 0.86, 6)
    fit = estimate_critical_point(table(T, *binodal(T)))
    assert not fit.success and "span" in fit.message
