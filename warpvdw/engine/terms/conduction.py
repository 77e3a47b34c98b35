"""Fourier heat conduction (kernel h), on when the conductivity lambda is nonzero, in the
pair form that conserves energy pair by pair:

    du_i/dt -= sum_j m_j / (rho_i rho_j) 2 lambda (T_i - T_j) F(r_ij, h).

Its time-step limit is diffusive: dT_i/dt = sum_j K_ij (T_j - T_i), K_ij = 2 lambda m_j F_ij /
(k_b rho_i rho_j): theory DIFF / G with G the Gershgorin bound max_i 2 sum_j K_ij measured on
the batch (`warpvdw.timestep.conduction_rate_bound`), or without a state the uniform-fluid
row sum 2 KAPPA_LAP lambda / (k_b rho_min h^2) (conservative in the vapour).

Schemes (`Physics.conduction_scheme`, `SCHEMES`):

- ``"explicit"`` (default): the pair is summed in the force pass and integrated with the
  other rates; its limit DIFF / G caps dt.
- ``"sts"``: operator splitting, a step is C(dt/2) H(dt) C(dt/2) (Strang), H the integrator
  without conduction, C this term alone at fixed positions (rho, rhobar, h_i and the neighbour
  grid of the last density evaluation), advanced by one s-stage Runge-Kutta-Legendre step of
  second order (RKL2; Meyer, Balsara & Aslam 2014, MNRAS 439, 2558), stable for
  dt/2 <= dt_FE (s^2 + s - 2) / 4 with dt_FE = 2 / lambda_max the forward-Euler edge. The
  conduction limit then no longer caps dt: `rkl2_stages` takes s from dt and the Gershgorin
  bound G >= lambda_max (times `STS_MARGIN`); `rkl2_coefficients` are the stage weights.
  `warpvdw.engine.conduction_split` runs it.
"""

import functools
import math

import warp as wp

from warpvdw.engine.kernels import KAPPA_LAP
from warpvdw.engine.terms.base import Coefficient, Term

#: The conduction schemes: summed with the other rates, or split off and super-time-stepped.
SCHEMES = ("explicit", "sts")

#: With ``"sts"`` the stages cover STS_MARGIN x the measured Gershgorin bound G: G grows as
#: the vapour thins during a run (fewer neighbours, smaller rho), and a stage is cheap (one
#: h-neighbour pass), so s is sized for twice the bound measured when dt was set.
STS_MARGIN = 2.0


def rkl2_stages(dt: float, rate_bound: float, margin: float = STS_MARGIN) -> int:
    """Stages s of the RKL2 step of length dt/2 (one of the two conduction half steps) that
    is stable for every eigenvalue up to ``margin * rate_bound``: the smallest s >= 2 with
    s^2 + s - 2 >= dt * margin * rate_bound (from dt/2 <= (2 / lambda) (s^2 + s - 2) / 4).

    Args:
        dt: the full time step (time units).
        rate_bound: Gershgorin bound G of the linearised conduction operator (1 / time),
            `warpvdw.engine.timestep.conduction_rate_bound`.
    """
    z = max(float(dt) * margin * float(rate_bound), 0.0)
    return max(2, math.ceil(math.sqrt(z + 2.25) - 0.5 - 1e-12))


def rkl2_coefficients(s: int) -> list[tuple[float, float, float, float]]:
    """The s stages of RKL2 (Meyer, Balsara & Aslam 2014, eqs. 16-18) as (mu, nu, mu~, gamma~):
    Y_0 = y, Y_j = mu Y_{j-1} + nu Y_{j-2} + (1 - mu - nu) Y_0 + mu~ tau L(Y_{j-1})
    + gamma~ tau L(Y_0), y(tau) = Y_s (stage 1: mu = 1, nu = gamma~ = 0). Dimensionless."""
    if s < 2:
        raise ValueError(f"RKL2 stages: got {s}; allowed: an integer >= 2")
    b = [1.0 / 3.0] * 3 + [(j * j + j - 2.0) / (2.0 * j * (j + 1.0)) for j in range(3, s + 1)]
    w1 = 4.0 / (s * s + s - 2.0)
    out = [(1.0, 0.0, w1 / 3.0, 0.0)]
    for j in range(2, s + 1):
        mu = (2.0 * j - 1.0) / j * b[j] / b[j - 1]
        nu = -(j - 1.0) / j * b[j] / b[j - 2]
        out.append((mu, nu, w1 * mu, -(1.0 - b[j - 1]) * w1 * mu))
    return out


def _check(physics) -> list[str]:
    scheme = getattr(physics, "conduction_scheme", "explicit")
    if scheme not in SCHEMES:
        return [f"conduction_scheme: got {scheme!r}; allowed: one of {SCHEMES}"]
    return []


def rate_bound(s) -> float:
    """The Gershgorin bound G (1 / time) for a `StepState`: the measured one, else the
    uniform-fluid row sum 2 KAPPA_LAP lambda / (k_b rho_min h^2)."""
    p = s.physics
    if s.conduction_rate is not None:
        return float(s.conduction_rate)
    return 2.0 * KAPPA_LAP[p.dim] * p.conductivity / (p.kb * s.rho_min * s.h * s.h)


def _conduction(s) -> dict:
    p = s.physics
    if p.conductivity <= 0 or p.conduction_scheme == "sts":
        return {}   # super-time-stepped: the stages follow dt (rkl2_stages), no cap
    G = rate_bound(s)
    return {"conduction": s.diff / G} if G > 0 else {}


TERM = Term(
    name="conduction",
    summary="Fourier heat conduction with conductivity lambda, pairwise energy-conserving",
    coefficients=(Coefficient("conductivity"),),
    default_on=lambda physics, M: physics.conductivity != 0,
    support=lambda p: (p.h, True),
    step_limit=_conduction,
    calibration={"conduction": {"verlet": 1.39, "rk4": 1.37}},
    check=_check,
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``pair(du, m_j, rho_i, rho_j, conductivity, T_i, T_j, f_h)``."""
    two = scalar(2.0)

    @wp.func
    def pair(du: scalar, m_j: scalar, rho_i: scalar, rho_j: scalar, conductivity: scalar,
             T_i: scalar, T_j: scalar, f_h: scalar) -> scalar:
        return du - m_j / (rho_i * rho_j) * two * conductivity * (T_i - T_j) * f_h

    return pair
