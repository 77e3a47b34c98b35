"""benchmarks/coexistence/mean_field.py: the continuum limit of the discrete equations for a
flat slab. Its acceleration must be the NumPy reference's on a fine lattice whose particle
masses carry the same density profile, and at M = 0 its slab must sit on the exact binodal
(the equations derive from a free energy whose bulk is the van der Waals one)."""

import numpy as np
import pytest
from conftest import load_script
from reference_numpy import reference_rates

from warpvdw.eos import VanDerWaals


@pytest.fixture(scope="module")
def mean_field():
    return load_script("benchmarks/coexistence/mean_field.py")


def test_projected_kernels_keep_the_2d_moments(mean_field):
    """int W1 ds = int W d^2r = 1 and int s K(s) ds = int x^2 F d^2r = 1 (K = s F1)."""
    s = np.linspace(-3.0, 3.0, 6001)
    W1, F1 = mean_field.projected_kernels(s, 3.0)
    ds = s[1] - s[0]
    assert np.sum(W1) * ds == pytest.approx(1.0, rel=1e-6)
    assert np.sum(s * s * F1) * ds == pytest.approx(1.0, rel=1e-6)
    assert W1[s.size // 2] > 0 and W1[0] == W1[-1] == 0.0


@pytest.mark.parametrize("M", [0.0, 2.0])
def test_acceleration_is_the_reference_on_a_lattice(mean_field, M):
    """Particles on a square lattice (spacing 0.2, box 12 x 4.4, h = 1, H = 2, periodic) with
    masses n(x) dx dy, n = 1 + 0.3 cos(2 pi x / 12) + 0.1 sin(4 pi x / 12), at rest with
    u = T - a rhobar (uniform T = 0.9): the reference's rho, rhobar, grad rhobar, lap rhobar and
    dv_x/dt at each particle against the 1D fields at its x (the lattice sum over rows against
    the y integral of the projected kernels: rho and rhobar to 0.2 %, the rest to 0.5 % of
    each field's largest value)."""
    spacing, Lx, Ly, h, H, T = 0.2, 12.0, 4.4, 1.0, 2.0, 0.9
    xs = (np.arange(round(Lx / spacing)) + 0.5) * spacing
    ys = (np.arange(round(Ly / spacing)) + 0.5) * spacing
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel()], -1)

    def profile(x1):
        return 1.0 + 0.3 * np.cos(2 * np.pi * x1 / Lx) + 0.1 * np.sin(4 * np.pi * x1 / Lx)

    m = profile(x[:, 0]) * spacing * spacing
    box = np.array([Lx, Ly])
    kw = dict(h=h, H=H, M=M)
    first = reference_rates(x, np.zeros_like(x), np.zeros(len(x)), m, box, **kw)
    ref = reference_rates(x, np.zeros_like(x), T - 2.0 * first["rhobar"], m, box, **kw)
    assert np.allclose(ref["T"], T)

    slab = mean_field.Slab(Lx, spacing, h, H)
    n = profile(slab.x)
    f = mean_field.fields(slab, n, M)
    column = np.repeat(np.arange(xs.size), ys.size)       # the grid cell of each particle
    assert np.allclose(ref["rho"], f["rho"][column], rtol=2e-3)
    assert np.allclose(ref["rhobar"], f["rhobar"][column], rtol=2e-3)
    acc = mean_field.acceleration(slab, n, T, M)
    scale = np.abs(acc).max()
    assert scale > 0.05                                   # the profile is far from steady
    assert np.abs(ref["dvdt"][:, 0] - acc[column]).max() < 5e-3 * scale
    assert np.abs(ref["dvdt"][:, 1]).max() < 1e-6 * scale
    if M:
        g, L = f["g"], f["L"]
        assert np.abs(ref["grad_rhobar"][:, 0] - g[column]).max() < 5e-3 * np.abs(g).max()
        assert np.abs(ref["lap_rhobar"] - L[column]).max() < 5e-3 * np.abs(L).max()


def test_slab_at_M_0_sits_on_the_exact_binodal(mean_field):
    """At M = 0 the continuum equations have a free energy with the van der Waals bulk, so
    their flat slab's bulk densities are the exact coexistence densities (to the grid's and
    the finite box's error, here < 2e-4)."""
    T = 0.9
    exact = VanDerWaals().coexistence(T)
    slab = mean_field.Slab(120.0, 0.2, 3.0, 6.0)
    d = np.abs(slab.x - 60.0) - 24.0
    start = exact.rho_gas + (exact.rho_liquid - exact.rho_gas) * (1 - np.tanh(d / 3.0)) / 2
    n, residual, converged = mean_field.solve(slab, start, T, 0.0, 1.0, 200)
    assert converged and residual < 1e-8
    liquid, vapour = mean_field.bulk_densities(slab, mean_field.fields(slab, n, 0.0)["rho"])
    assert liquid == pytest.approx(exact.rho_liquid, rel=1e-4)
    assert vapour == pytest.approx(exact.rho_gas, rel=2e-4)
    # the start was not already the answer: its own bulk is off by more
    assert abs(start.mean() - n.mean()) < 1e-12
    assert np.abs(n - start).max() > 0.01


@pytest.mark.parametrize("kernel", ["H", "h"])
def test_capillary_potential_is_the_derivative_of_the_energy(mean_field, kernel):
    """mu_cap(x) dx = dE_cap / dn_x: the adjoint code against central differences of E_cap
    along a random smooth direction, with g of rhobar (H) and of rho (h)."""
    slab = mean_field.Slab(24.0, 0.1, 1.0, 2.0)
    x = slab.x
    n = 0.8 + 0.5 * np.cos(2 * np.pi * x / 24.0) + 0.2 * np.sin(6 * np.pi * x / 24.0)
    rng = np.random.default_rng(3)
    direction = sum(rng.normal() * np.cos(2 * np.pi * k * x / 24.0 + rng.uniform(0, 6.3))
                    for k in range(1, 8))
    eps = 1e-5
    numeric = (mean_field.capillary_energy(slab, n + eps * direction, 1.5, kernel)
               - mean_field.capillary_energy(slab, n - eps * direction, 1.5, kernel)) / (2 * eps)
    analytic = np.sum(mean_field.capillary_potential(slab, n, 1.5, kernel=kernel)
                      * direction) * slab.dx
    assert abs(numeric) > 1e-3
    assert analytic == pytest.approx(numeric, rel=1e-6)


def test_variational_capillary_leaves_the_binodal_alone(mean_field):
    """A capillary force derived from E_cap, with g the gradient of rhobar or of rho, cannot
    move the coexisting bulk densities (the energy vanishes in a uniform bulk), where the paper's tensor moves the vapour at T = 0.9 by
    over 2 % (docs/phase_diagram.md, "Why M moves the vapour")."""
    T = 0.9
    exact = VanDerWaals().coexistence(T)
    slab = mean_field.Slab(120.0, 0.2, 3.0, 6.0)
    d = np.abs(slab.x - 60.0) - 24.0
    start = exact.rho_gas + (exact.rho_liquid - exact.rho_gas) * (1 - np.tanh(d / 3.0)) / 2
    bulk = {}
    for capillary in ("variational", "variational_h", "paper"):
        n, residual, converged = mean_field.solve(slab, start, T, 1.0, 1.0, 200, capillary)
        # (the h kernel's g, 15 grid cells to its h, stalls at max|a_x| ~ 3e-8 on this grid)
        assert converged and residual < (1e-7 if capillary == "variational_h" else 1e-8)
        bulk[capillary] = mean_field.bulk_densities(slab, mean_field.fields(slab, n, 0.0)["rho"])
    for capillary in ("variational", "variational_h"):
        liquid, vapour = bulk[capillary]
        assert liquid == pytest.approx(exact.rho_liquid, rel=1e-4)
        assert vapour == pytest.approx(exact.rho_gas, rel=3e-4)
    assert bulk["paper"][1] < 0.98 * exact.rho_gas


def test_interface_width_recovers_the_tanh_of_a_periodic_slab(mean_field):
    """A periodic slab whose rho is the fitted model itself at both interfaces (liquid 1.3 in
    the middle 40 %, vapour 0.12) returns the model's w, for a narrow and a wide interface."""
    slab = mean_field.Slab(100.0, 0.1, 3.0, 6.0)
    half = mean_field.SLAB_FRACTION * slab.length / 2
    depth = half - np.abs(slab.x - slab.length / 2)           # distance into the liquid
    for w in (1.5, 4.0):
        rho = 0.12 + 0.5 * (1.3 - 0.12) * (1 + np.tanh(depth / w))
        assert mean_field.interface_width(slab, rho) == pytest.approx(w, rel=1e-6)


def test_the_command_refuses_a_box_too_short_and_runs_an_auto_sized_one(mean_field, capsys):
    """--length below 6 H: one line naming the field and its bound, exit 2; the auto box of
    `vapour_0.7_k5.yaml` at T = 0.8 (53.1 at H = 6, 8.9 H) runs, converges and prints the
    width."""
    with pytest.raises(SystemExit) as exit_info:
        mean_field.main(["--length", "30"])
    assert exit_info.value.code == 2
    assert "--length: got 30; allowed: >= 6 H = 36" in capsys.readouterr().err
    assert mean_field.main(["--temperatures", "0.8", "--M", "0", "--length", "53.13725"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert "width" in line and "NOT CONVERGED" not in line
