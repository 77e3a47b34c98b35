"""The energy-derived capillary force (``capillary_form: energy``,
`warpvdw.engine.terms.capillary_energy`): minus the gradient of
E_cap = sum_i m_i M |g_i|^2 / (2 rhobar_i), with periodic wrap-around, in the reference (by
finite differences of E_cap itself), in the kernels (against the reference), in the virial
(against the strain derivative of E_cap), over a trajectory (E with E_cap is conserved) and in a
slab's tension."""

import numpy as np
import pytest
from reference_numpy import reference_rates

from conftest import lattice_configuration
from warpvdw import Batch, Effects, Physics
from warpvdw.engine.virial import particle_virials
from warpvdw.problems import ConfigError
from warpvdw.scenes.parameters import SceneParameters, needed_effects
from warpvdw.scenes.runner import run_scene

M = 1.5


def configuration(dim, seed=3):
    """A random fluid of ~0.5 density with particles on the faces, where the pairs that
    matter cross the periodic boundary."""
    rng = np.random.default_rng(seed)
    box = np.array([13.0, 12.0]) if dim == 2 else np.array([6.5, 6.0, 6.2])
    n = int(0.5 * np.prod(box))
    x = rng.random((n, dim)) * box
    x[:3, 0] = [0.0, box[0] - 1e-6, 0.02]
    v = rng.normal(0.0, 0.3, (n, dim))
    u = rng.uniform(0.5, 1.0, n)
    m = rng.uniform(0.8, 1.2, n)
    return x, v, u, m, box


def lengths(dim):
    return (2.5, 5.0) if dim == 2 else (1.5, 3.0)


def capillary_part(dim, x, v, u, m, box):
    """(dv/dt of the energy form at M) - (dv/dt at M = 0), and the reference's E_cap, phi."""
    h, H = lengths(dim)
    on = reference_rates(x, v, u, m, box, h=h, H=H, M=M, capillary_form="energy")
    off = reference_rates(x, v, u, m, box, h=h, H=H, M=0.0)
    return on["dvdt"] - off["dvdt"], on


def reference_energy(dim, x, m, box):
    h, H = lengths(dim)
    z = np.zeros_like(x)
    return reference_rates(x, z, np.ones(len(x)), m, box, h=h, H=H, M=M,
                           capillary_form="energy")["capillary_energy"]


@pytest.mark.parametrize("dim", [2, 3])
def test_reference_force_is_minus_the_gradient_of_the_capillary_energy(dim):
    """The chain rule of the reference (through rhobar and the kernel's Hessian) against central
    differences of E_cap, which needs only rhobar and grad rhobar."""
    x, v, u, m, box = configuration(dim)
    acc, _ = capillary_part(dim, x, v, u, m, box)
    eps = 1e-5
    rng = np.random.default_rng(0)
    for k in rng.choice(len(x), 8, replace=False).tolist() + [0, 1]:
        for a in range(dim):
            xp, xm = x.copy(), x.copy()
            xp[k, a] += eps
            xm[k, a] -= eps
            fd = -(reference_energy(dim, xp, m, box) - reference_energy(dim, xm, m, box)) \
                / (2 * eps) / m[k]
            assert acc[k, a] == pytest.approx(fd, abs=1e-7 * np.abs(acc).max())
    assert np.abs(acc).max() > 1e-3             # the force is not trivially small


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("mode", ["groups", "cells"])
def test_kernels_match_the_reference_and_conserve_momentum(dim, mode):
    """The capillary part alone (it is a percent of the whole dv/dt), E_cap and phi, float64."""
    x, v, u, m, box = configuration(dim)
    h, H = lengths(dim)
    physics = Physics(dim=dim, h=h, H=H, capillary_form="energy")
    rates = {}
    for M_r in (M, 0.0):
        b = Batch(x[None], v[None], u[None], masses=m[None], box=box, gradient_coefficient=M_r,
                  physics=physics, device="cpu", precision="float64", neighbour_mode=mode)
        assert b.effects.capillary_energy == (M_r > 0) and not b.effects.capillary
        rates[M_r] = b.evaluate_rates()
    got = rates[M]["dvdt"][0] - rates[0.0]["dvdt"][0]
    want, ref = capillary_part(dim, x, v, u, m, box)
    assert np.abs(got - want).max() < 1e-9 * np.abs(want).max()
    assert rates[M]["capillary_energy"][0] == pytest.approx(ref["capillary_energy"], rel=1e-10)
    phi = rates[M]["capillary_potential"][0]
    assert np.abs(phi - ref["capillary_potential"]).max() < 1e-10 * np.abs(phi).max()
    np.testing.assert_array_equal(rates[M]["dudt"], rates[0.0]["dudt"])   # no work on u
    assert np.abs((m[:, None] * got).sum(axis=0)).max() < 1e-12 * (m[:, None] * np.abs(got)).sum()


def test_virial_is_minus_the_strain_derivative_of_the_capillary_energy():
    """The pair virial's capillary part, sum_{i<j} r_ij (x) f_ij, equals -dE_cap/d epsilon_aa
    under the affine strain x_a -> (1 + epsilon) x_a of positions and box (a = x, y)."""
    x, v, u, m, box = configuration(2)
    physics = Physics(h=2.5, H=5.0, capillary_form="energy")
    virial = {}
    for M_r in (M, 0.0):
        b = Batch(x[None], v[None], u[None], masses=m[None], box=box, gradient_coefficient=M_r,
                  physics=physics, device="cpu", precision="float64")
        b.evaluate_rates()
        virial[M_r] = particle_virials(b, kinetic=False)[0].sum(axis=0)
    got = virial[M] - virial[0.0]
    eps = 1e-6
    for a in range(2):
        s = np.ones(2)
        s[a] = 1 + eps
        up = reference_energy(2, x * s, m, box * s)
        s[a] = 1 - eps
        down = reference_energy(2, x * s, m, box * s)
        assert got[a, a] == pytest.approx(-(up - down) / (2 * eps), rel=1e-6)
    assert abs(got[0, 0]) > 1e-3


def test_total_energy_with_the_capillary_energy_is_conserved():
    """Verlet, thermostat and dissipation off: E = kinetic + internal + E_cap drifts as dt^2
    (the integrator's error; a non-conservative force would leave a drift that does not
    shrink) and far less than E_cap itself swings (so leaving it out of E would fail)."""
    rng = np.random.default_rng(0)
    box = np.array([16.0, 16.0])
    x = lattice_configuration(rng, 1, 10, box, jitter=0.3)
    v = rng.normal(0.0, 0.2, x.shape)
    v -= v.mean(axis=1, keepdims=True)
    physics = Physics(h=2.5, H=5.0, capillary_form="energy")
    drift, swing = {}, {}
    for dt in (0.01, 0.005):
        b = Batch(x, v, temperature=1.5, box=box, gradient_coefficient=4.0, physics=physics,
                  effects=Effects.from_physics(physics, [4.0], thermostat=False), dt=dt,
                  device="cpu", precision="float64")
        e0 = b.energies()
        caps = [e0["capillary"][0]]
        for _ in range(4):
            b.step(round(0.5 / dt))
            caps.append(b.energies()["capillary"][0])
        drift[dt] = abs(b.energies()["total"][0] - e0["total"][0])
        swing[dt] = max(caps) - min(caps)
    assert swing[0.005] > 1e-2
    assert drift[0.005] < drift[0.01] / 3
    assert drift[0.005] < 1e-2 * swing[0.005]


def test_capillary_form_selects_the_term_and_bad_values_are_refused():
    params = SceneParameters(M=1.0, n_particles=400, capillary_form="energy")
    effects = needed_effects("slab", params, [1.0])
    assert effects.capillary_energy and not effects.capillary
    assert needed_effects("slab", params.replace(capillary_form="tensor"), [1.0]).capillary
    assert not needed_effects("slab", params, [0.0]).capillary_energy
    with pytest.raises(ConfigError, match=r"capillary_form: got 'bogus'; allowed: one of"):
        SceneParameters(capillary_form="bogus")
    with pytest.raises(ConfigError, match=r"effects.capillary_energy: got True; allowed: "
                                          r"capillary_energy off while capillary is on"):
        SceneParameters(M=1.0, n_particles=400, effects={"capillary_energy": True})
    with pytest.raises(ValueError, match="capillary_energy excludes capillary"):
        Effects(capillary=True, capillary_energy=True)


def test_slab_with_the_energy_form_has_a_virial_tension_and_no_field_tension():
    """A tiny slab through run_scene: the pair virial (which carries the capillary energy's
    force) gives a positive tension, the stress-field estimate is NaN (the energy form has no
    capillary stress field) instead of the cohesion-only number the field would give."""
    params = SceneParameters(n_particles=200, box=(28.0, 11.0), mean_density=0.6, M=1.0,
                             capillary_form="energy", steps=60, sample_every=20,
                             equilibration_steps=0, histogram_bins=40)
    ds = run_scene("slab", params, n_replicas=1, device="cpu")
    assert "capillary_energy" in ds.attrs["effects"]
    assert np.all(ds.surface_tension > 0)
    assert np.all(np.isnan(ds.surface_tension_field))
