"""The flat slab of the discrete equations in their continuum limit (particle mass -> 0 at fixed
h, H): does the gradient coefficient M move the coexistence densities of the equations
themselves, or only of the particles?

Every sum over neighbours of docs/equations.md becomes an integral over a mass density n(x)
that varies along x only; the 2D kernels integrate over y to 1D kernels W1, F1 and K = s F1
(so grad_i W_ij integrates to -K(x - x') along x). With v = 0 and T uniform (the steady
state: conduction levels T; the viscosities, the artificial viscosity and the capillary work
vanish at rest) the fields and the acceleration are, with (K * f)(x) = int K(x - x') f(x') dx',

    rho    = W1_h * n,    rhobar = W1_H * n,    q = n / rhobar
    g      = rhobar (K_H * q) - K_H * (q rhobar)                   (pass 2, grad rhobar)
    L      = 2 [F1_H * (q rhobar) - rhobar (F1_H * q)]              (pass 2, Brookshaw)
    P^h    = rho T / (1 - b rho),   P^H_xx = -a rhobar^2 - M rhobar L + M g^2 / 2   (C_xx)
    a_x    = sum over (h, rho, P^h) and (H, rhobar, P^H_xx):  (P/d^2) (K * n) + K * (n P/d^2)

The steady state a_x = 0 is solved for directly: n, even about the slab's centre, is a cosine
series of wavelengths >= --wavelength at fixed mean density (the exact binodal's, slab
fraction 0.4), and Levenberg-Marquardt (scipy) zeroes the sine coefficients of a_x. At M = 0
the equations derive from a free energy whose bulk is the van der Waals one, so the exact
binodal must come out there: that is the solver's test. What the M rows then give is the M
shift of the equations' own coexistence, without particle noise, the self-contribution
m W(0, h) or the density floor. (Overdamped transport to the same state, tried first, was slow
and did not settle in 10^6 steps; hence the direct solve.)

`--capillary variational` replaces the tensor C by the force of an energy, a_x = -d mu_cap/dx
with mu_cap = dE_cap/dn and E_cap = int n M g^2 / (2 rhobar) dx (the continuum of
sum_i m_i M |g_i|^2 / (2 rhobar_i), the engine's `capillary_form: energy`). E_cap vanishes in
a uniform bulk, so in this limit the force cannot move the coexisting densities; the paper's
C does.
`--capillary variational_h` takes the same energy with g the gradient of rho (the h kernel)
instead of rhobar (H): not in the engine; a smoothing of g over H rather than h is why the
energy form widens the interface so little (docs/phase_diagram.md, "The M target with
replicas").

    python benchmarks/coexistence/mean_field.py --temperatures 0.9 1.0 --M 0 1 [--length 160]

Prints per (T, M) the bulk densities (the means of rho over the central 20 % of each phase)
against the exact binodal and the interface width w of rho (the tanh fit of the particles'
`interface.csv`), and against M = 0 when the first M is 0. On this project's CPU
(2026-12-17): 2-6 s a point with --length 120, ~20 s with 200. Below T ~ 0.7 the vapour
(< 0.03) is too thin for the solver to converge from its start, and with h well below the
interface's width (h = 0.375 at M = 1) it wanders off; a point that did not converge says so
(--max-evaluations bounds the try).
"""

import argparse
import time

import numpy as np
from scipy.optimize import least_squares

from warpvdw.eos import VanDerWaals
from warpvdw.scenes.coexistence import fit_interface

SLAB_FRACTION = 0.4      # of the box that the liquid fills at the start
BULK_FRACTION = 0.2      # the central part of each phase that the bulk means are taken over
MIN_LENGTH = 6.0         # in H: the liquid's bulk part then lies ~H or more from its interfaces


def projected_kernels(s: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """W1(s) = int W(sqrt(s^2 + y^2), h) dy and F1(s) = int F(sqrt(s^2 + y^2), h) dy of the 2D
    Lucy kernel (docs/equations.md; F = -(1/r) dW/dr), by 64-point Gauss-Legendre over
    |y| < sqrt(h^2 - s^2). s: (N,) offsets; returns two (N,) arrays (1/length, 1/length^3)."""
    c2 = 5.0 / np.pi
    t, w = np.polynomial.legendre.leggauss(64)
    half = np.sqrt(np.clip(h * h - s * s, 0.0, None))[:, None]
    y = half * (t + 1) / 2
    q = np.sqrt(s[:, None] ** 2 + y ** 2) / h
    inside = q < 1
    W = np.where(inside, c2 / h ** 2 * (1 + 3 * q) * (1 - q) ** 3, 0.0)
    F = np.where(inside, 12 * c2 * (1 - q) ** 2 / h ** 4, 0.0)
    weights = half * w                  # both signs of y, dy = half dt / 2
    return (W * weights).sum(1), (F * weights).sum(1)


class Slab:
    """A periodic 1D grid of N cells of width dx (N ~ length / dx) with the spectra of the
    kernels W1, F1, K of h and H on it, for circular convolutions by FFT."""

    def __init__(self, length: float, dx: float, h: float, H: float):
        self.length = length
        self.N = int(round(length / dx))
        self.dx = length / self.N
        self.x = (np.arange(self.N) + 0.5) * self.dx                  # (N,) cell centres
        k = np.arange(self.N)
        s = np.where(k <= self.N // 2, k, k - self.N) * self.dx      # signed offsets
        self.spectra = {}
        for name, width in (("h", h), ("H", H)):
            W1, F1 = projected_kernels(s, width)
            self.spectra[name] = tuple(np.fft.rfft(f * self.dx) for f in (W1, F1, s * F1))
        self.wavenumber = 2 * np.pi * np.fft.rfftfreq(self.N, self.dx)

    def conv(self, spectrum: np.ndarray, f: np.ndarray) -> np.ndarray:
        return np.fft.irfft(spectrum * np.fft.rfft(f), self.N)

    def derivative(self, f: np.ndarray) -> np.ndarray:
        return np.fft.irfft(1j * self.wavenumber * np.fft.rfft(f), self.N)


def fields(slab: Slab, n: np.ndarray, M: float, kernel: str = "H") -> dict[str, np.ndarray]:
    """rho, rhobar and, for M > 0, g and L of the mass density n (each (N,)): the gradient
    and Laplacian of the density of ``kernel`` ("H", the engine's: of rhobar; "h": of rho),
    with that density as ``rho_g``."""
    Wh, _, _ = slab.spectra["h"]
    WH, _, _ = slab.spectra["H"]
    out = {"rho": slab.conv(Wh, n), "rhobar": slab.conv(WH, n)}
    if M:
        _, F, K = slab.spectra[kernel]
        d = out["rhobar" if kernel == "H" else "rho"]
        q = n / d
        out["g"] = d * slab.conv(K, q) - slab.conv(K, q * d)
        out["L"] = 2 * (slab.conv(F, q * d) - d * slab.conv(F, q))
        out["rho_g"] = d
    return out


def capillary_energy(slab: Slab, n: np.ndarray, M: float, kernel: str = "H") -> float:
    """E_cap = int n M g^2 / (2 rhobar) dx, the continuum of sum_i m_i M |g_i|^2 / (2 rhobar_i)
    (energy per unit length of the slab in y); with ``kernel`` "h", g and the density of rho."""
    f = fields(slab, n, M, kernel)
    return float(np.sum(n * M * f["g"] ** 2 / (2 * f["rho_g"])) * slab.dx)


def capillary_potential(slab: Slab, n: np.ndarray, M: float, f: dict | None = None,
                        kernel: str = "H") -> np.ndarray:
    """mu_cap = dE_cap / dn(x) (N,), by the adjoints of the convolutions (W, F1 even, K odd:
    int f (K * h) = -int h (K * f)); with q rhobar = n, g = rhobar (K * q) - K * n. ``f``:
    `fields` of n (of the same ``kernel``), when the caller has them."""
    W, _, K = slab.spectra[kernel]
    f = f if f is not None else fields(slab, n, M, kernel)
    rhobar, g = f["rho_g"], f["g"]
    q = n / rhobar
    A = M * n * g / rhobar                                  # dE / dg
    B = slab.conv(K, A * rhobar)
    via_rhobar = A * slab.conv(K, q) + n * B / rhobar ** 2 - M * n * g ** 2 / (2 * rhobar ** 2)
    direct = M * g ** 2 / (2 * rhobar) - B / rhobar + slab.conv(K, A)
    return direct + slab.conv(W, via_rhobar)


def acceleration(slab: Slab, n: np.ndarray, T: float, M: float, capillary: str = "paper",
                 fluid: VanDerWaals = VanDerWaals()) -> np.ndarray:
    """a_x (N,) of the mass density n (N,) at rest and uniform temperature T. capillary:
    "paper", the tensor C of docs/equations.md carried by the H kernel; "variational", the
    force -d mu_cap / dx of the energy E_cap instead (the engine's capillary_form: energy);
    "variational_h", the same energy with g the gradient of rho (kernel h), not of rhobar
    (not in the engine)."""
    kernel = "h" if capillary == "variational_h" else "H"
    f = fields(slab, n, M, kernel)
    rho, rhobar = f["rho"], f["rhobar"]
    P_H = fluid.cohesive_pressure(rhobar)
    if M and capillary == "paper":
        P_H = P_H - M * rhobar * f["L"] + M * f["g"] ** 2 / 2
    acc = np.zeros_like(n)
    for K, d, P in ((slab.spectra["h"][2], rho, fluid.repulsive_pressure(rho, T)),
                    (slab.spectra["H"][2], rhobar, P_H)):
        phi = P / d ** 2
        acc += phi * slab.conv(K, n) + slab.conv(K, n * phi)
    if M and capillary != "paper":
        acc -= slab.derivative(capillary_potential(slab, n, M, f, kernel))
    return acc


def solve(slab: Slab, n_start: np.ndarray, T: float, M: float, wavelength: float,
          max_evaluations: int, capillary: str = "paper") -> tuple[np.ndarray, float, bool]:
    """The steady n (N,) nearest n_start among profiles even about 0 with wavelengths >=
    wavelength and n_start's mean; also max|a_x| and whether the solver converged."""
    modes = np.arange(1, int(slab.length / wavelength) + 1)
    phase = 2 * np.pi * np.outer(slab.x, modes) / slab.length
    cos, sin = np.cos(phase), np.sin(phase)                         # (N, J)
    mean = n_start.mean()

    def profile(c):
        return mean + cos @ c

    def residual(c):
        return 2 * (sin * acceleration(slab, profile(c), T, M, capillary)[:, None]).mean(0)

    start = 2 * (cos * (n_start - mean)[:, None]).mean(0)
    fit = least_squares(residual, start, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14,
                        max_nfev=max_evaluations)
    n = profile(fit.x)
    return n, float(np.abs(acceleration(slab, n, T, M, capillary)).max()), bool(fit.success)


def bulk_densities(slab: Slab, rho: np.ndarray) -> tuple[float, float]:
    """Means of rho over the central BULK_FRACTION of the liquid (centred at length / 2) and of
    the vapour (centred at 0)."""
    d = np.abs(slab.x - slab.length / 2)                   # distance from the slab's centre
    liquid = d < BULK_FRACTION * SLAB_FRACTION * slab.length / 2
    vapour = d > slab.length / 2 - BULK_FRACTION * (1 - SLAB_FRACTION) * slab.length / 2
    return float(rho[liquid].mean()), float(rho[vapour].mean())


def interface_width(slab: Slab, rho: np.ndarray) -> float:
    """w of the particles' own interface fit (`warpvdw.scenes.coexistence.fit_interface`, one
    grid cell a bin) to rho (N,) across the slab's interface at x = (1 + SLAB_FRACTION)
    length / 2, over 95 % of each phase's half thickness on either side; NaN if it fails."""
    s = (1 + SLAB_FRACTION) * slab.length / 2 - slab.x          # distance into the liquid
    near = (s < 0.95 * SLAB_FRACTION * slab.length / 2) & \
        (s > -0.95 * (1 - SLAB_FRACTION) * slab.length / 2)
    fit = fit_interface(s[near], rho[near], slab.dx)
    return float("nan") if fit is None else fit[3]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--temperatures", type=float, nargs="+", default=[0.9])
    ap.add_argument("--M", type=float, nargs="+", default=[0.0, 1.0])
    ap.add_argument("--h", type=float, default=3.0)
    ap.add_argument("--H", type=float, default=6.0)
    ap.add_argument("--length", type=float, default=160.0, help="box length along x")
    ap.add_argument("--dx", type=float, default=0.1, help="grid spacing")
    ap.add_argument("--wavelength", type=float, default=0.5,
                    help="the shortest wavelength of the density profile")
    ap.add_argument("--max-evaluations", type=int, default=200)
    ap.add_argument("--capillary", choices=("paper", "variational", "variational_h"),
                    default="paper", help="the capillary force: the paper's tensor C, or "
                    "-d/dx dE_cap/dn with g the gradient of rhobar (the engine's energy form) "
                    "or of rho (variational_h)")
    args = ap.parse_args(argv)
    fluid = VanDerWaals()
    for T in args.temperatures:
        if not 0 < T < fluid.critical_temperature:
            ap.error(f"--temperatures: got {T}; allowed: 0 < T < T_c = "
                     f"{fluid.critical_temperature:.4f}")
    if any(not M >= 0 for M in args.M):
        ap.error(f"--M: got {args.M}; allowed: each M >= 0")
    if not 0 < args.h <= args.H:
        ap.error(f"--h, --H: got {args.h:g}, {args.H:g}; allowed: 0 < h <= H")
    if not 0 < args.dx <= args.h / 10:
        ap.error(f"--dx: got {args.dx:g}; allowed: 0 < dx <= h / 10 = {args.h / 10:g}")
    if not 2 * args.dx <= args.wavelength <= args.h:
        ap.error(f"--wavelength: got {args.wavelength:g}; allowed: 2 dx = {2 * args.dx:g} to "
                 f"h = {args.h:g}")
    if not args.length >= MIN_LENGTH * args.H:
        ap.error(f"--length: got {args.length:g}; allowed: >= {MIN_LENGTH:g} H = "
                 f"{MIN_LENGTH * args.H:g}")
    slab = Slab(args.length, args.dx, args.h, args.H)
    print(f"h = {args.h}, H = {args.H}, box {args.length} (dx {slab.dx:.4g}, wavelengths >= "
          f"{args.wavelength}), capillary: {args.capillary}")
    for T in args.temperatures:
        exact = fluid.coexistence(T)
        d = np.abs(slab.x - args.length / 2) - SLAB_FRACTION * args.length / 2
        n = exact.rho_gas + (exact.rho_liquid - exact.rho_gas) * (1 - np.tanh(d / args.h)) / 2
        reference = None
        for M in args.M:
            t0 = time.time()
            n, residual, converged = solve(slab, n, T, M, args.wavelength, args.max_evaluations,
                                           args.capillary)
            rho = fields(slab, n, 0.0)["rho"]
            liquid, vapour = bulk_densities(slab, rho)
            width = interface_width(slab, rho)
            line = (f"T {T:g}, M {M:g}: liquid {liquid:.5f} ({(liquid / exact.rho_liquid - 1) * 100:+.3f} "
                    f"% of exact {exact.rho_liquid:.5f}), vapour {vapour:.5f} "
                    f"({(vapour / exact.rho_gas - 1) * 100:+.3f} % of {exact.rho_gas:.5f}), "
                    f"width {width:.3f}")
            if reference is not None:
                line += (f"; against M = 0: liquid {(liquid / reference[0] - 1) * 100:+.3f} %, "
                         f"vapour {(vapour / reference[1] - 1) * 100:+.3f} %, "
                         f"width {(width / reference[2] - 1) * 100:+.2f} %")
            if M == 0:
                reference = (liquid, vapour, width)
            status = "" if converged and residual < 1e-8 else "  NOT CONVERGED"
            print(f"{line}; max|a_x| {residual:.1e} ({time.time() - t0:.1f} s){status}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
