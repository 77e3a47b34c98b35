"""Capillary tensor (eq. 3 of the paper), on when M > 0 and ``capillary_form`` is "tensor" (the
default; "energy" is `warpvdw.engine.terms.capillary_energy`), built from rhobar with kernel H:

    grad rhobar_i = sum_j (m_j / rhobar_j) (rhobar_j - rhobar_i) grad_i W(r_ij, H),
    lap rhobar_i  = sum_j (m_j / rhobar_j) (rhobar_j - rhobar_i) 2 F(r_ij, H)   (Brookshaw),
    C = -M (rhobar lap rhobar + |grad rhobar|^2 / 2) 1 + M grad rhobar grad rhobar,

added to P^H. It needs the gradient pass and cohesion. Its time-step limit is the capillary
wave omega^2 = M rho k^2 W^_H(k)^2 L_H(k): theory OSC H^2 / (KAPPA_CAP sqrt(M rho_max)).
"""

import functools
import math

import warp as wp

from warpvdw.engine.kernels import KAPPA_CAP
from warpvdw.engine.terms.base import Term

#: `Physics.capillary_form`: the paper's tensor, or the force of the capillary energy
FORMS = ("tensor", "energy")


def _check(physics) -> list[str]:
    if physics.capillary_form not in FORMS:
        return [f"capillary_form: got {physics.capillary_form!r}; allowed: one of {FORMS}"]
    return []


def _capillary(s) -> dict:
    if s.M_max <= 0:
        return {}
    return {"capillary": s.osc * s.H * s.H / (KAPPA_CAP[s.physics.dim] * math.sqrt(s.M_max * s.rho_max))}


TERM = Term(
    name="capillary",
    summary="capillary (Korteweg) tensor of eq. 3 with the per-replica gradient coefficient M",
    default_on=lambda physics, M: bool((M != 0).any()) and physics.capillary_form == "tensor",
    requires=("cohesion",),
    excludes=("capillary_energy",),
    support=lambda p: (p.H, True),
    step_limit=_capillary,
    calibration={"capillary": {"verlet": 0.58, "rk4": 0.58}},
    check=_check,
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``gradient_pair(g, lap, m_j, rhobar_j, rhobar_i, f_H, d)`` (the grad and Brookshaw
    laplacian sums of rhobar) and ``add_stress(P_H, M, rhobar_i, lap, g)`` (P^H + C)."""
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    two = scalar(2.0)
    half = scalar(0.5)

    @wp.func
    def gradient_pair(g: vec, lap: scalar, m_j: scalar, rb_j: scalar, rb_i: scalar, f_H: scalar,
                      d: vec):
        w_j = m_j / rb_j * (rb_j - rb_i)
        return g + w_j * (-f_H * d), lap + two * w_j * f_H

    @wp.func
    def add_stress(P_H: mat, M: scalar, rb_i: scalar, lap: scalar, g: vec) -> mat:
        ident = wp.identity(n=wp.static(dim), dtype=scalar)
        return P_H - (M * (rb_i * lap + half * wp.dot(g, g))) * ident + M * wp.outer(g, g)

    return gradient_pair, add_stress
