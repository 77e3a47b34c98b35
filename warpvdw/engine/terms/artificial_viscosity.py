"""Monaghan artificial viscosity (kernel h), on when alpha or beta is nonzero: for
approaching pairs (v_ij . r_ij < 0)

    mu_ij = h v_ij . r_ij / (r_ij^2 + 0.01 h^2),
    Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij   (pair means of c and rho),
    dv_i/dt -= sum_j m_j Pi_ij grad_i W_ij,   du_i/dt += 1/2 sum_j m_j Pi_ij v_ij . grad_i W_ij.

Its time-step limit is the acoustic one with c + |v| -> c + |v| + 1.2 (alpha c + beta mu_max).
"""

import functools

import warp as wp

from warpvdw.engine.kernels import KAPPA_GRAD
from warpvdw.engine.terms.base import Coefficient, Term


def _artificial(s) -> dict:
    p = s.physics
    mu = 2.0 * s.v_max if s.mu_max is None else float(s.mu_max)
    return {"artificial_viscosity": s.osc * s.h / (
        KAPPA_GRAD[p.dim] * (s.c + s.v_max + 1.2 * (p.alpha * s.c + p.beta * mu)))}


TERM = Term(
    name="artificial_viscosity",
    summary="Monaghan (1992) artificial viscosity Pi_ij for approaching pairs",
    coefficients=(Coefficient("alpha"), Coefficient("beta")),
    default_on=lambda physics, M: physics.alpha != 0 or physics.beta != 0,
    support=lambda p: (p.h, True),
    step_limit=_artificial,
    calibration={"artificial_viscosity": {"verlet": 0.50, "rk4": 0.50}},
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``pair(acc, du, m_j, v_ij, d, rr, h, c_i, c_j, rho_i, rho_j, alpha, beta, grad_w)``."""
    vec = wp.types.vector(dim, scalar)
    zero = scalar(0.0)
    half = scalar(0.5)

    @wp.func
    def pair(acc: vec, du: scalar, m_j: scalar, vij: vec, d: vec, rr: scalar, h_ij: scalar,
             c_i: scalar, c_j: scalar, rho_i: scalar, rho_j: scalar, alpha: scalar, beta: scalar,
             grad_w: vec):
        vr = wp.dot(vij, d)
        if vr < zero:
            mu = h_ij * vr / (rr + scalar(0.01) * h_ij * h_ij)
            c_ij = half * (c_i + c_j)
            rho_ij = half * (rho_i + rho_j)
            Pi = (-alpha * c_ij * mu + beta * mu * mu) / rho_ij
            return acc - (m_j * Pi) * grad_w, du + half * m_j * Pi * wp.dot(vij, grad_w)
        return acc, du

    return pair
