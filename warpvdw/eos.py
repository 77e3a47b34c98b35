"""Van der Waals equation of state in mass-density form, and its liquid-vapour coexistence.

Charles and Daivis, "Smooth Particle Methods for Vapour Liquid Coexistence", eq. 2 and eq. 11:

    p(rho, T) = rho kb T / (1 - rho b) - a rho^2          (eq. 2)
    T         = (u + a rho) / kb,   i.e.  u = kb T - a rho   (eq. 11)

Units: the reduced units of the paper. ``rho`` is a mass density (mass per unit volume, particle
mass m = 1), ``b`` an excluded volume per unit mass (so 0 <= rho < 1/b), ``a`` the attraction
constant (energy x volume / mass^2), ``kb`` Boltzmann's constant per unit mass, ``T`` a
temperature, ``u`` a specific internal energy (energy per unit mass) and ``p`` a pressure
(energy per unit volume). Defaults a = 2, b = 0.5, kb = 1 give

    T_c = 8 a / (27 b kb) = 32/27,   rho_c = 1 / (3 b) = 2/3,   p_c = a / (27 b^2) = 8/27.

Every method is vectorised over NumPy arrays (float64, broadcasting); scalars in give Python
floats out, arrays in give arrays of the broadcast shape.

Coexistence (Maxwell equal-area construction) is solved in the reduced variables
x = rho b and t = kb T b / a, in which the fluid is parameter free (law of corresponding states):

    P = p b^2 / a = t x / (1 - x) - x^2,
    M = mu b / a  = t [ln(x / (1 - x)) + 1 / (1 - x)] - 2 x      (+ a function of t only).

The two conditions P(x_g) = P(x_l) and M(x_g) = M(x_l) are divided by x_l - x_g (which is
nonzero on the non-trivial branch) and written with exact divided differences, so no
cancellation happens near the critical point where x_l - x_g -> 0; they are then solved by
Newton's method with the analytic Jacobian in the unknowns lambda = ln(x / (1 - x)) of both
phases (the logit keeps 0 < x < 1 and resolves gas densities down to the float64 range).
The initial guess is the mean-field expansion about the critical point for
epsilon = 1 - T/T_c < 0.3 and, below, the low-temperature asymptote (liquid at p = 0, ideal gas
with the liquid's chemical potential). Steps are kept on the stable side of the spinodals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "VanDerWaals",
    "Coexistence",
    "DEFAULT_FLUID",
    "pressure",
    "spinodal",
    "coexistence",
    "critical_point",
    "theory_report",
]

_X_C = 1.0 / 3.0  # reduced critical density rho_c b (reduced T_c = 8/27, p_c = 1/27)

_EPS_SWITCH = 0.3  # 1 - T/T_c above which the low-temperature initial guess is used
_MAX_ITER = 60
_RES_TOL = 4.0e-15  # Newton stops when both (O(1)-scaled) residuals are below this
_STEP_TOL = 1.0e-14  # ... or when the step in lambda is below this (relative to max(1, |lambda|))
_ACCEPT_TOL = 1.0e-11  # residual a converged point must reach, otherwise RuntimeError
_SERIES_R = 0.25  # |r| below which atanh(r)/r is summed as a series
_SERIES_TERMS = 14


class Coexistence(NamedTuple):
    """Liquid-vapour coexistence at one temperature (or arrays of them, same shape as T).

    Attributes:
        rho_gas: density of the saturated vapour (mass / volume).
        rho_liquid: density of the saturated liquid (mass / volume).
        pressure: saturation (vapour) pressure (energy / volume).
    """

    rho_gas: float | np.ndarray
    rho_liquid: float | np.ndarray
    pressure: float | np.ndarray


def _out(x: np.ndarray) -> float | np.ndarray:
    """0-d results become Python floats, others stay float64 arrays."""
    x = np.asarray(x, dtype=np.float64)
    return float(x) if x.ndim == 0 else x


def _atanh_over(r: np.ndarray, atanh_r: np.ndarray, one_minus_r2: np.ndarray):
    """A(r) = atanh(r)/r and A'(r) = (1/(1 - r^2) - A(r))/r for 0 <= r < 1.

    ``atanh_r`` and ``one_minus_r2`` are supplied by the caller in cancellation-free form (r is
    close to 1 for the low-temperature liquid-gas pair); small r uses the Taylor series
    A = sum r^(2k)/(2k+1), A' = sum 2k r^(2k-1)/(2k+1), so that A(0) = 1 and A'(0) = 0.
    """
    small = r < _SERIES_R
    r2 = np.where(small, r * r, 0.0)
    s_a = np.zeros_like(r2)
    s_d = np.zeros_like(r2)
    for k in range(_SERIES_TERMS, 0, -1):
        s_a = s_a * r2 + 1.0 / (2 * k + 1)  # -> sum_{k>=1} r2^(k-1)/(2k+1)
        s_d = s_d * r2 + 2.0 * k / (2 * k + 1)  # -> sum_{k>=1} 2k r2^(k-1)/(2k+1)
    a_series = 1.0 + r2 * s_a
    d_series = np.where(small, r, 0.0) * s_d
    rs = np.where(small, 1.0, r)
    a_direct = atanh_r / rs
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # unused where 1 - r^2 ~ 0
        d_direct = (1.0 / one_minus_r2 - a_direct) / rs
    return np.where(small, a_series, a_direct), np.where(small, d_series, d_direct)


def _spinodal_reduced(eps: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduced spinodal densities (x_low, x_high) where dP/dx = 0, i.e. 2 x (1 - x)^2 = t.

    Trigonometric roots of the cubic x^3 - 2 x^2 + x - t/2 = 0: x_k = 2/3 + 2/3 cos(theta - 2 pi k/3)
    with 3 theta = arccos(27 t / 4 - 1), written as theta = (2/3) arcsin(sqrt(d/2)),
    d = (27/4)(t_c - t) = 2 eps, which is accurate near the critical point. The small root comes
    from Vieta's product x_low x_high x_big = t/2, which avoids cancellation at low t.
    """
    d = np.clip(2.0 * eps, 0.0, 2.0)
    theta = (2.0 / 3.0) * np.arcsin(np.sqrt(0.5 * d))
    x_big = (2.0 / 3.0) * (1.0 + np.cos(theta))
    x_high = (2.0 / 3.0) * (1.0 + np.cos(2.0 * np.pi / 3.0 - theta))
    x_low = t / (2.0 * x_high * x_big)
    return x_low, x_high


def _expit(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x = 1/(1 + e^-lam) and 1 - x, both to full relative precision."""
    e = np.exp(-np.abs(lam))
    pos = lam >= 0
    x = np.where(pos, 1.0 / (1.0 + e), e / (1.0 + e))
    one_minus = np.where(pos, e / (1.0 + e), 1.0 / (1.0 + e))
    return x, one_minus


def _logit(x: np.ndarray) -> np.ndarray:
    return np.log(x) - np.log1p(-x)


def _residual_jacobian(lam_g, lam_l, t):
    """Divided-difference coexistence residuals G = (G1, G2) and dG/d(lam_g, lam_l).

    G1 = [P(x_l) - P(x_g)] / (x_l - x_g) = t / q - 2 m
    G2 = [M(x_l) - M(x_g)] / (x_l - x_g) = t [A(r)/m + A(s)/(1 - m) + 1/q] - 2
    with m = (x_l + x_g)/2, h = (x_l - x_g)/2, q = (1 - x_g)(1 - x_l), r = h/m, s = h/(1 - m),
    A(r) = atanh(r)/r. Logarithms come from lambda directly and the 1/x_g singularities of the
    Jacobian are cancelled analytically, so everything stays finite even when x_g underflows.
    """
    xg, yg = _expit(lam_g)  # yg = 1 - xg
    xl, yl = _expit(lam_l)
    log_xg, log_yg = -np.logaddexp(0.0, -lam_g), -np.logaddexp(0.0, lam_g)
    log_xl, log_yl = -np.logaddexp(0.0, -lam_l), -np.logaddexp(0.0, lam_l)
    m = 0.5 * (xl + xg)
    h = 0.5 * (xl - xg)
    om = 0.5 * (yl + yg)  # 1 - m
    q = yg * yl
    r = h / m
    s = h / om
    # atanh(r) = ln(x_l/x_g)/2, 1 - r^2 = x_g x_l/m^2; atanh(s) = ln(y_g/y_l)/2, 1 - s^2 = q/om^2
    A_r, dA_r = _atanh_over(r, 0.5 * (log_xl - log_xg), xg * xl / (m * m))
    A_s, dA_s = _atanh_over(s, 0.5 * (log_yg - log_yl), q / (om * om))
    G1 = t / q - 2.0 * m
    G2 = t * (A_r / m + A_s / om + 1.0 / q) - 2.0
    # partial derivatives with respect to m and h
    dG1_dm = 2.0 * t * om / (q * q) - 2.0
    dG1_dh = 2.0 * t * h / (q * q)
    common = 1.0 / q + 2.0 * om / (q * q)  # regular part of dG2/dm, over t
    reg_h = dA_s / (om * om) + 2.0 * h / (q * q)  # regular part of dG2/dh, over t
    # gas-phase weights dm/dlam = x(1-x)/2; dh/dlam_l = +x_l(1-x_l)/2, dh/dlam_g = -x_g(1-x_g)/2
    wg = 0.5 * xg * yg
    wl = 0.5 * xl * yl
    # C_-/+ = -1/(x_g x_l) -/+ A'(r)/m^2 (the m- and h-derivatives of the A(r)/m term).
    # For r >= _SERIES_R, A'(r)/m^2 = m/(h x_g x_l) - A(r)/(h m), so that exactly
    # C_- = -1/(h x_g) + A(r)/(h m) and C_+ = 1/(h x_l) - A(r)/(h m).
    small = r < _SERIES_R
    xg_s = np.where(small, xg, 1.0)  # x_g is not small where the series branch is used
    dA_rs = np.where(small, dA_r, 0.0)
    Cm_series = -1.0 / (xg_s * xl) - dA_rs / (m * m)
    Cp_series = -1.0 / (xg_s * xl) + dA_rs / (m * m)
    Cm_wg = np.where(small, Cm_series * wg, -0.5 * yg / h + A_r / (h * m) * wg)
    Cp = np.where(small, Cp_series, 1.0 / (h * xl) - A_r / (h * m))
    J11 = (dG1_dm - dG1_dh) * wg
    J12 = (dG1_dm + dG1_dh) * wl
    J21 = t * (Cm_wg + (common - reg_h) * wg)
    J22 = t * (Cp + common + reg_h) * wl
    return G1, G2, J11, J12, J21, J22


def _initial_guess(eps: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Initial (lam_g, lam_l) from the critical expansion (eps < 0.3) or the low-T asymptote."""
    # Mean-field expansion of van der Waals coexistence about the critical point:
    # rho/rho_c = 1 + (2/5) eps -/+ (2 eps^(1/2) - (13/25) eps^(3/2)) + O(eps^2)
    se = np.sqrt(eps)
    half = 2.0 * se - 0.52 * eps * se
    xg_c = _X_C * (1.0 + 0.4 * eps - half)
    xl_c = _X_C * (1.0 + 0.4 * eps + half)
    # Low temperature: liquid at zero pressure, t/(1 - x) = x; gas ideal with the liquid's mu,
    # t (lam_g + 1) = M(x_l).
    tl = np.minimum(t, 0.2)
    disc = np.sqrt(1.0 - 4.0 * tl)
    xl_0 = 0.5 * (1.0 + disc)
    yl_0 = 2.0 * tl / (1.0 + disc)  # 1 - xl_0 without cancellation
    lam_l0 = np.log(xl_0) - np.log(yl_0)
    lam_g0 = lam_l0 + 1.0 / yl_0 - 2.0 * xl_0 / tl - 1.0
    near = eps < _EPS_SWITCH
    lam_g = np.where(near, _logit(np.clip(xg_c, 1e-300, 0.5)), lam_g0)
    lam_l = np.where(near, _logit(np.clip(xl_c, 0.0, 1.0 - 1e-16)), lam_l0)
    return lam_g, lam_l


def _coexistence_reduced(eps: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduced coexistence densities (x_g, x_l) for 0 < t < t_c (1-d arrays)."""
    x_lo, x_hi = _spinodal_reduced(eps, t)
    lam_slo = _logit(x_lo)
    # 1 - x_hi = sqrt(t / (2 x_hi)) exactly (from 2 x (1 - x)^2 = t), without cancellation
    lam_shi = np.log(x_hi) - 0.5 * np.log(t / (2.0 * x_hi))
    lam_g, lam_l = _initial_guess(eps, t)
    # start strictly on the stable side of each spinodal
    gap = lam_shi - lam_slo  # width of the unstable region
    lam_g = np.minimum(lam_g, lam_slo - 0.25 * gap)
    lam_l = np.maximum(lam_l, lam_shi + 0.25 * gap)
    active = np.ones(t.shape, dtype=bool)
    for _ in range(_MAX_ITER):
        G1, G2, J11, J12, J21, J22 = _residual_jacobian(lam_g, lam_l, t)
        active &= ~((np.abs(G1) <= _RES_TOL) & (np.abs(G2) <= _RES_TOL))
        if not active.any():
            break
        det = J11 * J22 - J12 * J21
        dg = -(J22 * G1 - J12 * G2) / det
        dl = -(J11 * G2 - J21 * G1) / det
        new_g = lam_g + dg
        new_l = lam_l + dl
        # never cross a spinodal: go half way towards it instead
        new_g = np.where(new_g >= lam_slo, 0.5 * (lam_g + lam_slo), new_g)
        new_l = np.where(new_l <= lam_shi, 0.5 * (lam_l + lam_shi), new_l)
        small = (np.abs(new_g - lam_g) <= _STEP_TOL * np.maximum(1.0, np.abs(lam_g))) & (
            np.abs(new_l - lam_l) <= _STEP_TOL * np.maximum(1.0, np.abs(lam_l))
        )
        lam_g = np.where(active, new_g, lam_g)
        lam_l = np.where(active, new_l, lam_l)
        active &= ~small
    G1, G2, *_ = _residual_jacobian(lam_g, lam_l, t)
    bad = ~((np.abs(G1) <= _ACCEPT_TOL) & (np.abs(G2) <= _ACCEPT_TOL))
    if bad.any():  # only for T/T_c below ~1e-150, where q^2 underflows
        raise RuntimeError(
            f"coexistence Newton iteration did not converge at reduced temperature(s) {t[bad]}"
        )
    xg, _ = _expit(lam_g)
    xl, _ = _expit(lam_l)
    return xg, xl


def _check_positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number in 0 < {name} < inf, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number in 0 < {name} < inf, got {value!r}")
    return v


@dataclass(frozen=True)
class VanDerWaals:
    """A van der Waals fluid in mass-density form (paper eq. 2 and eq. 11).

    Attributes:
        a: attraction constant, > 0 (energy x volume / mass^2).
        b: excluded volume per unit mass, > 0 (volume / mass); densities satisfy rho < 1/b.
        kb: Boltzmann constant per unit mass, > 0 (energy / (mass x temperature)).
    """

    a: float = 2.0
    b: float = 0.5
    kb: float = 1.0

    def __post_init__(self) -> None:
        for name in ("a", "b", "kb"):
            object.__setattr__(self, name, _check_positive(name, getattr(self, name)))

    # ----------------------------------------------------------------- equation of state
    def pressure(self, rho, T):
        """Pressure p = rho kb T / (1 - rho b) - a rho^2 (energy/volume); valid for 0 <= rho < 1/b."""
        rho = np.asarray(rho, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        return _out(rho * self.kb * T / (1.0 - rho * self.b) - self.a * rho * rho)

    def repulsive_pressure(self, rho, T):
        """Repulsive (kinetic + excluded volume) part rho kb T / (1 - rho b) (energy/volume)."""
        rho = np.asarray(rho, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        return _out(rho * self.kb * T / (1.0 - rho * self.b))

    def cohesive_pressure(self, rho):
        """Cohesive (attractive) part -a rho^2 (energy/volume)."""
        rho = np.asarray(rho, dtype=np.float64)
        return _out(-self.a * rho * rho)

    def temperature(self, u, rho):
        """Temperature from specific internal energy u (energy/mass), eq. 11: T = (u + a rho)/kb."""
        u = np.asarray(u, dtype=np.float64)
        rho = np.asarray(rho, dtype=np.float64)
        return _out((u + self.a * rho) / self.kb)

    def internal_energy(self, T, rho):
        """Specific internal energy (energy/mass), inverse of eq. 11: u = kb T - a rho."""
        T = np.asarray(T, dtype=np.float64)
        rho = np.asarray(rho, dtype=np.float64)
        return _out(self.kb * T - self.a * rho)

    def dp_drho(self, rho, T):
        """Isothermal derivative (dp/drho)_T = kb T / (1 - rho b)^2 - 2 a rho (energy/mass)."""
        rho = np.asarray(rho, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        return _out(self.kb * T / (1.0 - rho * self.b) ** 2 - 2.0 * self.a * rho)

    def chemical_potential(self, rho, T):
        """Chemical potential per unit mass (energy/mass), up to an additive function of T:

        mu = kb T [ln(rho / (1 - rho b)) + 1 / (1 - rho b)] - 2 a rho.
        """
        rho = np.asarray(rho, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        y = 1.0 - rho * self.b
        return _out(self.kb * T * (np.log(rho / y) + 1.0 / y) - 2.0 * self.a * rho)

    def free_energy_density(self, rho, T):
        """Helmholtz free energy per unit volume (energy/volume), up to a term linear in rho:
        f = rho kb T ln(rho / (1 - rho b)) - a rho^2, so that df/drho = `chemical_potential`."""
        rho = np.asarray(rho, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        return _out(rho * self.kb * T * np.log(rho / (1.0 - rho * self.b)) - self.a * rho * rho)

    def square_gradient_width(self, T, K: float) -> float:
        """Interface width of square-gradient theory with gradient coefficient K, in the tanh
        convention of eq. (4), w = (rho_l - rho_g) / (2 max |drho/dx|) (length).

        The planar profile of the functional int [f(rho) + (K/2) |grad rho|^2] dV obeys
        (K/2) (drho/dx)^2 = domega(rho) = f(rho) - f(rho_g) - mu_sat (rho - rho_g), so the
        steepest slope is sqrt(2 max domega / K). For a tanh profile w is exactly its width.
        Requires 0 < T < T_c and K > 0 (energy x length^2 x volume / mass^2)."""
        from scipy.optimize import minimize_scalar

        K = _check_positive("K", K)
        c = self.coexistence(float(T))
        rg, rl = float(c.rho_gas), float(c.rho_liquid)
        mu = float(self.chemical_potential(rg, T))
        f_g = float(self.free_energy_density(rg, T))

        def minus_domega(rho):
            return -(float(self.free_energy_density(rho, T)) - f_g - mu * (rho - rg))

        grid = np.linspace(rg, rl, 257)[1:-1]
        k = int(np.argmin([minus_domega(r) for r in grid]))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        best = minimize_scalar(minus_domega, bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-12 * rl})
        return (rl - rg) / (2.0 * math.sqrt(2.0 * -best.fun / K))

    # ----------------------------------------------------------------- critical point
    @property
    def critical_temperature(self) -> float:
        """T_c = 8 a / (27 b kb)."""
        return 8.0 * self.a / (27.0 * self.b * self.kb)

    @property
    def critical_density(self) -> float:
        """rho_c = 1 / (3 b) (mass/volume)."""
        return 1.0 / (3.0 * self.b)

    @property
    def critical_pressure(self) -> float:
        """p_c = a / (27 b^2) (energy/volume)."""
        return self.a / (27.0 * self.b * self.b)

    # ----------------------------------------------------------------- phase diagram
    def _reduced_temperature(self, T, *, allow_critical: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate T; return (T as float64 array, eps = 1 - T/T_c, t = kb T b / a)."""
        T = np.asarray(T, dtype=np.float64)
        Tc = self.critical_temperature
        if np.isnan(T).any():
            raise ValueError("temperature must be a number, got NaN")
        if (T <= 0.0).any():
            raise ValueError(f"temperature must be > 0, got min(T) = {T.min()!r}")
        above = (T > Tc) if allow_critical else (T >= Tc)
        if above.any():
            if allow_critical:
                raise ValueError(
                    f"no spinodal above the critical temperature T_c = {Tc!r} "
                    f"(a = {self.a}, b = {self.b}, kb = {self.kb}); got max(T) = {T.max()!r}"
                )
            raise ValueError(
                f"no coexistence at or above the critical temperature T_c = {Tc!r} "
                f"(a = {self.a}, b = {self.b}, kb = {self.kb}); got max(T) = {T.max()!r}"
            )
        eps = (Tc - T) / Tc
        t = self.kb * self.b * T / self.a
        return T, eps, t

    def spinodal(self, T):
        """Spinodal densities (rho_low, rho_high) (mass/volume) where (dp/drho)_T = 0.

        They are the two roots of kb T (1 - rho b)^-2 = 2 a rho in (0, 1/b) that bracket rho_c;
        between them the fluid is mechanically unstable. Requires 0 < T <= T_c (both equal rho_c
        at T_c); raises ValueError otherwise.
        """
        T, eps, t = self._reduced_temperature(T, allow_critical=True)
        x_lo, x_hi = _spinodal_reduced(eps, t)
        return _out(x_lo / self.b), _out(x_hi / self.b)

    def coexistence(self, T) -> Coexistence:
        """Liquid-vapour coexistence from the Maxwell equal-area construction.

        Solves p(rho_g, T) = p(rho_l, T) and mu(rho_g, T) = mu(rho_l, T) (Newton, analytic
        Jacobian, float64), vectorised over T. Requires 0 < T < T_c; raises ValueError otherwise.

        Returns:
            Coexistence(rho_gas, rho_liquid, pressure): densities (mass/volume) and the
            saturation pressure (energy/volume); floats for scalar T, arrays shaped like T
            otherwise. Relative accuracy ~1e-10 or better on all three (checked against the
            exact parametric solution from T_c (1 - 1e-15) down to 0.005 T_c). Below about
            0.005 T_c the vapour density is smaller than float64 can hold and comes back as a
            subnormal or 0.0; below about 1e-150 T_c the iteration overflows (RuntimeError).
        """
        T, eps, t = self._reduced_temperature(T, allow_critical=False)
        shape = T.shape
        with np.errstate(all="ignore"):  # extreme T only; convergence is checked explicitly
            xg, xl = _coexistence_reduced(eps.ravel(), t.ravel())
        rho_g = (xg / self.b).reshape(shape)
        rho_l = (xl / self.b).reshape(shape)
        # the vapour side of the pressure has no cancellation, even at low T
        p = (self.a / self.b**2) * (t.ravel() * xg / (1.0 - xg) - xg * xg).reshape(shape)
        return Coexistence(_out(rho_g), _out(rho_l), _out(p))


DEFAULT_FLUID = VanDerWaals()


def pressure(rho, T):
    """Pressure of the default fluid (a = 2, b = 0.5, kb = 1); see `VanDerWaals.pressure`."""
    return DEFAULT_FLUID.pressure(rho, T)


def spinodal(T):
    """Spinodal densities (rho_low, rho_high) of the default fluid; see `VanDerWaals.spinodal`."""
    return DEFAULT_FLUID.spinodal(T)


def coexistence(T) -> Coexistence:
    """Coexistence (rho_gas, rho_liquid, pressure) of the default fluid; see `VanDerWaals.coexistence`."""
    return DEFAULT_FLUID.coexistence(T)


def critical_point(fluid: VanDerWaals | None = None) -> tuple[float, float, float]:
    """(T_c, rho_c, p_c) of `fluid` (default fluid: 32/27, 2/3, 8/27)."""
    f = DEFAULT_FLUID if fluid is None else fluid
    return f.critical_temperature, f.critical_density, f.critical_pressure


def theory_report(T, fluid: VanDerWaals | None = None) -> str:
    """Human-readable mean-field (van der Waals) phase-diagram summary at temperature T.

    Lists the fluid parameters, the critical point, and at T the spinodal densities and the
    coexisting gas and liquid densities and saturation pressure (Maxwell construction). Above the
    critical temperature it says that there is no coexistence. Raises ValueError for T <= 0.
    """
    f = DEFAULT_FLUID if fluid is None else fluid
    T = float(T)
    if not T > 0.0:
        raise ValueError(f"temperature must be > 0, got {T!r}")
    Tc, rc, pc = critical_point(f)
    lines = [
        "van der Waals fluid  p = rho kb T / (1 - rho b) - a rho^2",
        f"  parameters      a = {f.a:g}, b = {f.b:g}, kb = {f.kb:g}",
        f"  critical point  T_c = {Tc:.10g}, rho_c = {rc:.10g}, p_c = {pc:.10g}",
        f"temperature T = {T:.10g}  (T/T_c = {T / Tc:.6f})",
    ]
    if T >= Tc:
        lines.append("  supercritical (T >= T_c): no spinodal and no liquid-vapour coexistence")
        lines.append(f"  pressure at rho_c: p = {f.pressure(rc, T):.10g}")
        return "\n".join(lines) + "\n"
    lo, hi = f.spinodal(T)
    c = f.coexistence(T)
    v_gas = 1.0 / c.rho_gas if c.rho_gas > 0.0 else math.inf  # vapour underflows below ~0.005 T_c
    lines += [
        f"  spinodal (dp/drho = 0)     rho_low = {lo:.10g}, rho_high = {hi:.10g}",
        f"  coexistence (Maxwell)      rho_gas = {c.rho_gas:.10g}, rho_liquid = {c.rho_liquid:.10g}",
        f"  saturation pressure        p = {c.pressure:.10g}",
        f"  specific volumes           v_gas = {v_gas:.10g}, v_liquid = {1.0 / c.rho_liquid:.10g}",
    ]
    return "\n".join(lines) + "\n"
