"""Conservation laws and the order of convergence of the two integrators."""

import numpy as np
import pytest

from conftest import lattice_configuration
from warpvdw import Batch, Effects, Physics

BOX = np.array([16.0, 16.0])
ALL_DISSIPATION = Physics(h=2.5, H=5.0, eta=0.3, eta_v=0.1, conductivity=0.2, alpha=0.5, beta=0.5,
                          core_strength=0.3, core_radius=1.0)
# Two code paths (warpvdw.engine.passes): with capillary (M > 0) or viscosity the long-range stress is
# a tensor and the force pass sums the cohesive force; without them it is isotropic and the
# density pass sums it. The conservation tests run both.
STRESS_PATHS = {"tensor": (ALL_DISSIPATION, 1.0),
                "isotropic": (ALL_DISSIPATION.replace(eta=0.0, eta_v=0.0), 0.0)}


def initial_state(seed=0, n_side=10, speed=0.2):
    rng = np.random.default_rng(seed)
    x = lattice_configuration(rng, 1, n_side, BOX, jitter=0.3)
    v = rng.normal(0.0, speed, x.shape)
    v -= v.mean(axis=1, keepdims=True)
    return x, v


def make_batch(physics, integrator, dt, precision="float64", M=0.0, thermostat=False, seed=0):
    x, v = initial_state(seed)
    effects = Effects.from_physics(physics, [M], thermostat=thermostat)
    return Batch(x, v, temperature=1.5, box=BOX, target_temperature=1.2, gradient_coefficient=M,
                 physics=physics, effects=effects, dt=dt, device="cpu", precision=precision,
                 integrator=integrator)


@pytest.mark.parametrize("path", list(STRESS_PATHS))
@pytest.mark.parametrize("precision,tolerance", [("float64", 1e-12), ("float32", 2e-6)])
def test_momentum_conserved_to_round_off(precision, tolerance, path):
    """Every pair term is antisymmetric: sum m dv/dt = 0 with all effects on, and the total
    momentum stays at its initial value (zero) over many steps."""
    physics, M = STRESS_PATHS[path]
    b = make_batch(physics, "verlet", 0.02, precision, M=M, thermostat=True)
    assert b.effects.cohesion_in_density_pass == (path == "isotropic")
    rates = b.evaluate_rates()
    scale = np.abs(rates["dvdt"]).sum()
    assert scale > 1.0  # the forces are not trivially zero
    assert np.abs(rates["dvdt"].sum(axis=1)).max() < tolerance * scale
    b.step(200)
    v = b.state()["velocities"]
    assert np.abs(v.sum(axis=1)).max() < 50 * tolerance * np.abs(v).sum()


@pytest.mark.parametrize("M", [1.0, 0.0])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_energy_drift_verlet_thermostat_and_dissipation_off(precision, M):
    physics = Physics(h=2.5, H=5.0)
    b = make_batch(physics, "verlet", 0.01, precision, M=M)
    assert b.effects.capillary == (M > 0) and not b.effects.thermostat
    e0 = b.energies()["total"][0]
    b.step(1000)
    e1 = b.energies()["total"][0]
    assert abs(e1 - e0) / abs(e0) < 1e-4
    assert b.energies()["thermostat_work"][0] == 0.0


@pytest.mark.parametrize("path", list(STRESS_PATHS))
def test_dissipation_conserves_total_energy(path):
    """Viscosity (tensor path only), artificial viscosity and conduction move energy between
    kinetic and internal; with the thermostat off the total (with the core potential) is still
    conserved."""
    physics, M = STRESS_PATHS[path]
    b = make_batch(physics, "rk4", 0.02, M=M)
    e0 = b.energies()
    b.step(200)
    e1 = b.energies()
    assert e1["kinetic"][0] < 0.8 * e0["kinetic"][0]  # dissipation did act
    assert abs(e1["total"][0] - e0["total"][0]) / abs(e0["total"][0]) < 2e-6


def test_thermostat_work_accounts_for_energy_change():
    b = make_batch(ALL_DISSIPATION, "verlet", 0.02, M=1.0, thermostat=True)
    e0 = b.energies()
    b.step(100)
    e1 = b.energies()
    assert e1["thermostat_work"][0] < -1.0  # cooled from 1.5 towards 1.2
    change = e1["total"][0] - e0["total"][0]
    # what is left is the integrator's own energy error at this dt (2e-4 here)
    np.testing.assert_allclose(change, e1["thermostat_work"][0], rtol=1e-3)
    T = b.state()["temperature"][0]
    m = b.state()["masses"][0]
    assert abs(np.sum(m * T) / np.sum(m) - 1.2) < 0.01


def _trajectory(integrator, dt, t_end=2.0):
    b = make_batch(ALL_DISSIPATION.replace(alpha=0.0, beta=0.0, core_strength=0.0, core_radius=0.0),
                   integrator, dt, M=1.0)
    b.step(int(round(t_end / dt)))
    s = b.state()
    return s["positions"][0], s["velocities"][0], s["internal_energy"][0]


def _error(a, ref):
    dx = a[0] - ref[0]
    dx -= BOX * np.round(dx / BOX)
    return max(np.abs(dx).max(), np.abs(a[1] - ref[1]).max(), np.abs(a[2] - ref[2]).max())


@pytest.mark.parametrize("integrator,dts,order", [("verlet", (0.1, 0.05, 0.025), 2.0),
                                                  ("rk4", (0.2, 0.1, 0.05), 4.0)])
def test_order_of_convergence(integrator, dts, order):
    ref = _trajectory("rk4", 0.0125)
    errors = [_error(_trajectory(integrator, dt), ref) for dt in dts]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(observed - order) < 0.5), observed
