"""Repulsive pressure (kernel h), always on: the excluded-volume part of the van der Waals
equation of state and the pair force of the h-kernel stress,

    p_rep,i = rho_i k_b T_i / (1 - rho_i b),      c_i = sqrt(2 k_b T_i) / (1 - rho_i b),
    dv_i/dt -= sum_j m_j (A^h_i + A^h_j) grad_i W(r_ij, h),
    du_i/dt += 1/2 sum_j m_j v_ij . (A^h_i + A^h_j) grad_i W(r_ij, h),   A^h = P^h / rho^2

(P^h = p_rep 1 plus the viscous stress when viscosity is on). Its time-step limit is the
acoustic one: omega = KAPPA_GRAD (c + |v|) / h.
"""

import functools
import math

import warp as wp

from warpvdw.engine.kernels import KAPPA_GRAD
from warpvdw.engine.terms.base import Coefficient, Term


def _acoustic(s) -> dict:
    d = s.physics.dim
    return {"acoustic": s.osc * s.h / (KAPPA_GRAD[d] * (s.c + s.v_max)) if s.c + s.v_max > 0
            else math.inf}


TERM = Term(
    name=None,
    summary="repulsive pressure rho k_b T / (1 - rho b) and its pair force with kernel h",
    coefficients=(Coefficient("b", strict=True), Coefficient("kb", strict=True),
                  Coefficient("h", strict=True)),
    support=lambda p: (p.h, True),
    step_limit=_acoustic,
    calibration={"acoustic": {"verlet": 0.28, "rk4": 0.81}},
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar, stress_t, tensor: bool):
    """``pressure(rho, T, kb, b)``, ``sound_speed(rho, T, kb, b)``, ``pair_work(A, v_ij,
    grad_w)`` (v_ij . A grad_w) and ``pair(acc, du, m_j, A, v_ij, grad_w)``: the h-kernel pair
    force added to the accumulators."""
    vec = wp.types.vector(dim, scalar)
    one = scalar(1.0)
    two = scalar(2.0)
    half = scalar(0.5)
    zero = scalar(0.0)

    @wp.func
    def pressure(rho: scalar, T: scalar, kb: scalar, b: scalar) -> scalar:
        return rho * kb * T / (one - rho * b)

    @wp.func
    def sound_speed(rho: scalar, T: scalar, kb: scalar, b: scalar) -> scalar:
        return wp.sqrt(two * kb * wp.max(T, zero)) / (one - rho * b)

    @wp.func
    def pair_work(A: stress_t, vij: vec, grad_w: vec) -> scalar:
        if wp.static(tensor):
            return wp.dot(vij, A * grad_w)
        else:
            return A * wp.dot(vij, grad_w)

    @wp.func
    def pair(acc: vec, du: scalar, m_j: scalar, A: stress_t, vij: vec, grad_w: vec):
        return acc - m_j * (A * grad_w), du + half * m_j * pair_work(A, vij, grad_w)

    return pressure, sound_speed, pair_work, pair
