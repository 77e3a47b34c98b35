"""Scene-specific measurements: observers for `warpvdw.scenes.runner.run_scene`.

`observers_for(scene, params)` gives each scene its standard measurements:

- ``slab`` (`SlabObserver`, planar interfaces normal to x): the time-averaged density profile
  rho(x), recentred on the slab, and its least-squares fit to the paper's eq. (4) for two
  interfaces,

      rho(x) = rho_g + (rho_l - rho_g)/2 [tanh((x - x1)/w) - tanh((x - x2)/w)],  w = 2/kappa,

  giving ``rho_liquid_profile``, ``rho_gas_profile``, ``interface_width``; and the surface
  tension from the pressure tensor (mechanical / Kirkwood-Buff route, two interfaces)

      gamma = 1/2 int (P_N(x) - P_T(x)) dx = (V_xx - V_yy) / (2 L_y),

  where V = int P dV is the box's total pressure tensor. Two pressure tensors are measured:

  * ``surface_tension``: the exact virial of the discrete equations (Irving-Kirkwood): the
    pair forces f_ij of `docs/equations.md` (both kernels, artificial viscosity, core) give
    V = sum_i m_i v_i v_i + sum_{i<j} r_ij (x) f_ij. This is the momentum flux the particles
    actually transmit, so it is the tension the Laplace law of a droplet sees.
  * ``surface_tension_field``: the local SPH field P = P^h + P^H with volume weights,
    V = sum_i [(m_i / rho_i) P^h_i + (m_i / rhobar_i) P^H_i] (the weights the pair virial
    reduces to in a uniform fluid). Its anisotropy is only the capillary tensor (and viscous
    noise), so it is the square-gradient part M int (d rhobar/dx)^2 dx; the non-local
    anisotropy of the cohesive kernel H across the interface is missing (it is zero at M = 0).
    With ``capillary_form: energy`` there is no capillary stress field (the capillary force
    comes from an energy), so this estimate is NaN; the pair virial includes that force.

  Profiles over the new dimension ``x_bin`` (bin centres in units of the box length, slab
  centre at 0.5): ``density_profile`` (the SPH mass-density field averaged over y, exact
  projected kernel, so the vapour is not held at the particle floor m W(0, h)),
  ``pressure_normal_profile`` and ``pressure_tangential_profile`` (per-particle virial,
  each pair split half to each particle), and ``temperature_profile``, the mass-weighted
  mean particle temperature T(x) = sum m_i T_i / sum m_i over the particles whose recentred
  x falls in each bin, summed over the window's samples (how far the scaling thermostat's one
  factor a replica, paper section 6, leaves the liquid and the vapour from the target).

- ``droplet`` / ``bubble`` (`DropletObserver`, 2D): the radius R = sqrt(A / pi) of the area
  where the SPH density field exceeds the midpoint of the inside and outside densities, and the
  mean pressure (trace / d of the per-particle virial) inside r < R/2 and outside r > 1.5 R of
  the periodic centre of the inner (dense for a droplet, dilute for a bubble) phase:
  ``radius``, ``pressure_inside``, ``pressure_outside``, ``pressure_jump`` = inside - outside
  (2D Laplace law: gamma / R), ``laplace_tension`` = jump x R, the same with the local field
  (``pressure_jump_field``; it is not the mechanical pressure and does not obey Laplace), and
  the densities ``rho_inside``, ``rho_outside``. The jump x R is the tension at the droplet's
  radius; it reaches the planar tension only as R >> H (curvature corrections of order
  (interfacial stress width) / R, large here because the cohesive kernel spans H = 2h).

- ``quench`` (`QuenchObserver`, 2D): the domain size L(t) = 2 pi / <k>, <k> = sum k S(k) /
  sum S(k) over k != 0, from the power spectrum S(k) of the SPH density field on a grid,
  at every sample: ``domain_size`` over ``time``.

Time averages are over the averaging window, the second half of the samples (index >= n // 2;
the slab and droplet observers sample only there). Replicas that are not running (frozen by
the health check) get NaN. With ``pressure_tensor: false`` in the scene parameters the pair
virial is not computed (one more neighbour pass a sample): pressures and tensions are then
NaN. The virial is the Warp pass `warpvdw.engine.virial.particle_virials`, built from the
force pass's own term functions, and the slab's density profile is computed for every replica
in one launch (`warpvdw.scenes.profiles`; `density_profile` is its NumPy reference);
everything else is NumPy float64 on ``batch.state()``. Both
read the stored rate arrays of the last rate evaluation (no extra rate evaluation, so the
trajectory is untouched). The slab observer works in 2D and 3D; the droplet and quench
observers are 2D only and raise NotImplementedError in 3D.

The pure functions (`density_profile`, `fit_slab_profile`, `surface_tension_from_profile`,
`grid_density`, `domain_size`, `disc_radius`, ...) are
usable on their own.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from scipy.optimize import curve_fit

from warpvdw import units as U
from warpvdw.engine.kernels import lucy_normalisation
from warpvdw.engine.virial import particle_virials
from warpvdw.eos import VanDerWaals
from warpvdw.scenes.measurement import Measurement
from warpvdw.scenes.profiles import DensityProfiles
from warpvdw.timeseries import averaging_window_start

__all__ = [
    "observers_for",
    "SlabObserver",
    "DropletObserver",
    "QuenchObserver",
    "lucy_w",
    "lucy_f",
    "projected_kernel",
    "periodic_centre",
    "density_profile",
    "temperature_sums",
    "slab_profile_model",
    "fit_slab_profile",
    "surface_tension_from_profile",
    "surface_tension_from_tensor",
    "field_pressure",
    "grid_density",
    "replica_field",
    "replica_fields",
    "running_replicas",
    "disc_radius",
    "domain_size",
]

PROFILE_BINS = 128
#: Grid spacing of the sampled SPH density field, in units of h.
FIELD_SPACING = 0.25


def _require_2d(dim: int, what: str) -> None:
    if dim != 2:
        raise NotImplementedError(f"{what}: only 2D is implemented (got dim = {dim}); the 3D "
                                  "measurement needs a 3D grid field and sphere geometry")


# ----------------------------------------------------------------------------- kernel
def lucy_w(r, h, dim: int = 2):
    """Lucy kernel W(r, h) (NumPy, broadcasting; h may be an array)."""
    r = np.asarray(r, float)
    q = r / h
    s = np.clip(1.0 - q, 0.0, None)
    return lucy_normalisation(dim) / np.asarray(h, float) ** dim * (1.0 + 3.0 * q) * s ** 3


def lucy_f(r, h, dim: int = 2):
    """F(r, h) = -(1/r) dW/dr = 12 C_d (1 - q)^2 / h^(d+2) for q < 1, else 0."""
    q = np.asarray(r, float) / h
    s = np.clip(1.0 - q, 0.0, None)
    return 12.0 * lucy_normalisation(dim) / np.asarray(h, float) ** (dim + 2) * s * s


@functools.lru_cache(maxsize=32)
def projected_kernel_table(h: float, dim: int, n: int = 1025):
    """(s, K(s)): ``n`` equally spaced points on [0, h] of the projected kernel (below), the
    table `projected_kernel` and the device profiles (`warpvdw.scenes.profiles`) interpolate
    linearly."""
    s = np.linspace(0.0, h, n)
    # K(s) = int over the transverse (d-1)-plane of W(sqrt(s^2 + t^2)), t = transverse radius
    t = np.linspace(0.0, h, 2049)
    r = np.sqrt(s[:, None] ** 2 + t[None, :] ** 2)
    w = lucy_w(r, h, dim)
    if dim == 2:
        K = 2.0 * np.trapezoid(w, t, axis=1)
    else:
        K = 2.0 * math.pi * np.trapezoid(w * t[None, :], t, axis=1)
    K[-1] = 0.0
    return s, K


def projected_kernel(s, h: float, dim: int = 2):
    """The Lucy kernel integrated over the directions transverse to x: K(s) = int W(|(s, t)|)
    dt (2D) or dt^2 (3D). int K ds = 1; the y-averaged SPH field of particles j is
    sum_j m_j K(x - x_j) / A_transverse."""
    table_s, table_k = projected_kernel_table(float(h), int(dim))
    return np.interp(np.abs(np.asarray(s, float)), table_s, table_k, right=0.0)


# ----------------------------------------------------------------------------- geometry
def periodic_centre(x, length, weights=None, axis=-1):
    """Periodic centre of mass of coordinates ``x`` in [0, length) along ``axis``: the
    circular mean angle of 2 pi x / L (weighted), mapped back to [0, L)."""
    x = np.asarray(x, float)
    theta = 2.0 * math.pi * x / length
    w = np.ones_like(x) if weights is None else np.broadcast_to(np.asarray(weights, float), x.shape)
    c = np.sum(w * np.cos(theta), axis=axis)
    s = np.sum(w * np.sin(theta), axis=axis)
    return np.mod(np.arctan2(s, c) / (2.0 * math.pi) * length, length)


def _min_image(d, box):
    return d - box * np.round(d / box)


def _wrap(x, box):
    x = np.mod(np.asarray(x, float), box)
    return np.where(x >= box, 0.0, x)


# ----------------------------------------------------------------------------- slab profile
def density_profile(positions, masses, box, h, n_bins: int = PROFILE_BINS, centre: float | None = None):
    """y-averaged SPH mass-density field rho(x) of one replica on ``n_bins`` line points.

    Args:
        positions: (N, d); masses: (N,); box: (d,); h: support radius.
        centre: slab centre along x to move to L_x / 2 (None: no shift).
    Returns:
        (x_centres (n_bins,) in length units, rho (n_bins,)).
    """
    box = np.asarray(box, float)
    pos = np.asarray(positions, float)
    dim = box.size
    Lx = box[0]
    x = pos[:, 0] if centre is None else pos[:, 0] - centre + 0.5 * Lx
    x = np.mod(x, Lx)
    dx = Lx / n_bins
    grid = (np.arange(n_bins) + 0.5) * dx
    transverse = float(np.prod(box[1:]))
    m = np.asarray(masses, float)
    # each particle reaches only the bins within h of it: visit those (all bins when the
    # kernel spans the box)
    reach = min(int(math.ceil(h / dx)) + 1, n_bins // 2)
    offsets = np.arange(-reach, reach + 1) if 2 * reach + 1 < n_bins else np.arange(n_bins)
    base = np.floor(x / dx).astype(int) if 2 * reach + 1 < n_bins else np.zeros(len(x), int)
    rho = np.zeros(n_bins)
    chunk = max(1, 2_000_000 // len(offsets))
    for k in range(0, len(x), chunk):
        idx = np.mod(base[k:k + chunk, None] + offsets[None, :], n_bins)
        d = _min_image(grid[idx] - x[k:k + chunk, None], Lx)
        w = m[k:k + chunk, None] * projected_kernel(d, h, dim)
        rho += np.bincount(idx.ravel(), weights=w.ravel(), minlength=n_bins)
    return grid, rho / transverse


def _x_bins(positions, box, n_bins: int = PROFILE_BINS, centre: float | None = None):
    """(N,) int: the x bin (of ``n_bins`` across L_x) of each particle of one replica, after
    moving ``centre`` (None: no shift) to L_x / 2. Positions: (N, d); box: (d,)."""
    Lx = float(np.asarray(box, float)[0])
    x = np.asarray(positions, float)[:, 0]
    if centre is not None:
        x = x - centre + 0.5 * Lx
    return np.minimum((np.mod(x, Lx) / Lx * n_bins).astype(int), n_bins - 1)


def temperature_sums(positions, masses, temperatures, box, n_bins: int = PROFILE_BINS,
                     centre: float | None = None):
    """Per x bin of one replica, the sums of m_i T_i and of m_i over the particles in it.

    Args:
        positions: (N, d); masses, temperatures: (N,); box: (d,).
        centre: slab centre along x to move to L_x / 2 (None: no shift).
    Returns:
        (sum_mT (n_bins,), sum_m (n_bins,)); their ratio is the mass-weighted mean
        temperature of each bin (NaN where a bin holds no particle).
    """
    k = _x_bins(positions, box, n_bins, centre)
    m = np.asarray(masses, float)
    return (np.bincount(k, weights=m * np.asarray(temperatures, float), minlength=n_bins),
            np.bincount(k, weights=m, minlength=n_bins))


def slab_profile_model(x, rho_l, rho_g, x1, x2, w):
    """Eq. (4) for two interfaces: rho_g + (rho_l - rho_g)/2 [tanh((x-x1)/w) - tanh((x-x2)/w)]."""
    return rho_g + 0.5 * (rho_l - rho_g) * (np.tanh((x - x1) / w) - np.tanh((x - x2) / w))


def fit_slab_profile(x, rho, length: float | None = None) -> dict:
    """Least-squares fit (scipy curve_fit) of `slab_profile_model` to a profile with the dense
    slab in the middle. Returns rho_liquid, rho_gas, x1, x2, width and their 1-sigma errors
    (``*_err``, from the covariance scaled by the residual), and ``ok``; NaN when the fit fails
    or the profile has no slab."""
    x = np.asarray(x, float)
    rho = np.asarray(rho, float)
    nan = dict(rho_liquid=np.nan, rho_gas=np.nan, x1=np.nan, x2=np.nan, width=np.nan,
               rho_liquid_err=np.nan, rho_gas_err=np.nan, width_err=np.nan, ok=False)
    good = np.isfinite(rho)
    if good.sum() < 8:
        return nan
    x, rho = x[good], rho[good]
    L = float(length) if length is not None else float(x[-1] - x[0] + (x[1] - x[0]))
    hi, lo = np.percentile(rho, 95), np.percentile(rho, 5)
    if not hi > lo:
        return nan
    mid = 0.5 * (hi + lo)
    above = np.nonzero(rho > mid)[0]
    x1 = x[above[0]] if len(above) else x[0] + 0.3 * L
    x2 = x[above[-1]] if len(above) else x[0] + 0.7 * L
    if not x2 > x1:
        x1, x2 = x[0] + 0.3 * L, x[0] + 0.7 * L
    p0 = [hi, lo, x1, x2, max(0.02 * L, 1.0)]
    lower = [-np.inf, -np.inf, x[0] - 0.5 * L, x[0] - 0.5 * L, 1e-3]
    upper = [np.inf, np.inf, x[-1] + 0.5 * L, x[-1] + 0.5 * L, L]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            popt, pcov = curve_fit(slab_profile_model, x, rho, p0=p0, bounds=(lower, upper),
                                   maxfev=20000)
    except (RuntimeError, ValueError):
        return nan
    rl, rg, a, b, w = popt
    if a > b:
        a, b = b, a
    err = np.sqrt(np.clip(np.diag(pcov), 0.0, None)) if np.all(np.isfinite(pcov)) else np.full(5, np.nan)
    ok = bool(rl > rg and w < 0.5 * (b - a) and np.all(np.isfinite(popt)))
    return dict(rho_liquid=float(rl), rho_gas=float(rg), x1=float(a), x2=float(b), width=float(w),
                rho_liquid_err=float(err[0]), rho_gas_err=float(err[1]), width_err=float(err[4]),
                ok=ok)


def surface_tension_from_profile(x, p_normal, p_tangential, n_interfaces: int = 2) -> float:
    """gamma = (1 / n_interfaces) int (P_N - P_T) dx over a periodic box sampled on the
    uniform grid ``x`` (bin centres): the sum times the bin width."""
    x = np.asarray(x, float)
    dx = x[1] - x[0] if len(x) > 1 else 1.0
    return float(np.sum(np.asarray(p_normal, float) - np.asarray(p_tangential, float)) * dx
                 / n_interfaces)


def surface_tension_from_tensor(total, box, n_interfaces: int = 2) -> np.ndarray:
    """gamma from the box-integrated pressure tensor V = int P dV ((..., d, d)) of a slab with
    interfaces normal to x: (V_xx - mean_t V_tt) / (n_interfaces A_transverse)."""
    total = np.asarray(total, float)
    box = np.asarray(box, float)
    d = box.size
    pn = total[..., 0, 0]
    pt = np.mean([total[..., a, a] for a in range(1, d)], axis=0)
    return (pn - pt) / (n_interfaces * np.prod(box[1:]))


# ----------------------------------------------------------------------------- pressure tensor
def _stress_matrix(s, n, d):
    s = np.asarray(s, float)
    if s.ndim == 1 or s.shape[1:] == ():
        return s.reshape(n)[:, None, None] * np.eye(d)
    return s.reshape(n, d, d)


def field_pressure(masses, rho, rhobar, stress_h, stress_H, dim: int, cohesion: bool = True):
    """Volume-weighted local SPH pressure tensors (N, d, d) of one replica:
    (m_i / rho_i) P^h_i + (m_i / rhobar_i) P^H_i = m_i (rho_i A^h_i + rhobar_i A^H_i)."""
    m = np.asarray(masses, float)
    n = m.size
    out = (m * np.asarray(rho, float).reshape(n))[:, None, None] * _stress_matrix(stress_h, n, dim)
    if cohesion:
        out += (m * np.asarray(rhobar, float).reshape(n))[:, None, None] * _stress_matrix(stress_H, n, dim)
    return out


# ----------------------------------------------------------------------------- grid fields (2D)
def grid_density(positions, masses, box, h, spacing: float | None = None, shape=None,
                 spectrum: bool = False):
    """SPH mass-density field sum_j m_j W(|g - x_j|, h) on a periodic grid of one replica.

    The masses are spread to the grid by cloud-in-cell and convolved (FFT) with the Lucy
    kernel sampled on the same grid (normalised to unit mass), so the cost is O(G log G),
    independent of the number of neighbours. Grid node k sits at (k + 1/2) * cell.

    Returns (field (nx, ny, ...), cell lengths (d,)); with ``spectrum=True`` also the
    expected shot-noise power of the same field for uncorrelated particles,
    sum_j m_j^2 |W_k|^2 prod_a (1 - 2/3 sin^2(k_a cell_a / 2)) (the CIC-aliased Poisson
    level), shaped like ``np.fft.fftn(field)``, for `domain_size`."""
    box = np.asarray(box, float)
    d = box.size
    if shape is None:
        spacing = FIELD_SPACING * h if spacing is None else spacing
        shape = tuple(int(max(4, math.ceil(L / spacing))) for L in box)
    shape = tuple(int(s) for s in shape)
    cell = box / np.asarray(shape)
    x = _wrap(positions, box) / cell - 0.5
    base = np.floor(x).astype(int)
    frac = x - base
    mass_grid = np.zeros(shape)
    m = np.asarray(masses, float)
    for corner in np.ndindex(*(2,) * d):
        c = np.asarray(corner)
        wgt = np.prod(np.where(c == 1, frac, 1.0 - frac), axis=1) * m
        idx = tuple(np.mod(base[:, a] + c[a], shape[a]) for a in range(d))
        np.add.at(mass_grid, idx, wgt)
    kern = _grid_kernel(tuple(shape), tuple(cell), float(h), d)
    axes = tuple(range(d))
    field = np.fft.irfftn(np.fft.rfftn(mass_grid) * kern, s=shape, axes=axes)
    if not spectrum:
        return field, cell
    full = np.fft.fftn(np.fft.irfftn(kern, s=shape, axes=axes))  # the kernel on the full k grid
    alias = np.ones(shape)
    for a in range(d):
        ka = 2.0 * math.pi * np.fft.fftfreq(shape[a], d=cell[a])
        f = 1.0 - (2.0 / 3.0) * np.sin(0.5 * ka * cell[a]) ** 2
        alias = alias * f.reshape([-1 if b == a else 1 for b in range(d)])
    shot = np.sum(m * m) * np.abs(full) ** 2 * alias
    return field, cell, shot


@functools.lru_cache(maxsize=16)
def _grid_kernel(shape, cell, h, d):
    axes = []
    for a in range(d):
        k = np.arange(shape[a])
        k = np.where(k > shape[a] // 2, k - shape[a], k)
        axes.append(k * cell[a])
    mesh = np.meshgrid(*axes, indexing="ij")
    r = np.sqrt(sum(g * g for g in mesh))
    w = lucy_w(r, h, d)
    # normalise the sampled kernel so the discrete convolution conserves mass
    w *= 1.0 / (w.sum() * np.prod(cell))
    return np.fft.rfftn(w)


def _grid_points(shape, cell):
    axes = [(np.arange(n) + 0.5) * c for n, c in zip(shape, cell)]
    return np.meshgrid(*axes, indexing="ij")


def replica_field(positions, masses, box, h: float, spectrum: bool = False):
    """The SPH density field of one replica on a grid of spacing FIELD_SPACING h (h/4):
    (field, cell), or (field, cell, shot_noise) with ``spectrum`` (`grid_density`).

    Args:
        positions: (N, d); masses: (N,); box: (d,) box lengths; h: kernel support radius."""
    return grid_density(positions, masses, np.asarray(box, float), h,
                        spacing=FIELD_SPACING * h, spectrum=spectrum)


def running_replicas(batch, positions) -> np.ndarray:
    """(R,) bool: the replicas of ``batch`` whose fields exist (running, every one of its
    ``positions`` ((R, N, d), host) finite)."""
    return np.asarray(batch.running, bool) & np.all(np.isfinite(positions), axis=(1, 2))


def replica_fields(batch, spectrum: bool = False) -> list:
    """`replica_field` of every replica of ``batch`` at its current step: a list of (field,
    cell) (or (field, cell, shot_noise) with ``spectrum``), None for a replica that is not
    running. Computed once per step and shared by the observers of that sample."""
    cache = getattr(batch, "_field_cache", None)
    if cache is not None and cache[0] == batch.step_count and (cache[1] or not spectrum):
        return cache[2]
    st = batch.state()
    ok = running_replicas(batch, st["positions"])
    fields = [replica_field(st["positions"][r], st["masses"][r], batch.box, batch.physics.h,
                            spectrum) if ok[r] else None
              for r in range(batch.n_replicas)]
    batch._field_cache = (batch.step_count, spectrum, fields)
    return fields


def domain_sizes(field, cell, shot, box, k_max: float | None = None) -> tuple[float, float]:
    """(`domain_size` with the shot noise ``shot`` subtracted, without): a `QuenchObserver`'s
    row. ``cell`` is not used (the box sets the wavenumbers)."""
    return domain_size(field, box, k_max, shot), domain_size(field, box, k_max)


def disc_radius(field, cell, threshold: float, dense_inside: bool = True) -> float:
    """R = sqrt(A / pi) of the area where the field is above (dense_inside) or below the
    threshold (2D)."""
    inside = field > threshold if dense_inside else field < threshold
    return float(math.sqrt(np.count_nonzero(inside) * np.prod(cell) / math.pi))


def domain_size(field, box, k_max: float | None = None, shot_noise=None) -> float:
    """L = 2 pi / <k>, <k> = sum k S(k) / sum S(k) over k != 0 (and |k| <= k_max), S(k) the
    power spectrum |FFT(field - mean)|^2 of a periodic field on a grid over ``box``.

    ``shot_noise`` (same shape as the FFT, e.g. from ``grid_density(..., spectrum=True)``) is
    subtracted first (not clipped, so the estimate stays unbiased), so that the white noise of
    a finite number of particles does not pull <k> up (without it L is biased low, by ~20 % for
    a well-separated pattern of a few thousand particles); NaN when nothing is left above the
    noise."""
    field = np.asarray(field, float)
    box = np.asarray(box, float)
    spec = np.abs(np.fft.fftn(field - field.mean())) ** 2
    if shot_noise is not None:
        spec = spec - np.asarray(shot_noise, float)
    ks = [2.0 * math.pi * np.fft.fftfreq(n, d=L / n) for n, L in zip(field.shape, box)]
    mesh = np.meshgrid(*ks, indexing="ij")
    k = np.sqrt(sum(g * g for g in mesh))
    use = k > 0
    if k_max is not None:
        use &= k <= k_max
    total = spec[use].sum()
    first = np.sum(k[use] * spec[use])
    if not (total > 0 and first > 0):
        return float("nan")
    return float(2.0 * math.pi / (first / total))


# ----------------------------------------------------------------------------- batch access
def _batch_arrays(batch) -> dict:
    """NumPy views of what the measurements need, per replica."""
    R, N, d = batch.n_replicas, batch.n_per_replica, batch.dim
    st = batch.state()
    out = dict(st)
    tensor = batch.effects.tensor_stress
    read = batch.particle_array
    out["stress_h"] = read(batch.stress_h).reshape((R, N, d, d) if tensor else (R, N))
    if batch.effects.cohesion:
        out["stress_H"] = read(batch.stress_H).reshape((R, N, d, d) if tensor else (R, N))
    else:
        out["stress_H"] = np.zeros((R, N))
    out["hs"] = read(batch.hs) if batch.effects.adaptive_h else None
    out["sound_speed"] = read(batch.sound_speed)
    running = np.asarray(batch.running, bool)
    finite = np.all(np.isfinite(st["positions"]), axis=(1, 2)) & np.all(np.isfinite(st["density"]), axis=1)
    out["ok"] = running & finite
    return out


def _field(batch, a: dict, r: int) -> np.ndarray:
    return field_pressure(a["masses"][r], a["density"][r], a["cohesive_density"][r],
                          a["stress_h"][r], a["stress_H"][r], batch.dim, batch.effects.cohesion)


def _window_start(params) -> int:
    """Index of the first sample of the run's averaging window (the observers sample only
    there)."""
    return averaging_window_start(params.steps // params.sample_every + 1)


def _phase_threshold(params, temperature: float) -> float:
    """Midpoint between the exact liquid density and the vapour the particles can represent
    (the scene's starting phases); NaN above T_c."""
    fluid = VanDerWaals()
    if not temperature < fluid.critical_temperature:
        return float("nan")
    coex = fluid.coexistence(temperature)
    floor = params.physics().density_floor(params.mass)
    rho_g = max(coex.rho_gas, params.vapour_floor_factor * floor)
    return 0.5 * (coex.rho_liquid + rho_g)


# ----------------------------------------------------------------------------- observers
class SlabObserver:
    """Density profile, its eq. (4) fit and the surface tension of a slab (interfaces normal
    to x, two interfaces). See the module docstring."""

    def __init__(self, params, n_bins: int = PROFILE_BINS):
        self.params = params
        self.start = _window_start(params)
        self.n_bins = int(n_bins)
        self.profiles = []       # (R, n_bins) density per sample
        self.pn = []             # (R, n_bins) virial P_xx profile
        self.pt = []             # (R, n_bins) virial transverse profile
        self.virial = []         # (R, d, d) box-integrated virial tensor
        self.field = []          # (R, d, d) box-integrated local-field tensor
        self.mT = []             # (R, n_bins) sum of m_i T_i per bin
        self.m = []              # (R, n_bins) sum of m_i per bin
        self.box = None
        self._profiles = None    # DensityProfiles of the batch, made at the first sample

    def __getstate__(self) -> dict:
        # run checkpoints pickle the observers; the device buffers are made again on resume
        return {**self.__dict__, "_profiles": None}

    def sample(self, batch, index, time) -> None:
        if index < self.start:
            return
        a = _batch_arrays(batch)
        R, d = batch.n_replicas, batch.dim
        box = np.asarray(batch.box, float)
        self.box = box
        tensor = self.params.pressure_tensor
        nb = self.n_bins
        prof = np.full((R, nb), np.nan)
        pn = np.full((R, nb), np.nan)
        pt = np.full((R, nb), np.nan)
        vir = np.full((R, d, d), np.nan)
        fld = np.full((R, d, d), np.nan)
        bin_volume = box[0] / nb * np.prod(box[1:])
        virials = particle_virials(batch) if tensor else None
        ok = a["ok"]
        centres = np.zeros(R)
        for r in np.flatnonzero(ok):
            centres[r] = periodic_centre(a["positions"][r][:, 0], box[0], a["masses"][r])
        if self._profiles is None:
            table = projected_kernel_table(float(batch.physics.h), batch.dim)[1]
            self._profiles = DensityProfiles(batch, nb, table)
        prof[ok] = self._profiles(batch, centres)[ok]   # = density_profile, on the device
        mT = np.zeros((R, nb))
        m = np.zeros((R, nb))
        for r in np.flatnonzero(ok):
            mT[r], m[r] = temperature_sums(a["positions"][r], a["masses"][r],
                                           a["temperature"][r], box, nb, centres[r])
        for r in np.flatnonzero(ok) if tensor else ():
            x = a["positions"][r]
            c = centres[r]
            w = virials[r]
            vir[r] = w.sum(axis=0)
            if not batch.effects.capillary_energy:   # (no capillary stress field: NaN)
                fld[r] = _field(batch, a, r).sum(axis=0)
            k = _x_bins(x, box, nb, c)
            pn[r] = np.bincount(k, weights=w[:, 0, 0], minlength=nb) / bin_volume
            ptr = np.mean([w[:, t, t] for t in range(1, d)], axis=0)
            pt[r] = np.bincount(k, weights=ptr, minlength=nb) / bin_volume
        self.profiles.append(prof)
        self.pn.append(pn)
        self.pt.append(pt)
        self.virial.append(vir)
        self.field.append(fld)
        self.mT.append(mT)
        self.m.append(m)

    def finish(self, batch) -> dict:
        box = np.asarray(batch.box, float)
        R, nb = batch.n_replicas, self.n_bins
        x_frac = (np.arange(nb) + 0.5) / nb
        coords = {"x_bin": x_frac}
        if not self.profiles:
            prof = np.full((R, nb), np.nan)
            pn = pt = prof
            vir = fld = np.full((R, batch.dim, batch.dim), np.nan)
        else:
            prof = np.mean(self.profiles, axis=0)
            pn = np.mean(self.pn, axis=0)
            pt = np.mean(self.pt, axis=0)
            vir = np.mean(self.virial, axis=0)
            fld = np.mean(self.field, axis=0)
        temperature = np.full((R, nb), np.nan)
        # (fewer sums than profiles: resumed from a checkpoint written before they were kept)
        if self.m and len(self.m) == len(self.profiles):
            mT, m = np.sum(self.mT, axis=0), np.sum(self.m, axis=0)
            np.divide(mT, m, out=temperature, where=m > 0)
            # a replica frozen during the window has no samples after it: its sums stop there
            temperature[~np.isfinite(prof).all(axis=1)] = np.nan
        fits = [fit_slab_profile(x_frac * box[0], prof[r], box[0]) for r in range(R)]

        def col(key):
            return np.array([f[key] if f["ok"] else np.nan for f in fits])

        V = float(np.prod(box))
        gamma = surface_tension_from_tensor(vir, box)
        gamma_f = surface_tension_from_tensor(fld, box)
        dens, gunits, pu = U.DENSITY, U.SURFACE_TENSION, U.PRESSURE
        half = "second half of the samples"
        out = {
            "density_profile": Measurement(prof, ("x_bin",), coords, dict(
                long_name=f"y-averaged SPH mass-density field rho(x), recentred on the slab, "
                          f"mean over the {half}", **dens)),
            "pressure_normal_profile": Measurement(pn, ("x_bin",), coords, dict(
                long_name=f"P_xx(x) of the per-particle virial (pairs split half-half), mean "
                          f"over the {half}", **pu)),
            "pressure_tangential_profile": Measurement(pt, ("x_bin",), coords, dict(
                long_name=f"transverse P_yy(x) of the per-particle virial, mean over the {half}",
                **pu)),
            "temperature_profile": Measurement(temperature, ("x_bin",), coords, dict(
                long_name=f"mass-weighted mean particle temperature T(x) of the particles in "
                          f"each x bin (recentred on the slab), over the {half}",
                **U.TEMPERATURE)),
            "rho_liquid_profile": Measurement(col("rho_liquid"), attrs=dict(
                long_name="liquid density rho_l of the eq. (4) fit to density_profile", **dens)),
            "rho_gas_profile": Measurement(col("rho_gas"), attrs=dict(
                long_name="vapour density rho_g of the eq. (4) fit to density_profile", **dens)),
            "interface_width": Measurement(col("width"), attrs=dict(
                long_name="interface width w = 2/kappa of the eq. (4) tanh fit "
                          "rho_g + (rho_l-rho_g)/2 [tanh((x-x1)/w) - tanh((x-x2)/w)]",
                **U.LENGTH)),
            "interface_width_err": Measurement(col("width_err"), attrs=dict(
                long_name="1-sigma fit uncertainty of interface_width (curve_fit covariance)",
                **U.LENGTH)),
            "surface_tension": Measurement(gamma, attrs=dict(
                long_name="surface tension (V_xx - V_yy) / (2 L_y) = 1/2 int (P_N - P_T) dx from "
                          f"the exact pair virial of the discrete equations, mean over the {half}",
                **gunits, method="Kirkwood-Buff / Irving-Kirkwood (pair virial + kinetic)")),
            "surface_tension_field": Measurement(gamma_f, attrs=dict(
                long_name="surface tension from the local SPH field P = P^h + P^H with volume "
                          "weights m/rho, m/rhobar (capillary square-gradient part only)",
                **gunits)),
            "pressure_normal": Measurement(vir[:, 0, 0] / V, attrs=dict(
                long_name=f"normal pressure P_N = V_xx / volume (the mechanical coexistence "
                          f"pressure), mean over the {half}", **pu)),
        }
        return out


class DropletObserver:
    """Radius and Laplace pressure jump of a droplet (``inner="dense"``) or bubble
    (``inner="dilute"``), 2D. See the module docstring."""

    def __init__(self, params, inner: str = "dense"):
        if inner not in ("dense", "dilute"):
            raise ValueError(f"inner: got {inner!r}; allowed: 'dense', 'dilute'")
        _require_2d(params.dim, "droplet/bubble observer")
        self.params = params
        self.inner = inner
        self.start = _window_start(params)
        # per sample (R, 7): radius, p_in, p_out, p_in_field, p_out_field, rho_in, rho_out
        self.rows = []

    def sample(self, batch, index, time) -> None:
        _require_2d(batch.dim, "droplet/bubble observer")
        if index < self.start:
            return
        fields = replica_fields(batch)
        a = _batch_arrays(batch)
        R = batch.n_replicas
        box = np.asarray(batch.box, float)
        row = np.full((R, 7), np.nan)
        virials = particle_virials(batch) if self.params.pressure_tensor else None
        for r in range(R):
            if not a["ok"][r]:
                continue
            x = _wrap(a["positions"][r], box)
            m = a["masses"][r]
            rho_p = a["density"][r]
            thr = _phase_threshold(self.params, float(batch.target_temperature[r]))
            if not np.isfinite(thr):
                thr = float(np.median(rho_p))
            sel = rho_p > thr if self.inner == "dense" else rho_p < thr
            if not np.any(sel):
                continue
            centre = np.array([periodic_centre(x[sel, k], box[k], m[sel]) for k in range(2)])
            field, cell = fields[r][:2]
            gx, gy = _grid_points(field.shape, cell)
            dg = _min_image(np.stack([gx - centre[0], gy - centre[1]]), box[:, None, None])
            rg = np.sqrt(dg[0] ** 2 + dg[1] ** 2)
            dense = self.inner == "dense"
            radius = disc_radius(field, cell, thr, dense)
            for _ in range(2):  # threshold -> midpoint of the measured inside/outside densities
                inside, outside = rg < 0.5 * radius, rg > 1.5 * radius
                if not (inside.any() and outside.any()):
                    break
                thr = 0.5 * (field[inside].mean() + field[outside].mean())
                radius = disc_radius(field, cell, thr, dense)
            inside, outside = rg < 0.5 * radius, rg > 1.5 * radius
            if not (inside.any() and outside.any()) or radius <= 0:
                continue
            a_in = inside.sum() * np.prod(cell)
            a_out = outside.sum() * np.prod(cell)
            dp = _min_image(x - centre, box)
            rp = np.sqrt(np.sum(dp * dp, axis=1))
            p_in_sel, p_out_sel = rp < 0.5 * radius, rp > 1.5 * radius
            row[r, [0, 5, 6]] = radius, field[inside].mean(), field[outside].mean()
            if self.params.pressure_tensor:
                tr_v = np.trace(virials[r], axis1=1, axis2=2) / 2.0
                tr_f = np.trace(_field(batch, a, r), axis1=1, axis2=2) / 2.0
                row[r, 1:5] = [tr_v[p_in_sel].sum() / a_in, tr_v[p_out_sel].sum() / a_out,
                               tr_f[p_in_sel].sum() / a_in, tr_f[p_out_sel].sum() / a_out]
        self.rows.append(row)

    def finish(self, batch) -> dict:
        R = batch.n_replicas
        if self.rows:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                v = np.nanmean(np.stack(self.rows), axis=0)
        else:
            v = np.full((R, 7), np.nan)
        radius, p_in, p_out, pf_in, pf_out, rho_in, rho_out = v.T
        what = "droplet" if self.inner == "dense" else "bubble"
        pu = U.PRESSURE
        half = "mean over the second half of the samples"
        jump = p_in - p_out
        return {
            "radius": Measurement(radius, attrs=dict(
                long_name=f"{what} radius sqrt(A/pi), A the area where the SPH density field is "
                          f"{'above' if self.inner == 'dense' else 'below'} the midpoint of the "
                          f"inside and outside densities, {half}", **U.LENGTH)),
            "pressure_inside": Measurement(p_in, attrs=dict(
                long_name=f"mean pressure tr(P)/d of the per-particle virial within R/2 of the "
                          f"{what} centre, {half}", **pu)),
            "pressure_outside": Measurement(p_out, attrs=dict(
                long_name=f"mean pressure tr(P)/d of the per-particle virial beyond 1.5 R of the "
                          f"{what} centre, {half}", **pu)),
            "pressure_jump": Measurement(jump, attrs=dict(
                long_name="pressure_inside - pressure_outside (2D Laplace law: gamma / R)",
                **pu)),
            "laplace_tension": Measurement(jump * radius, attrs=dict(
                long_name="pressure_jump x radius: the surface tension the 2D Laplace law "
                          "implies", **U.LINE_TENSION_2D)),
            "pressure_jump_field": Measurement(pf_in - pf_out, attrs=dict(
                long_name="pressure jump from the local SPH field (m/rho P^h + m/rhobar P^H)",
                **pu)),
            "rho_inside": Measurement(rho_in, attrs=dict(
                long_name=f"mean SPH density field within R/2 of the {what} centre, {half}",
                **U.DENSITY)),
            "rho_outside": Measurement(rho_out, attrs=dict(
                long_name=f"mean SPH density field beyond 1.5 R of the {what} centre, {half}",
                **U.DENSITY)),
        }


class QuenchObserver:
    """Domain size L(t) = 2 pi / <k> from the structure factor of the SPH density field (2D)."""

    def __init__(self, params, k_max: float | None = None):
        _require_2d(params.dim, "quench domain-size observer")
        self.params = params
        self.k_max = k_max
        self.values = []
        self.raw = []

    #: a field observer (`warpvdw.scenes.field_analysis`); its domain size needs the shot noise
    spectrum = True

    def field_function(self, batch):
        _require_2d(batch.dim, "quench domain-size observer")
        return functools.partial(domain_sizes, box=tuple(float(L) for L in batch.box),
                                 k_max=self.k_max)

    def take(self, index, rows) -> None:
        v = np.array([(np.nan, np.nan) if row is None else row for row in rows], float)
        self.values.append(v[:, 0])
        self.raw.append(v[:, 1])

    def finish(self, batch) -> dict:
        def stack(v):
            return np.stack(v, axis=1) if v else np.zeros((batch.n_replicas, 0))

        what = ("domain size L = 2 pi / <k>, <k> = sum k S(k) / sum S(k) (k != 0), S(k) the "
                "power spectrum of the SPH density field on a grid of spacing h/4")
        return {
            "domain_size": Measurement(stack(self.values), ("time",), attrs=dict(
                long_name=what + ", Poisson shot noise of the particles subtracted (unbiased; NaN "
                                 "while no structure stands above the noise)",
                **U.LENGTH)),
            "domain_size_raw": Measurement(stack(self.raw), ("time",), attrs=dict(
                long_name=what + ", shot noise not subtracted (smooth, biased low)",
                **U.LENGTH)),
        }


def observers_for(scene: str, params) -> list:
    """The observers of a scene's standard measurements: slab -> `SlabObserver`; droplet ->
    `DropletObserver` (dense inside); bubble -> `DropletObserver` (dilute inside); quench ->
    `QuenchObserver`. The droplet, bubble and quench observers are 2D only: in 3D they are
    left out with a warning (their measurement raises NotImplementedError if used directly)."""
    if scene == "slab":
        return [SlabObserver(params)]
    if scene in ("droplet", "bubble", "quench"):
        if params.dim != 2:
            warnings.warn(f"{scene}: the scene measurements are 2D only; none are made for "
                          f"dim = {params.dim}", stacklevel=2)
            return []
        if scene == "quench":
            return [QuenchObserver(params)]
        return [DropletObserver(params, "dense" if scene == "droplet" else "dilute")]
    return []
