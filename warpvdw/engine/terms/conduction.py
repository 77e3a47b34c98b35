"""Fourier heat conduction (kernel h), on when the conductivity lambda is nonzero, in the
pair form that conserves energy pair by pair:

    du_i/dt -= sum_j m_j / (rho_i rho_j) 2 lambda (T_i - T_j) F(r_ij, h).

Its time-step limit is diffusive: dT_i/dt = sum_j K_ij (T_j - T_i), K_ij = 2 lambda m_j F_ij /
(k_b rho_i rho_j): theory DIFF / G with G the Gershgorin bound max_i 2 sum_j K_ij measured on
the batch (`warpvdw.timestep.conduction_rate_bound`), or without a state the uniform-fluid
row sum 2 KAPPA_LAP lambda / (k_b rho_min h^2) (conservative in the vapour).
"""

import functools

import warp as wp

from warpvdw.engine.kernels import KAPPA_LAP
from warpvdw.engine.terms.base import Coefficient, Term


def _conduction(s) -> dict:
    p = s.physics
    if p.conductivity <= 0:
        return {}
    G = (2.0 * KAPPA_LAP[p.dim] * p.conductivity / (p.kb * s.rho_min * s.h * s.h)
         if s.conduction_rate is None else float(s.conduction_rate))
    return {"conduction": s.diff / G} if G > 0 else {}


TERM = Term(
    name="conduction",
    summary="Fourier heat conduction with conductivity lambda, pairwise energy-conserving",
    coefficients=(Coefficient("conductivity"),),
    default_on=lambda physics, M: physics.conductivity != 0,
    support=lambda p: (p.h, True),
    step_limit=_conduction,
    calibration={"conduction": {"verlet": 1.39, "rk4": 1.37}},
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
