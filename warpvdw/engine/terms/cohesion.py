"""Cohesion (kernel H), on by default: the attractive part of the equation of state on the
smoothed density rhobar and its pair force,

    rhobar_i = sum_j m_j W(r_ij, H),   p_att,i = -a rhobar_i^2,   T_i = (u_i + a rhobar_i) / k_b,
    dv_i/dt -= sum_j m_j (A^H_i + A^H_j) grad_i W(r_ij, H),   A^H = P^H / rhobar^2

(P^H = -a rhobar^2 1 plus the capillary tensor when M > 0). Without a tensor stress A^H = -a
for every particle, and the pair force and work need only x, v and m: they are summed in the
density pass (`Effects.cohesion_in_density_pass`). Off, rhobar is rho and T = u / k_b.
"""

import functools

import warp as wp

from warpvdw.engine.kernels import lucy
from warpvdw.engine.terms.base import Coefficient, Term
from warpvdw.engine.terms.repulsion import funcs as repulsion_funcs

TERM = Term(
    name="cohesion",
    summary="van der Waals attraction -a rhobar^2 on the kernel-H density, and its pair force",
    coefficients=(Coefficient("a", strict=True), Coefficient("H", strict=True)),
    default_on=lambda physics, M: True,
    support=lambda p: (p.H, True),
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar, stress_t, tensor: bool):
    """``density(m_j, dist, H)`` (the rhobar pair sum), ``fused_pair(grad_sum, work, m_j,
    dist, H, d, v_ij)`` and ``fused_rates(a, grad_sum, work)`` (the force summed in the
    density pass), ``temperature(u, rhobar, a, kb)``, ``pressure(a, rhobar)`` (the isotropic
    A^H or P^H) and ``pair(acc, du, m_j, B, v_ij, grad_W)`` (the tensor-path pair force)."""
    vec = wp.types.vector(dim, scalar)
    kernel_w, kernel_f = lucy(dim, scalar)
    pair_work = repulsion_funcs(dim, scalar, stress_t, tensor)[2]
    two = scalar(2.0)
    half = scalar(0.5)

    @wp.func
    def density(m_j: scalar, dist: scalar, H: scalar) -> scalar:
        return m_j * kernel_w(dist, H)

    @wp.func
    def fused_pair(grad_sum: vec, work: scalar, m_j: scalar, dist: scalar, H: scalar, d: vec,
                   vij: vec):
        # j == i adds nothing: d = 0 and v_ii = 0
        m_grad_W = (-m_j * kernel_f(dist, H)) * d
        return grad_sum + m_grad_W, work + wp.dot(vij, m_grad_W)

    @wp.func
    def fused_rates(a: scalar, grad_sum: vec, work: scalar):
        # B = A^H_i + A^H_j = -2a: acc -= m_j B grad W, du += m_j B (v_ij . grad W) / 2
        return (two * a) * grad_sum, -a * work

    @wp.func
    def temperature(u: scalar, rhobar: scalar, a: scalar, kb: scalar) -> scalar:
        return (u + a * rhobar) / kb

    @wp.func
    def pair(acc: vec, du: scalar, m_j: scalar, B: stress_t, vij: vec, grad_W: vec):
        return acc - m_j * (B * grad_W), du + half * m_j * pair_work(B, vij, grad_W)

    return dict(density=density, fused_pair=fused_pair, fused_rates=fused_rates,
                temperature=temperature, pair=pair)
