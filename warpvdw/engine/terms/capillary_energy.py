"""Energy-derived capillary force (``capillary_form: energy``), on when M > 0 with that form: the
force of the capillary energy, in place of the paper's tensor (`warpvdw.engine.terms.capillary`),

    E_cap = sum_i e_i,   e_i = m_i M |g_i|^2 / (2 rhobar_i),
    g_i   = sum_j m_j (1 - rhobar_i / rhobar_j) grad_i W(r_ij, H)        (pass 2's grad rhobar),
    dv_k/dt = -(1/m_k) dE_cap/dx_k.

The chain rule through rhobar gives one more neighbour pass (the adjoint) after pass 2, with
A_i = m_i M g_i / rhobar_i (= de_i/dg_i),

    phi_k = -e_k / rhobar_k - sum_j [(m_j / rhobar_j) A_k + (m_k rhobar_j / rhobar_k^2) A_j]
                                    . grad_k W(r_kj, H)                 (dE_cap/drhobar_k),

and the pair force of pass 3, antisymmetric in k, j (momentum is conserved),

    dv_k/dt = -(1/m_k) sum_j [ (phi_k m_j + phi_j m_k) grad_k W(r_kj, H)
                               + Hess W(r_kj, H) (c_kj A_k - c_jk A_j) ],   c_kj = m_j (1 - rhobar_k / rhobar_j).

E_cap is a potential energy: total energies add it (`Batch.energies`), and the force does no
work on u. In a uniform fluid g = 0, so e, A and phi vanish: in the continuum limit the bulk
equation of state, and with it the coexistence of M = 0, is left alone, where the paper's
tensor moves the vapour (docs/phase_diagram.md; the particles, whose g_i is not zero in a
disordered bulk, keep a shift that shrinks with their mass). Under ADKE the pairs use H_ij at
fixed h_i (no grad-h terms, as the other terms). Its time-step limit is the tensor's: the
energy form's capillary wave omega^2 = M rho k^4 W^_H(k)^4 peaks at
KAPPA_GRAD2 sqrt(M rho) / H^2, below the tensor's KAPPA_CAP sqrt(M rho) / H^2 (3.99 against
6.36 in 2D), so the tensor's limit is safe for it.
"""

import functools

import warp as wp

from warpvdw.engine.kernels import lucy_hessian
from warpvdw.engine.terms import capillary
from warpvdw.engine.terms.base import Term

TERM = Term(
    name="capillary_energy",
    summary="force of the capillary energy sum_i m_i M |grad rhobar_i|^2 / (2 rhobar_i) "
            "(capillary_form: energy)",
    default_on=lambda physics, M: bool((M != 0).any()) and physics.capillary_form == "energy",
    requires=("cohesion",),
    excludes=("capillary",),
    support=lambda p: (p.H, True),
    step_limit=capillary.TERM.step_limit,
    calibration=capillary.TERM.calibration,
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``energy(m_i, M, rb_i, g_i)`` (e_i), ``adjoint_pair(phi, m_i, m_j, rb_i, rb_j, A_i, A_j,
    grad_w)`` (one neighbour's part of phi_i; add -e_i / rb_i once), ``gradient_weight(m_i, M,
    rb_i, g_i)`` (A_i) and ``force_pair(acc, m_i, m_j, rb_i, rb_j, phi_i, phi_j, A_i, A_j, d,
    r, H, grad_w)`` (the pair's part of dv_i/dt)."""
    vec = wp.types.vector(dim, scalar)
    half = scalar(0.5)
    one = scalar(1.0)
    hessian = lucy_hessian(dim, scalar)

    @wp.func
    def energy(m_i: scalar, M: scalar, rb_i: scalar, g_i: vec) -> scalar:
        return half * m_i * M * wp.dot(g_i, g_i) / rb_i

    @wp.func
    def gradient_weight(m_i: scalar, M: scalar, rb_i: scalar, g_i: vec) -> vec:
        return (m_i * M / rb_i) * g_i

    @wp.func
    def adjoint_pair(phi: scalar, m_i: scalar, m_j: scalar, rb_i: scalar, rb_j: scalar,
                     A_i: vec, A_j: vec, grad_w: vec) -> scalar:
        return phi - wp.dot((m_j / rb_j) * A_i + (m_i * rb_j / (rb_i * rb_i)) * A_j, grad_w)

    @wp.func
    def force_pair(acc: vec, m_i: scalar, m_j: scalar, rb_i: scalar, rb_j: scalar,
                   phi_i: scalar, phi_j: scalar, A_i: vec, A_j: vec, d: vec, r: scalar,
                   H: scalar, grad_w: vec) -> vec:
        c_ij = m_j * (one - rb_i / rb_j)
        c_ji = m_i * (one - rb_j / rb_i)
        f = (phi_i * m_j + phi_j * m_i) * grad_w + hessian(d, r, H) * (c_ij * A_i - c_ji * A_j)
        return acc - f / m_i

    return energy, gradient_weight, adjoint_pair, force_pair
