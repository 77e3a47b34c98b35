"""Checks of the NumPy reference (tests/reference_numpy.py) against independent facts.

Nothing here compares against warpvdw; every expected value is either an exact identity
(conservation, symmetry, translation invariance), a hand-written formula, or a continuum
result that the SPH sums must approximate.
"""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from reference_numpy import (  # noqa: E402
    adke_smoothing_lengths,
    brookshaw_laplacian,
    lucy_dWdr,
    lucy_F,
    lucy_W,
    make_rates_fn,
    pair_separations,
    reference_rates,
    reference_thermostat,
    rk4_step,
    sph_gradient,
    total_energy,
    verlet_step,
    wrap_positions,
)

# every effect on, with generic (not round) coefficients
ALL_ON = dict(M=0.3, eta=0.5, eta_v=0.2, conductivity=0.4, alpha=1.0, beta=2.0,
              core_strength=0.5, core_radius=1.0)


def square_lattice(n_per_axis, spacing, d):
    axes = [np.arange(n_per_axis) * spacing + 0.5 * spacing] * d
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def random_system(seed, n, box, vscale=0.5):
    rng = np.random.default_rng(seed)
    box = np.asarray(box, dtype=float)
    d = box.size
    x = rng.uniform(0.0, 1.0, (n, d)) * box
    v = rng.normal(0.0, vscale, (n, d))
    u = rng.uniform(0.5, 1.5, n)
    m = rng.uniform(0.8, 1.2, n)
    return x, v, u, m


def hand_lucy_2d(r, h):
    q = r / h
    return np.where(q < 1, 5.0 / (np.pi * h * h) * (1 + 3 * q) * (1 - q) ** 3, 0.0)


def hand_lucy_3d(r, h):
    q = r / h
    return np.where(q < 1, 105.0 / (16 * np.pi * h**3) * (1 + 3 * q) * (1 - q) ** 3, 0.0)


def core_potential_rate(x, v, box, c_core, sigma):
    """dPhi/dt = sum_{i<j} phi'(r) (r_ij . v_ij)/r, phi = c (1 - r^2/sigma^2)^4, explicit loops."""
    n = len(x)
    rate = 0.0
    npairs = 0
    for i in range(n):
        for j in range(i + 1, n):
            s = x[i] - x[j]
            s = s - box * np.round(s / box)
            r = np.sqrt(s @ s)
            if r < sigma:
                npairs += 1
                dphi = -8.0 * c_core * r / sigma**2 * (1 - r * r / sigma**2) ** 3
                rate += dphi * (s @ (v[i] - v[j])) / r
    return rate, npairs


# ----------------------------------------------------------------------------------------------
# Kernel
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("h", [1.0, 2.5])
def test_kernel_normalisation_2d(h):
    # midpoint rule over a Cartesian grid covering the plane (support is the disc r < h)
    n = 800
    dx = 2 * h / n
    c = -h + dx * (np.arange(n) + 0.5)
    X, Y = np.meshgrid(c, c, indexing="ij")
    integral = np.sum(lucy_W(np.hypot(X, Y), h, 2)) * dx * dx
    assert abs(integral - 1.0) < 1e-5
    assert np.all(lucy_W(np.array([h, 1.01 * h, 3 * h]), h, 2) == 0.0)


@pytest.mark.parametrize("h", [1.0, 2.5])
def test_kernel_normalisation_3d(h):
    n = 120
    dx = 2 * h / n
    c = -h + dx * (np.arange(n) + 0.5)
    X, Y, Z = np.meshgrid(c, c, c, indexing="ij")
    integral = np.sum(lucy_W(np.sqrt(X * X + Y * Y + Z * Z), h, 3)) * dx**3
    assert abs(integral - 1.0) < 1e-4


@pytest.mark.parametrize("d", [2, 3])
def test_kernel_derivative_and_F_by_finite_differences(d):
    h = 1.7
    r = np.linspace(0.01, 0.99, 99) * h
    e = 1e-6 * h
    dWdr_fd = (lucy_W(r + e, h, d) - lucy_W(r - e, h, d)) / (2 * e)
    np.testing.assert_allclose(lucy_dWdr(r, h, d), dWdr_fd, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(lucy_F(r, h, d), -dWdr_fd / r, rtol=1e-7, atol=1e-12)
    # F(0) finite = 12 C_d / h^(d+2), F >= 0, F = 0 outside the support
    C = 5 / np.pi if d == 2 else 105 / (16 * np.pi)
    assert lucy_F(0.0, h, d) == pytest.approx(12 * C / h ** (d + 2), rel=1e-14)
    assert np.all(lucy_F(r, h, d) >= 0)
    assert lucy_F(1.2 * h, h, d) == 0.0


# ----------------------------------------------------------------------------------------------
# Perfect lattices
# ----------------------------------------------------------------------------------------------


def test_square_lattice_2d_density_and_equilibrium():
    spacing, n_axis, h, H = 1.0, 12, 2.5, 5.0
    x = square_lattice(n_axis, spacing, 2)
    box = np.array([n_axis * spacing] * 2)
    N = len(x)
    m = np.full(N, 1.3)
    u = np.full(N, 0.8)
    v = np.tile([0.2, -0.1], (N, 1))  # uniform velocity: Galilean invariance, v_ij = 0
    out = reference_rates(x, v, u, m, box, h=h, H=H, **ALL_ON)

    # analytic lattice sums (explicit loop over lattice vectors, hand-written kernel)
    def lattice_sum(hk):
        k = int(np.ceil(hk / spacing))
        total = 0.0
        for n1 in range(-k, k + 1):
            for n2 in range(-k, k + 1):
                total += hand_lucy_2d(spacing * np.hypot(n1, n2), hk)
        return 1.3 * total

    np.testing.assert_allclose(out["rho"], lattice_sum(h), rtol=1e-13)
    np.testing.assert_allclose(out["rhobar"], lattice_sum(H), rtol=1e-13)
    # equation of state at the lattice densities
    rho, rb = lattice_sum(h), lattice_sum(H)
    T = 0.8 + 2.0 * rb
    np.testing.assert_allclose(out["T"], T, rtol=1e-13)
    np.testing.assert_allclose(out["p_rep"], rho * T / (1 - 0.5 * rho), rtol=1e-13)
    np.testing.assert_allclose(out["p_att"], -2.0 * rb**2, rtol=1e-13)
    # by symmetry every rate vanishes (all effects on)
    scale = np.max(np.abs(out["p_rep"])) / rho**2 * np.max(lucy_F(0.0, h, 2)) * h * rho
    assert np.max(np.abs(out["dvdt"])) < 1e-12 * scale
    assert np.max(np.abs(out["dudt"])) < 1e-12 * scale
    assert np.max(np.abs(out["grad_rhobar"])) < 1e-12 * rb
    assert np.max(np.abs(out["lap_rhobar"])) < 1e-12 * rb


def test_cubic_lattice_3d_density_and_equilibrium():
    spacing, n_axis, h, H = 1.0, 6, 1.25, 2.5
    x = square_lattice(n_axis, spacing, 3)
    box = np.array([n_axis * spacing] * 3)
    N = len(x)
    m = np.ones(N)
    u = np.full(N, 1.0)
    v = np.zeros((N, 3))
    out = reference_rates(x, v, u, m, box, h=h, H=H, **ALL_ON)

    def lattice_sum(hk):
        k = int(np.ceil(hk / spacing))
        total = 0.0
        for n1 in range(-k, k + 1):
            for n2 in range(-k, k + 1):
                for n3 in range(-k, k + 1):
                    total += hand_lucy_3d(spacing * np.sqrt(n1 * n1 + n2 * n2 + n3 * n3), hk)
        return total

    np.testing.assert_allclose(out["rho"], lattice_sum(h), rtol=1e-13)
    np.testing.assert_allclose(out["rhobar"], lattice_sum(H), rtol=1e-13)
    assert np.max(np.abs(out["dvdt"])) < 1e-11
    assert np.max(np.abs(out["dudt"])) < 1e-11


# ----------------------------------------------------------------------------------------------
# Periodic images
# ----------------------------------------------------------------------------------------------


def test_density_matches_explicit_image_sum():
    # independent of the minimum image: sum over the 3^d copies of the box explicitly
    box = np.array([10.5, 11.0])
    x, v, u, m = random_system(1, 40, box)
    x[:4] = [[0.05, 0.05], [10.45, 0.1], [0.2, 10.9], [10.4, 10.95]]  # corners
    h, H = 2.5, 5.0
    out = reference_rates(x, v, u, m, box, h=h, H=H)
    rho = np.zeros(len(x))
    rhobar = np.zeros(len(x))
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            shift = np.array([sx, sy]) * box
            s = x[:, None, :] - (x[None, :, :] + shift)
            r = np.sqrt(np.sum(s * s, axis=-1))
            rho += np.sum(m[None, :] * hand_lucy_2d(r, h), axis=1)
            rhobar += np.sum(m[None, :] * hand_lucy_2d(r, H), axis=1)
    np.testing.assert_allclose(out["rho"], rho, rtol=1e-13)
    np.testing.assert_allclose(out["rhobar"], rhobar, rtol=1e-13)


def _edge_system_2d():
    box = np.array([11.0, 11.0])
    x, v, u, m = random_system(2, 40, box)
    # particles within h of edges and corners, some of them neighbours only across a corner
    x[:8] = [[0.05, 0.05], [10.9, 0.1], [0.2, 10.9], [10.9, 10.95],
             [0.01, 5.0], [5.0, 10.99], [10.99, 4.5], [4.0, 0.02]]
    return x, v, u, m, box


@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize("shift", [[3.7, -8.2], [123.456, -77.7], [0.5, 10.6]])
def test_translation_invariance_2d(shift, adaptive):
    x, v, u, m, box = _edge_system_2d()
    params = dict(h=2.5, H=5.0, **ALL_ON, adaptive_h=adaptive, h_max_factor=1.1)
    ref = reference_rates(x, v, u, m, box, **params)
    xs = wrap_positions(x + np.array(shift), box)
    assert np.all((xs >= 0) & (xs < box))
    out = reference_rates(xs, v, u, m, box, **params)
    for key, val in ref.items():
        val = np.asarray(val)
        scale = max(np.max(np.abs(val)), 1e-300)
        np.testing.assert_allclose(out[key], val, rtol=1e-9, atol=1e-11 * scale, err_msg=key)
    # the test is only meaningful if the edge particles really interact across the boundary
    rij, r = pair_separations(x, box)
    assert r[0, 3] < 0.3 and r[0, 1] < 0.3


def test_translation_invariance_3d():
    box = np.array([6.2, 6.5, 6.3])
    x, v, u, m = random_system(3, 40, box)
    x[:3] = [[0.02, 0.03, 0.01], [6.15, 6.45, 6.25], [6.1, 0.05, 3.0]]
    params = dict(h=1.5, H=3.0, **ALL_ON)
    ref = reference_rates(x, v, u, m, box, **params)
    out = reference_rates(wrap_positions(x + np.array([-4.1, 17.3, 2.9]), box), v, u, m, box,
                          **params)
    for key, val in ref.items():
        scale = max(np.max(np.abs(val)), 1e-300)
        np.testing.assert_allclose(out[key], val, rtol=1e-9, atol=1e-11 * scale, err_msg=key)


# ----------------------------------------------------------------------------------------------
# Conservation
# ----------------------------------------------------------------------------------------------

CONSERVATION_CASES = [
    # (dimension, box, n, h, H)
    (2, [16.0, 16.0], 90, 2.5, 5.0),
    (3, [8.0, 8.0, 8.0], 80, 1.6, 3.2),
]


@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize("case", CONSERVATION_CASES)
def test_momentum_conservation_all_effects(case, adaptive):
    d, box, n, h, H = case
    box = np.array(box)
    x, v, u, m = random_system(10 + d, n, box)
    out = reference_rates(x, v, u, m, box, h=h, H=H, **ALL_ON,
                          adaptive_h=adaptive, h_max_factor=1.2)
    if adaptive:
        assert np.ptp(out["h"]) > 0.05 * h  # ADKE is really active
    f = m[:, None] * out["dvdt"]
    scale = np.sum(np.abs(f))
    assert scale > 1.0
    assert np.max(np.abs(np.sum(f, axis=0))) < 1e-13 * scale


@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize("case", CONSERVATION_CASES)
def test_energy_conservation_all_effects(case, adaptive):
    """d/dt [sum m (v^2/2 + u) + Phi] = sum m (v.dvdt + dudt) + dPhi/dt = 0.

    With adaptive_h the identity still holds exactly: every pair term stays symmetric in i, j
    under h_ij = (h_i + h_j)/2 and E does not depend on h explicitly (see report on
    equations.md's remark about grad-h terms).
    """
    d, box, n, h, H = case
    box = np.array(box)
    x, v, u, m = random_system(20 + d, n, box)
    out = reference_rates(x, v, u, m, box, h=h, H=H, **ALL_ON,
                          adaptive_h=adaptive, h_max_factor=1.2)
    kinetic_rate = np.sum(m * np.sum(v * out["dvdt"], axis=1))
    internal_rate = np.sum(m * out["dudt"])
    dphi, npairs = core_potential_rate(x, v, box, ALL_ON["core_strength"], ALL_ON["core_radius"])
    assert npairs > 0 and abs(dphi) > 0  # the core really contributes
    # each effect separately moves energy between the reservoirs; only the sum vanishes
    scale = abs(kinetic_rate) + abs(internal_rate) + abs(dphi)
    assert scale > 1.0
    assert abs(kinetic_rate + internal_rate + dphi) < 1e-12 * scale


def test_energy_rate_balance_per_effect():
    """Each dissipative effect on its own conserves E, and heats (du > 0 in total) as it should."""
    box = np.array([16.0, 16.0])
    x, v, u, m = random_system(31, 90, box)
    base = dict(h=2.5, H=5.0)
    for extra in [dict(eta=0.5), dict(eta_v=0.5), dict(alpha=1.0, beta=2.0)]:
        on = reference_rates(x, v, u, m, box, **base, **extra)
        off = reference_rates(x, v, u, m, box, **base)
        dK = np.sum(m * np.sum(v * (on["dvdt"] - off["dvdt"]), axis=1))
        dU = np.sum(m * (on["dudt"] - off["dudt"]))
        assert dU > 0 and dK < 0
        assert abs(dK + dU) < 1e-12 * abs(dU)
    # conduction: no force, sum m du = 0, heat flows from hot to cold
    T_on = reference_rates(x, v, u, m, box, **base, conductivity=0.4)
    T_off = reference_rates(x, v, u, m, box, **base)
    q = T_on["dudt"] - T_off["dudt"]
    np.testing.assert_array_equal(T_on["dvdt"], T_off["dvdt"])
    assert abs(np.sum(m * q)) < 1e-13 * np.sum(m * np.abs(q))
    assert np.sum(m * q * T_on["T"]) < 0  # anticorrelated with T: flux down the gradient


# ----------------------------------------------------------------------------------------------
# SPH gradient and Brookshaw laplacian approximate the continuum operators
# ----------------------------------------------------------------------------------------------


def _jittered_lattice(seed, n_axis=40, spacing=0.5, jitter=0.05):
    rng = np.random.default_rng(seed)
    x = square_lattice(n_axis, spacing, 2) + rng.uniform(-jitter, jitter, (n_axis**2, 2)) * spacing
    box = np.array([n_axis * spacing] * 2)
    return wrap_positions(x, box), box


def test_sph_gradient_of_linear_field_and_laplacian_of_quadratic():
    x, box = _jittered_lattice(4)
    hk = 2.0
    m = np.ones(len(x))
    rij, r = pair_separations(x, box)
    hpair = np.full(r.shape, hk)
    dens = np.sum(m[None, :] * lucy_W(r, hpair, 2), axis=1)
    interior = np.all((x > hk + 0.1) & (x < box - hk - 0.1), axis=1)  # no support across the seam
    assert interior.sum() > 300
    xc = x - box / 2

    c = np.array([0.7, -1.3])
    grad = sph_gradient(xc @ c, rij, r, hpair, m, dens, 2)
    err = np.abs(grad[interior] - c)
    assert np.max(err) < 0.05 * np.linalg.norm(c)
    assert np.mean(err) < 0.02 * np.linalg.norm(c)

    A, B, C = 0.4, 0.9, -0.15  # f = A x^2 + B x y + C y^2, laplacian 2A + 2C = 0.5
    f = A * xc[:, 0] ** 2 + B * xc[:, 0] * xc[:, 1] + C * xc[:, 1] ** 2
    lap = brookshaw_laplacian(f, r, hpair, m, dens, 2)
    exact = 2 * A + 2 * C
    # Brookshaw's estimate has a zeroth-order error ~ |grad f| x (jitter / h) on a disordered
    # lattice, so the pointwise check is loose and the mean (where it cancels) is tight
    err = lap[interior] - exact
    assert abs(np.mean(err)) < 0.02 * abs(exact)
    assert np.sqrt(np.mean(err**2)) < 0.2 * abs(exact)

    # the velocity gradient form (N, k) of the same operator
    vel = np.stack([xc @ c, 0.5 * xc[:, 0]], axis=1)
    G = sph_gradient(vel, rij, r, hpair, m, dens, 2)
    np.testing.assert_allclose(G[interior].mean(axis=0), [c, [0.5, 0.0]], atol=0.01)


def test_grad_and_laplacian_of_rhobar_on_mass_modulated_lattice():
    """Masses m_j = 1 + eps sin(k x_j) on a perfect lattice make rhobar_i = A + B sin(k x_i)
    exactly (lattice sums); the pass-2 estimates must approximate B k cos and -B k^2 sin."""
    n_axis, spacing, h, H, eps = 30, 1.0, 1.25, 2.5, 0.2
    x = square_lattice(n_axis, spacing, 2)
    box = np.array([n_axis * spacing] * 2)
    k = 2 * np.pi / box[0]
    m = 1 + eps * np.sin(k * x[:, 0])
    N = len(x)
    out = reference_rates(x, np.zeros((N, 2)), np.ones(N), m, box, h=h, H=H, M=0.1)

    kk = int(np.ceil(H))
    A = B = 0.0
    for n1 in range(-kk, kk + 1):
        for n2 in range(-kk, kk + 1):
            w = hand_lucy_2d(np.hypot(n1, n2) * spacing, H)
            A += w
            B += eps * w * np.cos(k * n1 * spacing)
    np.testing.assert_allclose(out["rhobar"], A + B * np.sin(k * x[:, 0]), rtol=1e-12)

    g_exact = B * k * np.cos(k * x[:, 0])
    assert np.max(np.abs(out["grad_rhobar"][:, 0] - g_exact)) < 0.03 * B * k
    assert np.max(np.abs(out["grad_rhobar"][:, 1])) < 1e-12
    L_exact = -B * k**2 * np.sin(k * x[:, 0])
    assert np.max(np.abs(out["lap_rhobar"] - L_exact)) < 0.05 * B * k**2


def test_capillary_tensor_and_korteweg_force():
    """Same mass-modulated lattice (rhobar = A + B sin(k x) exactly). With the exact g and L, eq. (3)
    gives C_xx = -M rhobar L + M g^2/2, C_yy = -M rhobar L - M g^2/2, and the continuum capillary
    acceleration -(1/rhobar) div C = M grad(lap rhobar) = -M B k^3 cos(k x) along x."""
    n_axis, spacing, h, H, eps, M = 30, 1.0, 1.25, 2.5, 0.2, 0.1
    x = square_lattice(n_axis, spacing, 2)
    box = np.array([n_axis * spacing] * 2)
    k = 2 * np.pi / box[0]
    m = 1 + eps * np.sin(k * x[:, 0])
    N = len(x)
    args = (x, np.zeros((N, 2)), np.ones(N), m, box)
    on = reference_rates(*args, h=h, H=H, M=M)
    off = reference_rates(*args, h=h, H=H, M=0.0, capillary=True)
    rb = on["rhobar"]
    B = np.polyfit(np.sin(k * x[:, 0]), rb, 1)[0]
    g = B * k * np.cos(k * x[:, 0])
    L = -B * k**2 * np.sin(k * x[:, 0])
    C = on["P_H"] - on["p_att"][:, None, None] * np.eye(2)
    scale = M * np.max(np.abs(rb * L))
    assert np.max(np.abs(C[:, 0, 0] - (-M * rb * L + M * g * g / 2))) < 0.05 * scale
    assert np.max(np.abs(C[:, 1, 1] - (-M * rb * L - M * g * g / 2))) < 0.05 * scale
    assert np.max(np.abs(C[:, 0, 1])) < 1e-12 * scale
    acc = on["dvdt"] - off["dvdt"]
    assert np.max(np.abs(acc[:, 0] + M * B * k**3 * np.cos(k * x[:, 0]))) < 0.1 * M * B * k**3
    assert np.max(np.abs(acc[:, 1])) < 1e-9 * M * B * k**3
    # the capillary energy exchange is reversible: sum m du = -sum m v.dv (zero here, v = 0)
    np.testing.assert_allclose(on["dudt"], off["dudt"], atol=1e-15)


def test_viscous_force_and_heating_sinusoidal_shear():
    """v_x = V sin(k y): dv_x/dt = (eta/rho) lap v_x and du/dt = (eta/rho) (dv_x/dy)^2."""
    n_axis, h, H, V, eta = 30, 2.5, 5.0, 0.05, 0.7
    x = square_lattice(n_axis, 1.0, 2)
    box = np.array([30.0, 30.0])
    k = 2 * np.pi / box[1]
    N = len(x)
    v = np.zeros((N, 2))
    v[:, 0] = V * np.sin(k * x[:, 1])
    on = reference_rates(x, v, np.ones(N), np.ones(N), box, h=h, H=H, eta=eta, eta_v=0.3)
    off = reference_rates(x, v, np.ones(N), np.ones(N), box, h=h, H=H)
    rho = on["rho"]
    acc = on["dvdt"] - off["dvdt"]
    scale = eta / np.mean(rho) * k**2 * V
    assert np.max(np.abs(acc[:, 0] + eta / rho * k**2 * V * np.sin(k * x[:, 1]))) < 0.1 * scale
    assert np.max(np.abs(acc[:, 1])) < 1e-12 * scale
    heat = on["dudt"] - off["dudt"]
    heat_exact = eta / rho * (V * k * np.cos(k * x[:, 1])) ** 2
    assert np.max(np.abs(heat - heat_exact)) < 0.12 * np.max(heat_exact)


def test_conduction_sinusoidal_temperature():
    """Without cohesion T = u; du/dt = (lambda/rho) lap T for T = 1 + dT sin(k x)."""
    n_axis, h, lam, dT = 30, 2.5, 0.4, 0.1
    x = square_lattice(n_axis, 1.0, 2)
    box = np.array([30.0, 30.0])
    k = 2 * np.pi / box[0]
    N = len(x)
    u = 1 + dT * np.sin(k * x[:, 0])
    args = (x, np.zeros((N, 2)), u, np.ones(N), box)
    on = reference_rates(*args, h=h, cohesion=False, conductivity=lam)
    off = reference_rates(*args, h=h, cohesion=False)
    exact = -lam / on["rho"] * k**2 * dT * np.sin(k * x[:, 0])
    assert np.max(np.abs(on["dudt"] - off["dudt"] - exact)) < 0.05 * np.max(np.abs(exact))


# ----------------------------------------------------------------------------------------------
# Hand-computed two-particle cases
# ----------------------------------------------------------------------------------------------


def test_two_particle_repulsive_pressure_force():
    h = 2.5
    box = np.array([20.0, 20.0])
    x = np.array([[10.0, 10.0], [11.3, 10.4]])
    v = np.array([[0.3, -0.1], [-0.2, 0.05]])
    u = np.array([1.1, 0.9])
    m = np.array([1.0, 2.0])
    out = reference_rates(x, v, u, m, box, h=h, cohesion=False)

    r12 = x[0] - x[1]
    r = np.sqrt(r12 @ r12)
    q = r / h
    W0 = 5 / (np.pi * h**2)
    Wr = 5 / (np.pi * h**2) * (1 + 3 * q) * (1 - q) ** 3
    F = 12 * (5 / np.pi) * (1 - q) ** 2 / h**4
    rho1 = m[0] * W0 + m[1] * Wr
    rho2 = m[1] * W0 + m[0] * Wr
    p1 = rho1 * u[0] / (1 - 0.5 * rho1)  # kb T = u without cohesion
    p2 = rho2 * u[1] / (1 - 0.5 * rho2)
    A = p1 / rho1**2 + p2 / rho2**2
    gradW = -F * r12  # grad_1 W_12
    dv1 = -m[1] * A * gradW
    dv2 = -m[0] * A * (-gradW)
    du1 = 0.5 * m[1] * A * ((v[0] - v[1]) @ gradW)
    du2 = 0.5 * m[0] * A * ((v[1] - v[0]) @ (-gradW))

    np.testing.assert_allclose(out["rho"], [rho1, rho2], rtol=1e-14)
    np.testing.assert_allclose(out["p_rep"], [p1, p2], rtol=1e-14)
    np.testing.assert_allclose(out["dvdt"], [dv1, dv2], rtol=1e-13)
    np.testing.assert_allclose(out["dudt"], [du1, du2], rtol=1e-13)
    assert np.dot(out["dvdt"][0], r12) > 0  # repulsive: pushes 1 away from 2
    np.testing.assert_array_equal(out["p_att"], 0.0)
    np.testing.assert_array_equal(out["rhobar"], out["rho"])


def _two_particle_sums(x, m, h, H):
    """Pass 1 by hand for two 2D particles within h of each other: r_12, |r_12|, F(r, h),
    F(r, H), rho (2,) and rhobar (2,), with the Lucy kernel written out (C_2 = 5 / pi)."""
    r12 = x[0] - x[1]
    r = np.sqrt(r12 @ r12)

    def WF(hk):
        q = r / hk
        return (5 / (np.pi * hk**2), 5 / (np.pi * hk**2) * (1 + 3 * q) * (1 - q) ** 3,
                60 / np.pi * (1 - q) ** 2 / hk**4)

    W0h, Wrh, Fh = WF(h)
    W0H, WrH, FH = WF(H)
    rho = np.array([m[0] * W0h + m[1] * Wrh, m[1] * W0h + m[0] * Wrh])
    rb = np.array([m[0] * W0H + m[1] * WrH, m[1] * W0H + m[0] * WrH])
    return r12, r, Fh, FH, rho, rb


def test_two_particle_with_cohesion_and_core():
    h, H, cc, sigma = 2.5, 5.0, 0.7, 1.6
    box = np.array([20.0, 20.0])
    x = np.array([[10.0, 10.0], [11.3, 10.4]])
    v = np.zeros((2, 2))
    u = np.array([1.1, 0.9])
    m = np.array([1.0, 2.0])
    out = reference_rates(x, v, u, m, box, h=h, H=H, core_strength=cc, core_radius=sigma)

    r12, r, Fh, FH, rho, rb = _two_particle_sums(x, m, h, H)
    T = u + 2.0 * rb
    prep = rho * T / (1 - 0.5 * rho)
    patt = -2.0 * rb**2
    Ah = prep[0] / rho[0] ** 2 + prep[1] / rho[1] ** 2
    AH = patt[0] / rb[0] ** 2 + patt[1] / rb[1] ** 2
    fcore = 8 * cc / sigma**2 * (1 - r * r / sigma**2) ** 3 * r12
    dv1 = m[1] * (Ah * Fh + AH * FH) * r12 + fcore / m[0]
    dv2 = -m[0] * (Ah * Fh + AH * FH) * r12 - fcore / m[1]
    np.testing.assert_allclose(out["T"], T, rtol=1e-14)
    np.testing.assert_allclose(out["sound_speed"], np.sqrt(2 * T) / (1 - 0.5 * rho), rtol=1e-14)
    np.testing.assert_allclose(out["dvdt"], [dv1, dv2], rtol=1e-13)
    assert out["core_energy"] == pytest.approx(cc * (1 - r * r / sigma**2) ** 4, rel=1e-14)


def test_two_particle_gradients():
    """Pass 2 by hand for two particles of unequal mass (so rho_1 != rho_2, rhobar_1 != rhobar_2)."""
    h, H = 2.5, 5.0
    box = np.array([20.0, 20.0])
    x = np.array([[10.0, 10.0], [11.3, 10.4]])
    v = np.array([[0.3, -0.1], [-0.2, 0.05]])
    m = np.array([1.0, 2.0])
    out = reference_rates(x, v, np.ones(2), m, box, h=h, H=H, eta=0.5, M=0.2)
    r12, r, Fh, FH, rho, rb = _two_particle_sums(x, m, h, H)
    gradh = -Fh * r12  # grad_1 W_12 with h; grad_2 W_21 = -gradh
    gradH = -FH * r12
    G1 = m[1] / rho[1] * np.outer(v[1] - v[0], gradh)
    G2 = m[0] / rho[0] * np.outer(v[0] - v[1], -gradh)
    np.testing.assert_allclose(out["velocity_gradient"], [G1, G2], rtol=1e-13)
    g1 = m[1] / rb[1] * (rb[1] - rb[0]) * gradH
    g2 = m[0] / rb[0] * (rb[0] - rb[1]) * (-gradH)
    np.testing.assert_allclose(out["grad_rhobar"], [g1, g2], rtol=1e-13)
    L1 = 2 * m[1] / rb[1] * (rb[1] - rb[0]) * FH
    L2 = 2 * m[0] / rb[0] * (rb[0] - rb[1]) * FH
    np.testing.assert_allclose(out["lap_rhobar"], [L1, L2], rtol=1e-13)


def test_viscous_pressure_tensor_structure_3d():
    """S is symmetric and traceless in d = 3: tr P^h = d (p_rep - eta_v tr G), P^h = P^h^T."""
    box = np.array([8.0, 8.0, 8.0])
    x, v, u, m = random_system(9, 60, box)
    out = reference_rates(x, v, u, m, box, h=1.6, H=3.2, eta=0.5, eta_v=0.2)
    P = out["P_h"]
    trG = np.trace(out["velocity_gradient"], axis1=1, axis2=2)
    assert np.max(np.abs(trG)) > 0.05
    np.testing.assert_allclose(np.trace(P, axis1=1, axis2=2), 3 * (out["p_rep"] - 0.2 * trG),
                               rtol=1e-12)
    np.testing.assert_allclose(P, np.transpose(P, (0, 2, 1)), rtol=1e-14)
    G = out["velocity_gradient"]
    dev = P - (np.trace(P, axis1=1, axis2=2) / 3)[:, None, None] * np.eye(3)
    np.testing.assert_allclose(dev, -0.5 * (G + np.transpose(G, (0, 2, 1)))
                               + (trG / 3)[:, None, None] * np.eye(3), atol=1e-12)


def test_two_particle_artificial_viscosity_and_conduction():
    h, alpha, beta, lam = 2.5, 1.0, 2.0, 0.4
    box = np.array([20.0, 20.0])
    x = np.array([[10.0, 10.0], [11.3, 10.4]])
    m = np.array([1.0, 2.0])
    u = np.array([1.1, 0.9])
    r12 = x[0] - x[1]
    r = np.sqrt(r12 @ r12)
    q = r / h
    F = 60 / np.pi * (1 - q) ** 2 / h**4
    for v, approaching in [(np.array([[0.3, 0.1], [-0.2, -0.05]]), True),
                           (np.array([[-0.3, -0.1], [0.2, 0.05]]), False)]:
        on = reference_rates(x, v, u, m, box, h=h, cohesion=False, alpha=alpha, beta=beta,
                             conductivity=lam)
        off = reference_rates(x, v, u, m, box, h=h, cohesion=False)
        v12 = v[0] - v[1]
        vr = v12 @ r12
        assert (vr < 0) == approaching
        rho, c, T = on["rho"], on["sound_speed"], on["T"]
        mu = h * vr / (r * r + 0.01 * h * h)
        Pi = (-alpha * 0.5 * (c[0] + c[1]) * mu + beta * mu * mu) / (0.5 * (rho[0] + rho[1]))
        Pi = Pi if approaching else 0.0
        gradW = -F * r12
        dv_av = np.array([-m[1] * Pi * gradW, m[0] * Pi * gradW])
        cond = 2 * lam * (T[0] - T[1]) * F / (rho[0] * rho[1])
        du_extra = np.array([0.5 * m[1] * Pi * (v12 @ gradW) - m[1] * cond,
                             0.5 * m[0] * Pi * (v12 @ gradW) + m[0] * cond])
        np.testing.assert_allclose(on["dvdt"] - off["dvdt"], dv_av, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(on["dudt"] - off["dudt"], du_extra, rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------------------------
# Viscous stress in homogeneous flows
# ----------------------------------------------------------------------------------------------


def _patch(n_axis=20, spacing=1.0, box_len=44.0):
    x = square_lattice(n_axis, spacing, 2) + (box_len - n_axis * spacing) / 2
    box = np.array([box_len, box_len])
    lo, hi = x.min(axis=0), x.max(axis=0)
    return x, box, lo, hi


def test_viscous_stress_uniform_shear():
    x, box, lo, hi = _patch()
    N = len(x)
    h, eta, eta_v, gamma = 2.5, 0.7, 0.3, 0.05
    v = np.zeros((N, 2))
    v[:, 0] = gamma * x[:, 1]
    out = reference_rates(x, v, np.ones(N), np.ones(N), box, h=h, eta=eta, eta_v=eta_v)
    interior = np.all((x > lo + 2 * h + 0.5) & (x < hi - 2 * h - 0.5), axis=1)
    assert interior.sum() >= 36
    G = out["velocity_gradient"][interior]
    # the (uncorrected) SPH gradient of a linear field on a lattice with h / spacing = 2.5 is
    # accurate to ~1.5 %
    np.testing.assert_allclose(G, np.broadcast_to([[0, gamma], [0, 0]], G.shape), atol=0.03 * gamma)
    P = out["P_h"][interior]
    p = out["p_rep"][interior]
    np.testing.assert_allclose(P[:, 0, 1], -eta * gamma, rtol=0.03)
    np.testing.assert_allclose(P[:, 1, 0], -eta * gamma, rtol=0.03)
    np.testing.assert_allclose(P[:, 0, 0] - p, 0.0, atol=0.01 * eta * gamma)
    np.testing.assert_allclose(P[:, 1, 1] - p, 0.0, atol=0.01 * eta * gamma)


def test_viscous_stress_uniform_expansion():
    x, box, lo, hi = _patch()
    N = len(x)
    h, eta, eta_v, eps = 2.5, 0.7, 0.3, 0.04
    v = eps * (x - box / 2)
    out = reference_rates(x, v, np.ones(N), np.ones(N), box, h=h, eta=eta, eta_v=eta_v)
    interior = np.all((x > lo + 2 * h + 0.5) & (x < hi - 2 * h - 0.5), axis=1)
    P = out["P_h"][interior]
    p = out["p_rep"][interior]
    # S = 0, tr G = d eps: P = p - eta_v d eps on the diagonal
    np.testing.assert_allclose(P[:, 0, 0] - p, -eta_v * 2 * eps, rtol=0.03)
    np.testing.assert_allclose(P[:, 1, 1] - p, -eta_v * 2 * eps, rtol=0.03)
    np.testing.assert_allclose(P[:, 0, 1], 0.0, atol=1e-3 * eta_v * eps)


# ----------------------------------------------------------------------------------------------
# Switches, ADKE, thermostat
# ----------------------------------------------------------------------------------------------


def test_switches():
    box = np.array([16.0, 16.0])
    x, v, u, m = random_system(5, 60, box)
    base = reference_rates(x, v, u, m, box)
    off = reference_rates(x, v, u, m, box, **ALL_ON, capillary=False, viscosity=False,
                          artificial_viscosity=False, conduction=False, anti_clumping=False)
    for key in base:
        np.testing.assert_array_equal(off[key], base[key], err_msg=key)
    with pytest.raises(ValueError):
        reference_rates(x, v, u, m, box, cohesion=False, M=0.1)
    with pytest.raises(ValueError):
        reference_rates(x, v, u, m, box, cohesion=False, capillary=True)
    with pytest.raises(ValueError):  # H_ij > L/2: images would be missed
        reference_rates(x, v, u, m, box, H=8.5)
    nocoh = reference_rates(x, v, u, m, box, cohesion=False, kb=1.5)
    np.testing.assert_allclose(nocoh["T"], u / 1.5, rtol=1e-15)
    # pass 2 only when capillary or viscosity is on (or forced)
    assert np.all(base["velocity_gradient"] == 0) and np.all(base["grad_rhobar"] == 0)
    forced = reference_rates(x, v, u, m, box, gradients=True)
    assert np.any(forced["velocity_gradient"] != 0) and np.any(forced["lap_rhobar"] != 0)
    np.testing.assert_allclose(forced["dvdt"], base["dvdt"], rtol=1e-13)


def test_adke_smoothing_lengths():
    box = np.array([16.0, 16.0])
    x, v, u, m = random_system(6, 90, box)
    h0, H0 = 2.5, 5.0
    out = reference_rates(x, v, u, m, box, h=h0, H=H0, adaptive_h=True, adke_k=1.1, adke_eps=0.5,
                          h_min_factor=0.7, h_max_factor=1.3)
    _, r = pair_separations(x, box)
    pilot = np.array([np.sum(m * hand_lucy_2d(r[i], h0)) for i in range(len(x))])
    g = np.prod(pilot ** (1.0 / len(pilot)))
    h_exp = np.minimum(np.maximum(h0 * 1.1 * np.sqrt(g / pilot), 0.7 * h0), 1.3 * h0)
    np.testing.assert_allclose(out["h"], h_exp, rtol=1e-12)
    np.testing.assert_allclose(out["H"], 2.0 * h_exp, rtol=1e-12)
    # denser regions get smaller h
    assert np.corrcoef(pilot, out["h"])[0, 1] < -0.5
    # rho_i uses h_ij = (h_i + h_j)/2
    i = 7
    rho_i = np.sum(m * hand_lucy_2d(r[i], 0.5 * (h_exp[i] + h_exp)))
    assert out["rho"][i] == pytest.approx(rho_i, rel=1e-12)
    h_i, H_i, p = adke_smoothing_lengths(r, m, h0, H0, 2, 1.1, 0.5, 0.7, 1.3)
    np.testing.assert_allclose(p, pilot, rtol=1e-13)


@pytest.mark.parametrize("tau", [0.0, 0.5])
def test_thermostat(tau):
    box = np.array([16.0, 16.0])
    x, v, u, m = random_system(7, 60, box)
    dt, T_target = 0.01, 3.0
    before = reference_rates(x, v, u, m, box)
    Tbar = np.sum(m * before["T"]) / np.sum(m)
    u_new, work = reference_thermostat(u, m, before["T"], T_target, dt, tau=tau)
    after = reference_rates(x, v, u_new, m, box)  # same positions: rhobar unchanged
    s = T_target / Tbar if tau <= dt else 1 + dt / tau * (T_target / Tbar - 1)
    np.testing.assert_allclose(after["T"], s * before["T"], rtol=1e-12)
    Tbar_after = np.sum(m * after["T"]) / np.sum(m)
    if tau == 0.0:
        assert Tbar_after == pytest.approx(T_target, rel=1e-12)
    else:
        assert Tbar_after == pytest.approx(Tbar + dt / tau * (T_target - Tbar), rel=1e-12)
    e0 = total_energy(v, u, m, before["core_energy"])
    e1 = total_energy(v, u_new, m, after["core_energy"])
    assert work == pytest.approx(e1 - e0, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# Integrators
# ----------------------------------------------------------------------------------------------


def _damped_oscillator(omega=2.0, damping=0.3, box=(100.0, 100.0)):
    """dv/dt = -omega^2 (x - x0) - damping v, du/dt = damping |v|^2 (energy bookkeeping)."""
    box = np.array(box)
    x0 = box / 2

    def rates_fn(x, v, u):
        return {"dvdt": -omega**2 * (x - x0) - damping * v,
                "dudt": damping * np.sum(v * v, axis=1)}

    def exact(x_init, t):
        # underdamped solution per axis with v(0) = 0
        wd = np.sqrt(omega**2 - damping**2 / 4)
        y0 = x_init - x0
        e = np.exp(-damping * t / 2)
        y = e * (y0 * np.cos(wd * t) + damping / 2 / wd * y0 * np.sin(wd * t))
        return x0 + y

    return box, rates_fn, exact


@pytest.mark.parametrize("stepper, order", [("rk4", 4), ("verlet", 2)])
def test_integrator_order(stepper, order):
    box, rates_fn, exact = _damped_oscillator()
    x_init = np.array([[51.0, 49.5], [50.3, 50.0]])
    t_end = 2.0
    errors = []
    for nsteps in (40, 80):
        dt = t_end / nsteps
        state = {"x": x_init.copy(), "v": np.zeros_like(x_init), "u": np.zeros(2), "box": box}
        rates = None
        for _ in range(nsteps):
            if stepper == "rk4":
                state = rk4_step(state, dt, rates_fn)
            else:
                state, rates = verlet_step(state, dt, rates_fn, rates)
        errors.append(np.max(np.abs(state["x"] - exact(x_init, t_end))))
    ratio = errors[0] / errors[1]
    assert 2 ** order * 0.75 < ratio < 2 ** order * 1.3, (errors, ratio)


def test_integrators_conserve_sph_energy():
    box = np.array([12.0, 12.0])
    x, v, u, m = random_system(8, 20, box, vscale=0.3)
    params = dict(h=2.5, H=5.0, M=0.3, eta=0.5, eta_v=0.2, conductivity=0.4,
                  core_strength=0.5, core_radius=1.0)
    rates_fn = make_rates_fn(m, box, **params)
    E0 = total_energy(v, u, m, rates_fn(x, v, u)["core_energy"])
    drift = {}
    for name in ("rk4", "verlet"):
        state = {"x": x.copy(), "v": v.copy(), "u": u.copy(), "box": box}
        rates = None
        for _ in range(20):
            if name == "rk4":
                state = rk4_step(state, 0.01, rates_fn)
            else:
                state, rates = verlet_step(state, 0.01, rates_fn, rates)
        assert np.all((state["x"] >= 0) & (state["x"] < box))
        E1 = total_energy(state["v"], state["u"], m,
                          rates_fn(state["x"], state["v"], state["u"])["core_energy"])
        drift[name] = abs(E1 - E0) / abs(E0)
    assert drift["rk4"] < 1e-8
    assert drift["verlet"] < 1e-4
