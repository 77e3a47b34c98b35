"""Smoothing kernels as Warp functions, generated per dimension and precision.

The Lucy kernel (the paper's and Nugent and Posch's) with support radius h:

    W(r, h) = C_d / h^d (1 + 3q)(1 - q)^3,  q = r/h < 1,   C_2 = 5/pi,  C_3 = 105/(16 pi)
    F(r, h) = -(1/r) dW/dr = 12 C_d (1 - q)^2 / h^(d+2),  so grad_i W_ij = -F r_ij.

F is finite at r = 0, so no pair term divides by r.
"""


import functools
import math

import warp as wp


def lucy_normalisation(dim: int) -> float:
    """C_d of the Lucy kernel in ``dim`` dimensions."""
    if dim == 2:
        return 5.0 / math.pi
    if dim == 3:
        return 105.0 / (16.0 * math.pi)
    raise ValueError(f"dim: got {dim!r}; allowed: 2 or 3")


# Fourier constants of the Lucy kernel (support h, normalised transform W^(k); by quadrature,
# 2D / 3D), read by the terms' time-step limits (docs/stability.md, "Kernel constants"):
#: max_k k h W^(k): the SPH gradient (at k h = 3.2).
KAPPA_GRAD = {2: 1.997, 3: 2.068}
#: max_k (k h W^(k))^2: the gradient of a gradient.
KAPPA_GRAD2 = {2: 3.989, 3: 4.276}
#: L(k) h^2 -> 2 int F h^2: Brookshaw's second derivative as k -> inf.
KAPPA_LAP = {2: 19.99, 3: 21.0}
#: max_k k W^ sqrt(L) H^2: the capillary wave (at k H = 4.1).
KAPPA_CAP = {2: 6.359, 3: 6.815}


def lucy_second_moment(dim: int) -> float:
    """sigma^2 / h^2, sigma^2 = int r^2 W(r, h) d^d r the second moment of the Lucy kernel:
    5/28 in 2D, 1/4 in 3D."""
    if dim == 2:
        return 5.0 / 28.0
    if dim == 3:
        return 0.25
    raise ValueError(f"dim: got {dim!r}; allowed: 2 or 3")


@functools.lru_cache(maxsize=None)
def lucy(dim: int, scalar):
    """Return ``(W, F)`` Warp functions ``(r, h) -> scalar`` for the Lucy kernel."""
    c_w = scalar(lucy_normalisation(dim))
    c_f = scalar(12.0 * lucy_normalisation(dim))
    one = scalar(1.0)
    three = scalar(3.0)
    zero = scalar(0.0)

    @wp.func
    def kernel_w(r: scalar, h: scalar) -> scalar:
        q = r * (one / h)   # a reciprocal of a loop-invariant h leaves the pair loop
        if q >= one:
            return zero
        s = one - q
        hd = h
        for _ in range(wp.static(dim - 1)):
            hd = hd * h
        return c_w / hd * (one + three * q) * s * s * s

    @wp.func
    def kernel_f(r: scalar, h: scalar) -> scalar:
        q = r * (one / h)
        if q >= one:
            return zero
        s = one - q
        hd = h * h
        for _ in range(wp.static(dim)):
            hd = hd * h
        return c_f / hd * s * s

    return kernel_w, kernel_f


@functools.lru_cache(maxsize=None)
def lucy_hessian(dim: int, scalar):
    """``hessian(d, r, h) -> mat``: the Hessian of W(|d|, h) with respect to d (d x d), for the
    separation d = r_ij of length r:

        d^2 W / dd dd = -F 1 - (dF/dr / r) d d^T = -F 1 + 24 C_d (1 - q) / h^(d+3) d d^T / r,

    finite at r = 0 (d d^T / r -> 0; the function returns -F(0) 1 there)."""
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    _, kernel_f = lucy(dim, scalar)
    c_s = scalar(24.0 * lucy_normalisation(dim))
    one = scalar(1.0)
    zero = scalar(0.0)

    @wp.func
    def kernel_hessian(d: vec, r: scalar, h: scalar) -> mat:
        ident = wp.identity(n=wp.static(dim), dtype=scalar)
        out = -kernel_f(r, h) * ident
        q = r * (one / h)
        if q < one and r > zero:
            hd = h * h * h
            for _ in range(wp.static(dim)):
                hd = hd * h
            out = out + (c_s * (one - q) / (hd * r)) * wp.outer(d, d)
        return out

    return kernel_hessian
