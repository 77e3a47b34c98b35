"""Anti-clumping core (Hoover 2006), on when core_strength is nonzero: a short-range repulsive
pair potential inside sigma = core_radius <= h, energy-conserving,

    phi(r) = c (1 - r^2 / sigma^2)^4,  dv_i/dt += sum_j 8 c / sigma^2 (1 - r^2/sigma^2)^3 r_ij / m_i.

Its time-step limit: phi is stiffest at r = 0 (phi'' = 8 c / sigma^2); with n neighbours
inside sigma, omega^2 <= 2 n 8 c / (sigma^2 m) (Gershgorin), theory OSC / omega.
"""

import functools
import math

import warp as wp

from warpvdw.engine.terms.base import Coefficient, Term


def _core(s) -> dict:
    p = s.physics
    if p.core_strength <= 0:
        return {}
    sigma = p.core_radius
    volume = math.pi * sigma**2 if p.dim == 2 else 4.0 / 3.0 * math.pi * sigma**3
    n_core = max(1.0, s.rho_max * volume / s.mass)
    omega = math.sqrt(2.0 * n_core * 8.0 * p.core_strength / (sigma * sigma * s.mass))
    return {"core": s.osc / omega}


def _check(p) -> list[str]:
    if p.core_strength > 0 and not (0 < p.core_radius <= p.h):
        return [f"core_radius: got {p.core_radius!r}; allowed: 0 < core_radius <= h = {p.h:g} "
                "when core_strength > 0"]
    return []


TERM = Term(
    name="anti_clumping",
    summary="anti-clumping core potential c (1 - r^2/sigma^2)^4 inside sigma = core_radius",
    coefficients=(Coefficient("core_strength"), Coefficient("core_radius")),
    default_on=lambda physics, M: physics.core_strength != 0,
    support=lambda p: (p.core_radius, False),
    step_limit=_core,
    calibration={"core": {"verlet": 1.9, "rk4": 1.9}},
    check=_check,
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar):
    """``pair(acc, phi, rr, d, m_i, strength, radius)``: the core force (divided by m_i)
    and half the pair's potential energy, added to the accumulators."""
    vec = wp.types.vector(dim, scalar)
    one = scalar(1.0)
    half = scalar(0.5)

    @wp.func
    def pair(acc: vec, phi: scalar, rr: scalar, d: vec, m_i: scalar, strength: scalar,
             radius: scalar):
        if rr < radius * radius:
            s = one - rr / (radius * radius)
            return (acc + (scalar(8.0) * strength / (radius * radius) * s * s * s / m_i) * d,
                    phi + half * strength * s * s * s * s)
        return acc, phi

    return pair
