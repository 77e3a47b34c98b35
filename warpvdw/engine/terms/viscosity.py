"""Physical viscosity (kernel h), on when eta or eta_v is nonzero: the viscous stress from
the SPH velocity gradient,

    G_i = sum_j (m_j / rho_j) (v_j - v_i) (x) grad_i W(r_ij, h),
    P^h -= 2 eta S + eta_v tr(G) 1,   S = (G + G^T)/2 - tr(G)/d 1.

It needs the gradient pass. Its time-step limit is diffusive: theory DIFF rho_min h^2 /
(KAPPA_GRAD2 eta_eff), eta_eff = max(eta, 2 eta (1 - 1/d) + eta_v).
"""

import functools

import warp as wp

from warpvdw.engine.kernels import KAPPA_GRAD2
from warpvdw.engine.terms.base import Coefficient, Term


def _viscous(s) -> dict:
    p = s.physics
    d = p.dim
    eta_eff = max(p.eta, 2.0 * p.eta * (1.0 - 1.0 / d) + p.eta_v)
    if eta_eff <= 0:
        return {}
    return {"viscous": s.diff * s.rho_min * s.h * s.h / (KAPPA_GRAD2[d] * eta_eff)}


TERM = Term(
    name="viscosity",
    summary="shear and bulk viscous stress -2 eta S - eta_v tr(G) 1 from the SPH velocity gradient",
    coefficients=(Coefficient("eta"), Coefficient("eta_v")),
    default_on=lambda physics, M: physics.eta != 0 or physics.eta_v != 0,
    support=lambda p: (p.h, True),
    step_limit=_viscous,
    calibration={"viscous": {"verlet": 1.23, "rk4": 1.23}},
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``gradient_pair(G, m_j, rho_j, v_ji, grad_w)`` (the velocity-gradient sum) and
    ``add_stress(P_h, G, eta, eta_v)`` (P^h minus the viscous stress)."""
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    two = scalar(2.0)
    half = scalar(0.5)
    inv_dim = scalar(1.0 / dim)

    @wp.func
    def gradient_pair(G: mat, m_j: scalar, rho_j: scalar, v_ji: vec, grad_w: vec) -> mat:
        return G + (m_j / rho_j) * wp.outer(v_ji, grad_w)

    @wp.func
    def add_stress(P_h: mat, G: mat, eta: scalar, eta_v: scalar) -> mat:
        ident = wp.identity(n=wp.static(dim), dtype=scalar)
        div_v = wp.trace(G)
        S = half * (G + wp.transpose(G)) - (div_v * inv_dim) * ident
        return P_h - (two * eta) * S - (eta_v * div_v) * ident

    return gradient_pair, add_stress
