"""Tests of warpvdw.eos: van der Waals equation of state, spinodal and Maxwell coexistence.

The checks are independent of the implementation: the pressure, chemical potential and their
derivatives are re-derived here from eq. 2 of the paper, the equal-area rule is checked by
numerical quadrature, the spinodal by a generic polynomial root finder, and the coexistence
curve against Lekner's exact parametric solution of the van der Waals Maxwell construction
(Am. J. Phys. 50, 161 (1982)), re-derived below.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from warpvdw import eos
from warpvdw.eos import Coexistence, VanDerWaals

A, B, KB = 2.0, 0.5, 1.0
TC = 8 * A / (27 * B * KB)  # 32/27
RHOC = 1 / (3 * B)  # 2/3
PC = A / (27 * B**2)  # 8/27


# ---------------------------------------------------------------- independent formulas
def p_ref(rho, T, a=A, b=B, kb=KB):
    return rho * kb * T / (1 - rho * b) - a * rho**2


def mu_ref(rho, T, a=A, b=B, kb=KB):
    """Chemical potential per unit mass, up to a function of T."""
    return kb * T * (np.log(rho / (1 - rho * b)) + 1 / (1 - rho * b)) - 2 * a * rho


def dp_ref(rho, T, a=A, b=B, kb=KB):
    return kb * T / (1 - rho * b) ** 2 - 2 * a * rho


def d2p_ref(rho, T, a=A, b=B, kb=KB):
    return 2 * kb * T * b / (1 - rho * b) ** 3 - 2 * a


def lekner(y):
    """Exact coexistence of the default fluid, parametrised by y = ln(u_g/u_l)/2 with
    u = 1/(rho b) - 1 the free volume. Equal p and mu give u_g u_l = U^2 with
    U = (sinh y cosh y - y)/(y cosh y - sinh y), u_g = U e^y, u_l = U e^-y and
    kb T b / a = (1 - x_g)(1 - x_l)(x_g + x_l), x = rho b. Returns (T, rho_g, rho_l)."""
    y = float(y)
    if y < 1:  # series of numerator and denominator divided by y^3 (no cancellation)
        num = sum(4.0**k * y ** (2 * k - 2) / math.factorial(2 * k + 1) for k in range(1, 20))
        den = sum(2.0 * k * y ** (2 * k - 2) / math.factorial(2 * k + 1) for k in range(1, 20))
        U = num / den
        xl, xg = 1 / (1 + U * math.exp(-y)), 1 / (1 + U * math.exp(y))
    else:
        E = math.exp(-2 * y)
        ul = ((1 - E * E) / 2 - 2 * y * E) / ((y - 1) + (y + 1) * E)
        xl, xg = 1 / (1 + ul), E / (E + ul)
    t = (1 - xg) * (1 - xl) * (xg + xl)
    return A * t / (KB * B), xg / B, xl / B


TEMPS = [0.2, 0.3, 0.5, 0.8, 1.0, 1.1, 1.18, TC * (1 - 1e-4), TC * (1 - 1e-6)]


# ---------------------------------------------------------------- equation of state
def test_equation_of_state_pieces():
    f = VanDerWaals()
    rho = np.array([0.01, 0.3, 2 / 3, 1.2, 1.9])
    T = np.array([0.2, 0.8, 1.0, 1.5, 3.0])
    np.testing.assert_allclose(f.pressure(rho, T), p_ref(rho, T), rtol=1e-14)
    np.testing.assert_allclose(f.repulsive_pressure(rho, T), rho * T / (1 - rho / 2), rtol=1e-14)
    np.testing.assert_allclose(f.cohesive_pressure(rho), -2 * rho**2, rtol=1e-14)
    np.testing.assert_allclose(
        f.repulsive_pressure(rho, T) + f.cohesive_pressure(rho), f.pressure(rho, T), rtol=1e-13
    )
    np.testing.assert_allclose(eos.pressure(rho, T), p_ref(rho, T), rtol=1e-14)
    # eq. 11 and its inverse
    u = f.internal_energy(T, rho)
    np.testing.assert_allclose(u, T - 2 * rho, rtol=1e-14)
    np.testing.assert_allclose(f.temperature(u, rho), T, rtol=1e-14)
    # isothermal derivative against central differences
    h = 1e-6
    fd = (p_ref(rho + h, T) - p_ref(rho - h, T)) / (2 * h)
    np.testing.assert_allclose(f.dp_drho(rho, T), fd, rtol=1e-7)
    assert isinstance(f.pressure(0.5, 1.0), float)


def test_chemical_potential_is_thermodynamically_consistent():
    """Gibbs-Duhem at fixed T: d mu / d rho = (1/rho) dp/drho (validates mu_ref and the API)."""
    f = VanDerWaals(a=1.3, b=0.7, kb=0.9)
    rho = np.array([1e-4, 0.05, 0.4, 0.9, 1.3])
    T = 0.6
    h = 1e-6 * rho
    fd = (mu_ref(rho + h, T, 1.3, 0.7, 0.9) - mu_ref(rho - h, T, 1.3, 0.7, 0.9)) / (2 * h)
    np.testing.assert_allclose(fd, dp_ref(rho, T, 1.3, 0.7, 0.9) / rho, rtol=1e-6)
    np.testing.assert_allclose(f.chemical_potential(rho, T), mu_ref(rho, T, 1.3, 0.7, 0.9), rtol=1e-13)


# ---------------------------------------------------------------- critical point
def test_default_critical_point():
    Tc, rc, pc = eos.critical_point()
    assert Tc == pytest.approx(32 / 27, rel=1e-15)
    assert rc == pytest.approx(2 / 3, rel=1e-15)
    assert pc == pytest.approx(8 / 27, rel=1e-15)


@pytest.mark.parametrize("a,b,kb", [(3.7, 0.8, 1.3), (0.25, 2.0, 0.5)])
def test_scaled_fluid_critical_point(a, b, kb):
    f = VanDerWaals(a=a, b=b, kb=kb)
    Tc, rc, pc = f.critical_temperature, f.critical_density, f.critical_pressure
    assert Tc == pytest.approx(8 * a / (27 * b * kb), rel=1e-14)
    assert rc == pytest.approx(1 / (3 * b), rel=1e-14)
    assert pc == pytest.approx(a / (27 * b * b), rel=1e-14)
    assert eos.critical_point(f) == (Tc, rc, pc)
    # the definition of the critical point: inflection with zero slope on the critical isotherm
    assert abs(dp_ref(rc, Tc, a, b, kb)) < 1e-12 * 2 * a * rc
    assert abs(d2p_ref(rc, Tc, a, b, kb)) < 1e-12 * 2 * a
    assert p_ref(rc, Tc, a, b, kb) == pytest.approx(pc, rel=1e-13)


# ---------------------------------------------------------------- spinodal
@pytest.mark.parametrize("T", TEMPS)
def test_spinodal(T):
    f = VanDerWaals()
    lo, hi = f.spinodal(T)
    assert isinstance(lo, float) and isinstance(hi, float)
    # dp/drho = 0, relative to the size of the cancelling terms
    for r in (lo, hi):
        assert abs(dp_ref(r, T)) <= 1e-12 * 2 * A * r
    # a generic root finder on 2 a rho (1 - rho b)^2 - kb T = 0
    roots = np.roots([2 * A * B * B, -4 * A * B, 2 * A, -KB * T])
    roots = np.sort(roots[np.abs(roots.imag) < 1e-6 * np.abs(roots)].real)
    roots = roots[(roots > 0) & (roots < 1 / B)]
    if T < TC * (1 - 1e-3):  # np.roots is not accurate for the near-double root at T_c
        np.testing.assert_allclose([lo, hi], roots, rtol=1e-9)
    # they bracket rho_c, p is a local max at lo and a local min at hi
    assert 0 < lo < RHOC < hi < 1 / B
    assert d2p_ref(lo, T) < 0 < d2p_ref(hi, T)
    # and lie inside the binodal
    c = f.coexistence(T)
    assert c.rho_gas < lo and hi < c.rho_liquid
    assert f.dp_drho(lo, T) == pytest.approx(0.0, abs=1e-12)


def test_spinodal_at_and_above_tc():
    lo, hi = eos.spinodal(TC)
    assert lo == pytest.approx(RHOC, rel=1e-7) and hi == pytest.approx(RHOC, rel=1e-7)
    with pytest.raises(ValueError, match="critical temperature"):
        eos.spinodal(TC * 1.01)
    with pytest.raises(ValueError, match="> 0"):
        eos.spinodal(0.0)


# ---------------------------------------------------------------- coexistence
def test_reference_point_T08():
    c = eos.coexistence(0.8)
    assert isinstance(c, Coexistence)
    assert c.rho_liquid == pytest.approx(1.457, abs=1e-3)
    assert c.rho_gas == pytest.approx(0.072, abs=1e-3)
    assert all(isinstance(v, float) for v in c)


@pytest.mark.parametrize("T", TEMPS)
def test_equal_pressure_and_chemical_potential(T):
    c = eos.coexistence(T)
    rg, rl, p = c
    assert 0 < rg < RHOC < rl < 1 / B
    pg, pl = p_ref(rg, T), p_ref(rl, T)
    # p_l is a difference of two O(a rho_l^2) terms; that is the float64 floor of the check
    scale = max(abs(p), A * rl**2)
    assert abs(pl - pg) <= 1e-10 * scale
    assert abs(pg - p) <= 1e-10 * p
    if T >= 0.5:
        assert abs(pl - pg) <= 1e-10 * p
    # mu: an error delta in mu_gas is a relative error delta / (kb T) in rho_gas
    assert abs(mu_ref(rl, T) - mu_ref(rg, T)) <= 1e-10 * KB * T


@pytest.mark.parametrize("y", [1e-3, 0.05, 0.3, 1.0, 2.0, 4.0, 7.0, 10.0])
def test_matches_exact_parametric_solution(y):
    T, rg, rl = lekner(y)
    assert 0 < T < TC
    c = eos.coexistence(T)
    assert c.rho_gas == pytest.approx(rg, rel=1e-9)
    assert c.rho_liquid == pytest.approx(rl, rel=1e-9)
    assert c.pressure == pytest.approx(p_ref(rg, T), rel=1e-9)


@pytest.mark.parametrize("T", [0.3, 0.5, 0.8, 1.0, 1.15, 1.18])
def test_equal_area_rule_by_quadrature(T):
    c = eos.coexistence(T)
    vg, vl = 1 / c.rho_gas, 1 / c.rho_liquid
    lo, hi = eos.spinodal(T)
    # integrate p dv in w = ln v (v spans up to 4 decades), split at the spinodal volumes
    pts = [math.log(vl), math.log(1 / hi), math.log(1 / lo), math.log(vg)]
    integral = 0.0
    for w0, w1 in zip(pts[:-1], pts[1:]):
        val, err = quad(lambda w: p_ref(math.exp(-w), T) * math.exp(w), w0, w1,
                        epsabs=1e-14, epsrel=1e-12, limit=200)
        integral += val
    rect = c.pressure * (vg - vl)
    assert integral == pytest.approx(rect, rel=1e-8)
    # the check is discriminating: a 1e-6 relative error in the pressure would fail it
    assert abs(integral - c.pressure * (1 + 1e-6) * (vg - vl)) > 1e-8 * abs(rect)


def test_critical_exponent_one_half():
    """Mean-field: rho_l - rho_g = 4 rho_c sqrt(1 - T/T_c) (1 + O(1 - T/T_c))."""
    def width(eps):
        c = eos.coexistence(TC * (1 - eps))
        return c.rho_liquid - c.rho_gas, c

    for eps in (1e-4, 1e-6):
        w1, c1 = width(eps)
        w2, _ = width(4 * eps)
        assert w1 / w2 == pytest.approx(0.5, rel=5 * eps)
        assert w1 / (RHOC * math.sqrt(eps)) == pytest.approx(4.0, rel=5 * eps)
        # both densities tend to rho_c and the pressure to p_c with slope dp/dT = 4 p_c / T_c
        assert (c1.rho_liquid + c1.rho_gas) / 2 == pytest.approx(RHOC, rel=5 * eps)
        assert c1.pressure == pytest.approx(PC * (1 - 4 * eps), rel=10 * eps**2 + 1e-14)


def test_close_to_critical_and_low_temperature_converge():
    for T in (TC * (1 - 1e-6), TC * (1 - 1e-9), TC * (1 - 1e-12), 0.2, 0.05):
        rg, rl, p = eos.coexistence(T)
        assert np.isfinite([rg, rl, p]).all() and 0 < rg < rl
        assert abs(mu_ref(rl, T) - mu_ref(rg, T)) <= 1e-10 * KB * T
        assert abs(p_ref(rl, T) - p_ref(rg, T)) <= 1e-10 * A * rl**2
    rg, rl, p = eos.coexistence(0.2)
    assert rg < 1e-5  # nearly ideal vapour: p = rho_g kb T to leading order
    assert p == pytest.approx(rg * KB * 0.2, rel=1e-6)


# ---------------------------------------------------------------- vectorisation
def test_vectorised_matches_scalar_loop():
    T = np.array([[0.2, 0.45, 0.8], [1.0, 1.17, TC * (1 - 1e-6)]])
    c = eos.coexistence(T)
    lo, hi = eos.spinodal(T)
    for arr in (*c, lo, hi):
        assert isinstance(arr, np.ndarray) and arr.shape == T.shape and arr.dtype == np.float64
    for idx in np.ndindex(T.shape):
        cs = eos.coexistence(float(T[idx]))
        ls, hs = eos.spinodal(float(T[idx]))
        np.testing.assert_allclose([c.rho_gas[idx], c.rho_liquid[idx], c.pressure[idx]], list(cs), rtol=1e-13)
        np.testing.assert_allclose([lo[idx], hi[idx]], [ls, hs], rtol=1e-14)
    # lists and 0-d arrays
    assert eos.coexistence([0.8, 0.9]).rho_gas.shape == (2,)
    assert isinstance(eos.coexistence(np.float64(0.8)).rho_gas, float)
    assert isinstance(eos.coexistence(np.array(0.8)).pressure, float)
    # broadcasting in the pointwise functions
    assert eos.pressure(np.ones((3, 1)), np.ones(4)).shape == (3, 4)


# ---------------------------------------------------------------- corresponding states
@pytest.mark.parametrize("a,b,kb", [(3.0, 0.25, 2.0), (0.7, 1.6, 0.4)])
def test_law_of_corresponding_states(a, b, kb):
    """rho b, kb T b / a and p b^2 / a are universal: fluid (a, b, kb) at T equals the default
    fluid at T0 = (kb b / a) / (KB B / A) T with rho scaled by B / b and p by (a/b^2)/(A/B^2)."""
    f = VanDerWaals(a=a, b=b, kb=kb)
    T0 = np.array([0.25, 0.8, 1.1, 1.18])
    T = T0 * (KB * B / A) / (kb * b / a)
    c, c0 = f.coexistence(T), eos.coexistence(T0)
    np.testing.assert_allclose(c.rho_gas * b / B, c0.rho_gas, rtol=1e-12)
    np.testing.assert_allclose(c.rho_liquid * b / B, c0.rho_liquid, rtol=1e-12)
    np.testing.assert_allclose(c.pressure * (b**2 / a) / (B**2 / A), c0.pressure, rtol=1e-12)
    # and the scaled fluid's own coexistence conditions hold
    assert np.all(np.abs(mu_ref(c.rho_liquid, T, a, b, kb) - mu_ref(c.rho_gas, T, a, b, kb)) <= 1e-10 * kb * T)
    lo, hi = f.spinodal(T)
    np.testing.assert_allclose(dp_ref(lo, T, a, b, kb), 0, atol=1e-12 * a / b)
    np.testing.assert_allclose(dp_ref(hi, T, a, b, kb), 0, atol=1e-12 * a / b)


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize("T", [TC, TC * (1 + 1e-12), 2.0, np.inf, [0.8, 1.3]])
def test_no_coexistence_at_or_above_tc(T):
    with pytest.raises(ValueError, match="no coexistence at or above the critical temperature T_c"):
        eos.coexistence(T)


@pytest.mark.parametrize("T", [0.0, -0.5, [0.8, -1.0]])
def test_nonpositive_temperature(T):
    with pytest.raises(ValueError, match="temperature must be > 0"):
        eos.coexistence(T)


def test_nan_temperature():
    with pytest.raises(ValueError, match="NaN"):
        eos.coexistence(float("nan"))


@pytest.mark.parametrize("field", ["a", "b", "kb"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), float("nan"), "x"])
def test_invalid_parameters(field, bad):
    with pytest.raises(ValueError, match=rf"\b{field} must be .*0 < {field}"):
        VanDerWaals(**{field: bad})


def test_fluid_is_frozen_and_stores_floats():
    f = VanDerWaals(a=3, b=1, kb=2)
    assert (f.a, f.b, f.kb) == (3.0, 1.0, 2.0) and isinstance(f.a, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.a = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------- report
def test_theory_report():
    text = eos.theory_report(0.8)
    c = eos.coexistence(0.8)
    lo, hi = eos.spinodal(0.8)
    assert len(text.splitlines()) >= 5
    for value in (TC, RHOC, PC, lo, hi, c.rho_gas, c.rho_liquid, c.pressure):
        assert f"{value:.10g}" in text
    assert "T_c" in text and "rho_gas" in text and "rho_liquid" in text
    scaled = VanDerWaals(a=3.0, b=0.25)
    assert f"{scaled.critical_temperature:.10g}" in eos.theory_report(1.0, fluid=scaled)
    hot = eos.theory_report(1.5)
    assert "no liquid-vapour coexistence" in hot
    with pytest.raises(ValueError, match="> 0"):
        eos.theory_report(0.0)
