"""Scene measurements (`warpvdw.scenes.measurements`): estimators on synthetic data with known answers,
the Warp virial pass against the NumPy pair forces (themselves checked against the kernels'
accelerations), and tiny real runs through `run_scene`."""

import math
import warnings

import numpy as np
import pytest
from reference_virial import pair_forces, particle_virial

from warpvdw import Batch, Physics
from warpvdw.engine.virial import particle_virials
from warpvdw.scenes.measurements import (
    DropletObserver,
    QuenchObserver,
    _batch_arrays,
    density_profile,
    disc_radius,
    domain_size,
    field_pressure,
    fit_slab_profile,
    grid_density,
    observers_for,
    periodic_centre,
    projected_kernel,
    slab_profile_model,
    surface_tension_from_profile,
    surface_tension_from_tensor,
    temperature_sums,
)
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.runner import run_scene


# ----------------------------------------------------------------------------- profile fit
@pytest.mark.parametrize("rho_l,rho_g,w", [(1.45, 0.07, 1.8), (1.2, 0.3, 4.0)])
def test_profile_fit_recovers_known_tanh(rho_l, rho_g, w):
    rng = np.random.default_rng(3)
    L = 60.0
    x = (np.arange(128) + 0.5) * L / 128
    x1, x2 = 18.3, 41.1
    rho = slab_profile_model(x, rho_l, rho_g, x1, x2, w) + rng.normal(0, 0.01, x.size)
    fit = fit_slab_profile(x, rho, L)
    assert fit["ok"]
    assert fit["rho_liquid"] == pytest.approx(rho_l, abs=0.01)
    assert fit["rho_gas"] == pytest.approx(rho_g, abs=0.01)
    assert fit["width"] == pytest.approx(w, rel=0.05)
    assert fit["x1"] == pytest.approx(x1, abs=0.2) and fit["x2"] == pytest.approx(x2, abs=0.2)
    assert 0 < fit["width_err"] < 0.1 * w


def test_profile_fit_rejects_flat_profile():
    x = np.linspace(0, 40, 64)
    assert not fit_slab_profile(x, np.full(64, 0.6), 40.0)["ok"]


# ----------------------------------------------------------------------------- surface tension
def test_surface_tension_from_synthetic_pressure_profile():
    """P_N = p0, P_T = p0 - A sech^2((x - x_k)/w) at two interfaces:
    1/2 int (P_N - P_T) dx = 1/2 * 2 * (2 A w) = 2 A w."""
    L, A, w, p0 = 50.0, 0.3, 1.7, 0.05
    x = (np.arange(400) + 0.5) * L / 400
    pt = p0 - A / np.cosh((x - 15.0) / w) ** 2 - A / np.cosh((x - 35.0) / w) ** 2
    gamma = surface_tension_from_profile(x, np.full_like(x, p0), pt)
    assert gamma == pytest.approx(2 * A * w, rel=1e-3)
    # the tensor route: the box integral of the same field
    dx = x[1] - x[0]
    Ly = 12.0
    total = np.diag([p0 * L * Ly, pt.sum() * dx * Ly])
    assert surface_tension_from_tensor(total, [L, Ly]) == pytest.approx(2 * A * w, rel=1e-3)
    assert surface_tension_from_tensor(np.eye(2) * 3.0, [L, Ly]) == 0.0


# ----------------------------------------------------------------------------- geometry
def test_periodic_centre_across_the_boundary():
    rng = np.random.default_rng(0)
    L = 30.0
    x = np.mod(rng.normal(1.0, 2.0, 500), L)   # a cluster straddling x = 0
    c = periodic_centre(x, L)
    assert min(abs(c - 1.0), abs(c - 1.0 - L)) < 0.3
    assert periodic_centre(np.array([14.0, 16.0]), L) == pytest.approx(15.0)


def test_projected_kernel_normalised():
    s = np.linspace(-3, 3, 6001)
    for dim in (2, 3):
        assert np.trapezoid(projected_kernel(s, 2.5, dim), s) == pytest.approx(1.0, abs=2e-3)
    assert projected_kernel(2.6, 2.5) == 0.0


def test_density_profile_conserves_mass_and_recentres():
    rng = np.random.default_rng(1)
    box = np.array([40.0, 12.0])
    # a dense band at x in [0, 8) U [36, 40): centre at x = 2 (across the boundary)
    dense = np.column_stack([np.mod(rng.uniform(-4, 4, 900), 40), rng.uniform(0, 12, 900)])
    gas = rng.random((100, 2)) * box
    pos = np.concatenate([dense, gas])
    m = np.full(len(pos), 0.5)
    c = periodic_centre(pos[:, 0], box[0], m)
    x, rho = density_profile(pos, m, box, 2.5, 128, centre=c)
    assert np.sum(rho) * (x[1] - x[0]) * box[1] == pytest.approx(m.sum(), rel=1e-3)
    # the band now sits in the middle of the box
    assert abs(np.sum(x * rho) / np.sum(rho) - 20.0) < 0.5
    assert rho[64] > 5 * rho[0]


def test_temperature_sums_by_particle_loop():
    """Against a particle-by-particle loop: the recentring wraps particles across x = 0 and
    x = L_x (x just below L_x, at 0, negative), each lands in the bin its shifted x gives."""
    rng = np.random.default_rng(4)
    box = np.array([30.0, 9.0])
    n_bins = 16
    pos = rng.random((300, 2)) * box
    pos[:3, 0] = [0.0, 30.0 - 1e-9, 29.5]
    m = rng.uniform(0.2, 0.4, 300)
    T = rng.uniform(0.5, 1.5, 300)
    centre = 27.0                                 # moved to 15: x -> x - 12 (mod 30)
    mT, msum = temperature_sums(pos, m, T, box, n_bins, centre)
    want_mT, want_m = np.zeros(n_bins), np.zeros(n_bins)
    for x, mi, Ti in zip(pos[:, 0], m, T):
        xs = (x - 12.0) % 30.0
        b = int(xs // (30.0 / n_bins))
        want_mT[b] += mi * Ti
        want_m[b] += mi
    np.testing.assert_allclose(mT, want_mT, rtol=1e-12)
    np.testing.assert_allclose(msum, want_m, rtol=1e-12)
    # uncentred: the bins of the raw x
    _, m0 = temperature_sums(pos, m, T, box, n_bins)
    assert m0[0] == pytest.approx(m[(pos[:, 0] < 30.0 / n_bins)].sum())


def test_disc_radius_of_particle_disc():
    """Particles on a jittered lattice at density 1.4 inside a disc of radius 9, 0.1 outside."""
    rng = np.random.default_rng(2)
    box = np.array([40.0, 40.0])
    R0, centre = 9.0, np.array([5.0, 33.0])  # the disc wraps around two edges
    pts = []
    for rho, inside in ((1.4, True), (0.1, False)):
        n_side = int(round(math.sqrt(rho * box.prod())))
        g = (np.arange(n_side) + 0.5) / n_side * box[0]
        lat = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
        lat += rng.uniform(-0.2, 0.2, lat.shape) * box[0] / n_side
        d = lat - centre
        d -= box * np.round(d / box)
        r = np.linalg.norm(d, axis=1)
        pts.append(lat[(r < R0) == inside])
    pos = np.mod(np.concatenate(pts), box)
    field, cell = grid_density(pos, np.ones(len(pos)), box, 2.5)
    assert field.sum() * np.prod(cell) == pytest.approx(len(pos), rel=1e-9)
    assert disc_radius(field, cell, 0.75) == pytest.approx(R0, rel=0.03)


# ----------------------------------------------------------------------------- domain size
def test_domain_size_of_known_wavelength():
    box = np.array([48.0, 24.0])
    nx, ny = 96, 48
    x = (np.arange(nx) + 0.5) * box[0] / nx
    field = np.broadcast_to((1 + np.cos(2 * np.pi * x / 12.0))[:, None], (nx, ny))
    assert domain_size(field, box) == pytest.approx(12.0, rel=1e-6)
    # a 2D pattern with both kx = 2 pi / 8 and ky = 2 pi / 8: |k| of each is 2 pi / 8
    y = (np.arange(ny) + 0.5) * box[1] / ny
    field2 = np.cos(2 * np.pi * x / 8.0)[:, None] + np.cos(2 * np.pi * y / 8.0)[None, :]
    assert domain_size(field2, box) == pytest.approx(8.0, rel=1e-6)


def test_domain_size_from_particles_with_modulated_density():
    rng = np.random.default_rng(4)
    box = np.array([64.0, 32.0])
    lam = 16.0
    # rejection-sample 4000 particles with density proportional to 1 + 0.95 cos(2 pi x / lam)
    cand = rng.random((20000, 2)) * box
    keep = rng.random(20000) < (1 + 0.95 * np.cos(2 * np.pi * cand[:, 0] / lam)) / 1.95
    pos = cand[keep][:4000]
    field, _, shot = grid_density(pos, np.ones(len(pos)), box, 2.5, spectrum=True)
    assert domain_size(field, box, shot_noise=shot) == pytest.approx(lam, rel=0.05)
    # without the shot-noise subtraction the white noise pulls L down
    assert domain_size(field, box) < 0.9 * lam
    # the predicted shot noise is the power of an uncorrelated fluid (mean over realisations)
    power, noise = 0.0, 0.0
    for _ in range(10):
        f, _, s = grid_density(rng.random((4000, 2)) * box, np.ones(4000), box, 2.5, spectrum=True)
        power = power + np.abs(np.fft.fftn(f - f.mean())) ** 2
        noise = noise + s
    low = (slice(1, 12), slice(0, 12))  # the k where the kernel leaves most of the power
    assert np.mean(power[low]) / np.mean(noise[low]) == pytest.approx(1.0, abs=0.1)
    # guard: a uniform fluid has no such length (raw estimate: L of order h)
    assert domain_size(f, box) < 0.5 * lam


# ----------------------------------------------------------------------------- pair forces, virial
PAIR_CASES = [
    (Physics(h=2.5, H=5.0), 0.0, (16.0, 14.0)),
    (Physics(h=2.5, H=5.0, eta=0.3, alpha=0.5, beta=0.5, core_strength=0.2, core_radius=1.0), 2.0,
     (16.0, 14.0)),
    (Physics(h=2.5, H=5.0, eta=0.3, adaptive_h=True), 1.0, (21.0, 21.0)),
    (Physics(h=2.5, H=5.0, alpha=1.0, beta=2.0), 0.0, (11.0, 16.0)),
]


def _random_batch(physics, M, box, precision="float64", integrator="verlet", seed=7,
                  number_density=0.7):
    """Two replicas of uniform random particles: many pairs cross the periodic faces."""
    rng = np.random.default_rng(seed)
    box = np.asarray(box)
    n = int(number_density * box.prod())
    x = rng.random((2, n, box.size)) * box
    v = rng.normal(0, 0.3, x.shape)
    u = rng.uniform(0.5, 1.0, (2, n))
    return Batch(x, v, u, box=box, physics=physics, gradient_coefficient=M, precision=precision,
                 device="cpu", masses=rng.uniform(0.5, 1.5, (2, n)), integrator=integrator,
                 dt=0.002)


def _reference_args(b, a, r):
    args = (a["positions"][r], a["velocities"][r], a["masses"][r], a["density"][r],
            a["stress_h"][r], a["stress_H"][r], b.box, b.physics, b.effects)
    return args, dict(hs=None if a["hs"] is None else a["hs"][r], sound_speed=a["sound_speed"][r])


@pytest.mark.parametrize("physics,M,box", PAIR_CASES)
def test_pair_forces_reproduce_the_kernel_accelerations(physics, M, box):
    """The reference: sum_j f_ij / m_i equals dv_i/dt of the Warp kernels, so the virial
    reference is built from the forces the particles really exert."""
    b = _random_batch(physics, M, box)
    rates = b.evaluate_rates()
    a = _batch_arrays(b)
    n = b.n_per_replica
    for r in range(2):
        args, kw = _reference_args(b, a, r)
        i, j, _, f = pair_forces(*args, **kw)
        acc = np.zeros((n, 2))
        np.add.at(acc, i, f)
        np.add.at(acc, j, -f)
        acc /= a["masses"][r][:, None]
        np.testing.assert_allclose(acc, rates["dvdt"][r], atol=1e-9 * np.abs(rates["dvdt"][r]).max())
        fp = field_pressure(a["masses"][r], a["density"][r], a["cohesive_density"][r],
                            a["stress_h"][r], a["stress_H"][r], 2)
        assert fp.shape == (n, 2, 2) and np.all(np.isfinite(fp))


@pytest.mark.parametrize("physics,M,box", PAIR_CASES)
@pytest.mark.parametrize("kinetic", [True, False])
def test_virial_pass_matches_the_numpy_reference(physics, M, box, kinetic):
    """The Warp virial pass equals the float64 NumPy virial particle by particle."""
    b = _random_batch(physics, M, box)
    b.evaluate_rates()
    a = _batch_arrays(b)
    w = particle_virials(b, kinetic=kinetic)
    assert w.shape == (2, b.n_per_replica, 2, 2)
    for r in range(2):
        args, kw = _reference_args(b, a, r)
        ref = particle_virial(*args, **kw, kinetic=kinetic)
        np.testing.assert_allclose(w[r], ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    np.testing.assert_array_equal(w, np.swapaxes(w, 2, 3))


def test_virial_pass_in_3d_float32_and_after_an_rk4_step():
    """3D, single precision and an RK4 step (whose last rate evaluation is at a stage state,
    not at the final positions: the pass must search neighbours at the current positions)."""
    physics = Physics(h=2.0, H=4.0, dim=3, alpha=0.5, beta=0.5)
    for precision, integrator, tol in (("float64", "rk4", 1e-11), ("float32", "verlet", 2e-5)):
        b = _random_batch(physics, 0.0, (9.0, 8.5, 10.0), precision=precision,
                          integrator=integrator, seed=3, number_density=0.3)
        b.step(2)
        assert b.running.all()
        a = _batch_arrays(b)
        w = particle_virials(b)
        for r in range(2):
            args, kw = _reference_args(b, a, r)
            ref = particle_virial(*args, **kw)
            np.testing.assert_allclose(w[r], ref, rtol=0, atol=tol * np.abs(ref).max())


def test_virial_pass_leaves_the_trajectory_alone():
    """Measuring the virial between steps changes no bit of the trajectory."""
    physics = PAIR_CASES[1][0]
    plain, measured = (_random_batch(physics, 2.0, (16.0, 14.0), integrator=i) for i in
                       ("rk4", "rk4"))
    for _ in range(3):
        plain.step(2)
        measured.step(2)
        particle_virials(measured)
    for key in ("positions", "velocities", "internal_energy"):
        np.testing.assert_array_equal(plain.state()[key], measured.state()[key])


def test_virial_pass_gives_nan_for_a_frozen_replica():
    b = _random_batch(PAIR_CASES[0][0], 0.0, (16.0, 14.0))
    b.evaluate_rates()
    status = b.status.numpy()
    status[1] = 1
    b.status.assign(status)
    w = particle_virials(b)
    assert np.all(np.isfinite(w[0])) and np.all(np.isnan(w[1]))


# ----------------------------------------------------------------------------- observers
def test_observers_for_scenes():
    p = SceneParameters()
    assert [type(o).__name__ for o in observers_for("slab", p)] == ["SlabObserver"]
    assert [type(o).__name__ for o in observers_for("quench", p)] == ["QuenchObserver"]
    (d,) = observers_for("droplet", p)
    (bub,) = observers_for("bubble", p)
    assert (d.inner, bub.inner) == ("dense", "dilute")
    p3 = SceneParameters(dim=3, box=(12.0, 12.0, 12.0))
    assert len(observers_for("slab", p3)) == 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert observers_for("droplet", p3) == []
    assert caught
    with pytest.raises(NotImplementedError, match="2D"):
        DropletObserver(p3)
    with pytest.raises(NotImplementedError, match="2D"):
        QuenchObserver(p3)


TINY = dict(steps=100, sample_every=20, equilibration_steps=0, histogram_bins=40)


def test_tiny_slab_run_through_run_scene():
    params = SceneParameters(n_particles=200, box=(28.0, 11.0), mean_density=0.6, **TINY)
    ds = run_scene("slab", params, n_replicas=2, device="cpu")
    for name in ("rho_liquid_profile", "rho_gas_profile", "interface_width", "surface_tension",
                 "surface_tension_field", "pressure_normal"):
        assert ds[name].dims == ("temperature", "M", "replica"), name
        assert np.all(np.isfinite(ds[name].values)), (name, ds[name].values)
    for name in ("density_profile", "pressure_normal_profile", "pressure_tangential_profile"):
        assert ds[name].dims == ("temperature", "M", "replica", "x_bin")
        assert np.all(np.isfinite(ds[name].values))
    assert ds.sizes["x_bin"] == 128 and 0 < ds.x_bin.min() < ds.x_bin.max() < 1
    assert ds.density_profile.attrs["units"] == "1"            # CF: reduced units are numbers
    assert ds.density_profile.attrs["reduced_units"] == "mass / length^d"
    # a dense slab in the middle of the profile, vapour at the edges
    prof = ds.density_profile.isel(temperature=0, M=0, replica=0).values
    assert prof[60:68].mean() > 1.2 and prof[:8].mean() < 0.4
    assert np.all(ds.rho_liquid_profile > 1.2) and np.all(ds.interface_width > 0.5)
    # the interface carries a positive tension; the mass in the profile is the replica's mass
    assert np.all(ds.surface_tension > 0) and np.all(ds.surface_tension_field > 0)
    box = np.array([28.0, 11.0])
    mass = ds.density_profile.isel(temperature=0, M=0).sum("x_bin").values * box[0] / 128 * box[1]
    np.testing.assert_allclose(mass, 200.0, rtol=1e-3)
    # the thermostat holds the mass-weighted mean temperature at the target, so the liquid's
    # bins (most of the mass; a bin can be empty in three samples: NaN) sit near it
    temp = ds.temperature_profile.isel(temperature=0, M=0).values
    assert ds.temperature_profile.attrs["reduced_units"] == "energy / k_b"
    liquid = temp[:, 56:72]
    assert np.isfinite(liquid).sum() >= 0.75 * liquid.size
    np.testing.assert_allclose(np.nanmean(liquid, axis=1), float(ds.temperature[0]), rtol=0.05)


def test_tiny_droplet_and_quench_runs():
    params = SceneParameters(n_particles=300, box=(20.0, 20.0), slab_fraction=0.25, **TINY)
    ds = run_scene("droplet", params, n_replicas=2, device="cpu")
    for name in ("radius", "pressure_inside", "pressure_outside", "pressure_jump",
                 "laplace_tension", "rho_inside", "rho_outside"):
        assert ds[name].dims == ("temperature", "M", "replica")
        assert np.all(np.isfinite(ds[name].values)), name
    # the disc was set up with a quarter of the area: R = sqrt(0.25 * 400 / pi) = 5.64
    assert np.all(np.abs(ds.radius.values - 5.64) < 1.0), ds.radius.values
    assert np.all(ds.rho_inside > ds.rho_outside + 0.5)
    q = SceneParameters(n_particles=200, box=(20.0, 10.0), **TINY)
    dq = run_scene("quench", q, n_replicas=2, device="cpu")
    assert dq.domain_size.dims == ("temperature", "M", "replica", "time")
    assert dq.domain_size.shape[-1] == dq.sizes["time"] == 6
    assert dq.domain_size_raw.dims == dq.domain_size.dims
    assert np.all(np.isfinite(dq.domain_size_raw.values)) and np.all(dq.domain_size_raw > 0)
    assert np.all((dq.domain_size > 0) | np.isnan(dq.domain_size))


def test_validation_quick_slab_case(tmp_path):
    """The validation driver end to end on its smallest case (the quick slab)."""
    import json

    from warpvdw.studies.validation import (
        cases,
        mean_se,
        run_validation,
        two_phase_particles,
    )

    assert mean_se([1.0, 3.0]) == {"mean": 2.0, "se": 1.0, "n": 2}
    assert math.isnan(mean_se([np.nan])["mean"])
    # 0.4 of a 40 x 12 box of liquid at 1.4573, the rest vapour at 1.1 x the floor 0.2546
    assert two_phase_particles((40.0, 12.0), 0.4, 1.0, 0.8) == round(1.4573 * 192) + round(0.28 * 288)
    assert set(cases(quick=True)) == {"slab", "slab_resolved", "widths", "droplet_R7", "droplet_R9"}
    result = run_validation(tmp_path, device="cpu", quick=True, only=["slab"])
    saved = json.loads((tmp_path / "validation.json").read_text())
    s = saved["cases"]["slab"]["summary"]
    assert s["rho_liquid_profile"]["n"] == 2 and np.isfinite(s["surface_tension"]["mean"])
    assert s["density_floor"] == pytest.approx(5 / (np.pi * 2.5 ** 2))
    assert "slab_liquid_within_3pct" in result["checks"]
    assert (tmp_path / "validation.md").read_text().startswith("# warpvdw validation (quick)")
    assert (tmp_path / "slab.nc").exists()
