"""Adaptive smoothing length (ADKE, Sigalotti et al. 2006), on when ``adaptive_h``: from a
pilot density with the fixed h,

    h_i = clamp(h0 k (rho_pilot,i / g)^(-eps), h_min_factor h0, h_max_factor h0),

g the geometric mean of the pilot density of the replica; pair kernels use the symmetrised
h_ij = (h_i + h_j) / 2 and H_ij = (H0 / h0) h_ij. It stretches every support by up to
h_max_factor (the hash grid's cells with it) and shrinks every time-step limit's h and H to
h_min_factor.
"""

import functools

import warp as wp

from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbours import periodic_functions, search_functions
from warpvdw.engine.terms.base import Coefficient, Term

TERM = Term(
    name="adaptive_h",
    summary="ADKE adaptive smoothing length h_i = h0 k (rho_pilot / g)^(-eps), symmetrised per pair",
    coefficients=(Coefficient("adke_k", strict=True, only_when_on=True),
                  Coefficient("adke_eps", upper=1.0, only_when_on=True),
                  Coefficient("h_min_factor", strict=True, upper=1.0, only_when_on=True),
                  Coefficient("h_max_factor", lower=1.0, only_when_on=True)),
    default_on=lambda physics, M: bool(physics.adaptive_h),
)


@functools.lru_cache(maxsize=None)
def funcs(dim: int, scalar, adaptive: bool):
    """``pair_lengths(hs, i, j, h0, H0) -> (h_ij, H_ij)``: symmetrised under ADKE, else the
    fixed h0, H0."""
    half = scalar(0.5)

    @wp.func
    def pair_lengths(hs: wp.array(dtype=scalar), i: int, j: int, h0: scalar, H0: scalar):
        if wp.static(adaptive):
            h_ij = half * (hs[i] + hs[j])
            return h_ij, h_ij * (H0 / h0)
        return h0, H0

    return pair_lengths


@functools.lru_cache(maxsize=None)
def kernels(dim: int, scalar, mode: str):
    """``(pilot_density, adaptive_length)``: the log pilot density of every particle (fixed
    h0; the replica's mean of it is taken by a deterministic reduction in between), then
    h_i from it."""
    vec = wp.types.vector(dim, scalar)
    kernel_w, _ = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    zero = scalar(0.0)

    @wp.kernel(enable_backward=False, module="unique")
    def pilot_density(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                      x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                      status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
                      h0: scalar, log_pilot: wp.array(dtype=scalar)):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        s = zero
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        while search.advance(grid, query, j):
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            if rr < h0 * h0:
                s += mass[j] * kernel_w(wp.sqrt(rr), h0)
        log_pilot[i] = wp.log(s)

    @wp.kernel(enable_backward=False, module="unique")
    def adaptive_length(log_pilot: wp.array(dtype=scalar), replica: wp.array(dtype=wp.int32),
                        status: wp.array(dtype=wp.int32), log_mean: wp.array(dtype=wp.float64),
                        h0: scalar, k: scalar, eps: scalar, h_min: scalar, h_max: scalar,
                        hs: wp.array(dtype=scalar)):
        i = wp.tid()
        r = replica[i]
        if status[r] != 0:
            return
        hi = h0 * k * wp.exp(-eps * (log_pilot[i] - scalar(log_mean[r])))
        hs[i] = wp.clamp(hi, h_min, h_max)

    return pilot_density, adaptive_length
