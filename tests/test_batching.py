"""A replica in a batch evolves exactly as it would alone; switched-off terms equal zero terms."""

import numpy as np
import pytest

from conftest import random_configuration
from warpvdw import Batch, Effects, Physics

BOX = np.array([14.0, 12.0])
PHYSICS = Physics(h=2.5, H=5.0, eta=0.2, conductivity=0.1, alpha=0.3, beta=0.3,
                  core_strength=0.2, core_radius=1.0)


def batch_of(x, v, u, T, M, mode="groups", precision="float32", physics=PHYSICS, effects=None):
    return Batch(x, v, u, box=BOX, target_temperature=T, gradient_coefficient=M, physics=physics,
                 effects=effects, dt=0.02, device="cpu", precision=precision, neighbour_mode=mode)


@pytest.mark.parametrize("mode", ["groups", "zplanes", "cells"])
def test_batch_equals_each_replica_alone(mode):
    rng = np.random.default_rng(5)
    R = 4
    x, v, u = random_configuration(rng, R, 90, BOX)
    T = np.array([0.7, 0.8, 0.9, 1.0])
    M = np.array([0.5, 1.0, 2.0, 3.0])
    batch = batch_of(x, v, u, T, M, mode)
    batch.step(25)
    together = batch.state()
    for r in range(R):
        alone = batch_of(x[r:r + 1], v[r:r + 1], u[r:r + 1], T[r], M[r], mode)
        alone.step(25)
        s = alone.state()
        for key in ("positions", "velocities", "internal_energy"):
            np.testing.assert_array_equal(together[key][r], s[key][0], err_msg=f"{key} replica {r}")
        np.testing.assert_array_equal(batch.energies()["thermostat_work"][r],
                                      alone.energies()["thermostat_work"][0])


def test_replicas_with_different_parameters_differ():
    """Guard for the test above: per-replica T and M do reach the kernels."""
    rng = np.random.default_rng(5)
    x, v, u = random_configuration(rng, 1, 90, BOX)
    x, v, u = (np.repeat(a, 2, axis=0) for a in (x, v, u))
    b = batch_of(x, v, u, [0.7, 0.7], [0.5, 3.0])
    r = b.evaluate_rates()
    assert not np.allclose(r["dvdt"][0], r["dvdt"][1])
    b = batch_of(x, v, u, [0.7, 1.1], [1.0, 1.0])
    b.step(3)
    s = b.state()
    assert not np.allclose(s["internal_energy"][0], s["internal_energy"][1])


@pytest.mark.parametrize("term,coefficient", [
    ("viscosity", dict(eta=0.0, eta_v=0.0)),
    ("artificial_viscosity", dict(alpha=0.0, beta=0.0)),
    ("conduction", dict(conductivity=0.0)),
    ("anti_clumping", dict(core_strength=0.0)),
    ("capillary", None),
])
def test_switched_off_equals_zero_coefficient(term, coefficient):
    rng = np.random.default_rng(7)
    x, v, u = random_configuration(rng, 2, 80, BOX)
    physics = PHYSICS if coefficient is None else PHYSICS.replace(**coefficient)
    M_on = [0.0, 0.0] if term == "capillary" else [1.0, 1.0]
    base = Effects.from_physics(PHYSICS, [1.0])
    on = batch_of(x, v, u, 1.0, M_on, physics=physics, precision="float64",
                  effects=Effects(**{**base.as_dict(), term: True}))
    off = batch_of(x, v, u, 1.0, M_on, physics=physics, precision="float64",
                   effects=Effects(**{**base.as_dict(), term: False}))
    a, b = on.evaluate_rates(), off.evaluate_rates()
    for key in ("rho", "rhobar", "dvdt", "dudt"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-12, err_msg=key)
    # and the term does something when its coefficient is not zero
    active = batch_of(x, v, u, 1.0, [1.0, 1.0], precision="float64",
                      effects=Effects(**{**base.as_dict(), term: True}))
    c = active.evaluate_rates()
    assert not (np.allclose(c["dvdt"], b["dvdt"], rtol=1e-6) and np.allclose(c["dudt"], b["dudt"], rtol=1e-6))


def _generated_cpp(kernel) -> str:
    """The C++ source Warp generates for ``kernel``'s module on the CPU."""
    from warp._src.context import ModuleBuilder

    module = kernel.module
    return ModuleBuilder(module, module.options).codegen("cpu")


def _pair_functions(cpp: str) -> set[str]:
    """The terms' pair functions (forward, not adjoint) defined in generated code."""
    import re

    return set(re.findall(r"^static \S+ (funcs__locals__pair\w*)\(", cpp, flags=re.M))


def test_off_terms_are_absent_from_generated_code():
    """A switched-off term leaves no trace in the generated kernel code (not multiplied by 0)."""
    import warp as wp
    from warpvdw.engine.passes import make_rate_kernels

    full = Effects(capillary=True, viscosity=True, artificial_viscosity=True, conduction=True,
                   anti_clumping=True)
    cpp = {name: _generated_cpp(make_rate_kernels(Effects(**{**full.as_dict(), name: False}), 2,
                                                  wp.float32, "groups").forces)
           for name in ("conduction", "anti_clumping", "artificial_viscosity")}
    cpp_full = _generated_cpp(make_rate_kernels(full, 2, wp.float32, "groups").forces)
    # Warp emits a function only where it is called: without the term its pair function is
    # gone, and its coefficient is only passed along (never read by arithmetic of its own).
    reads = {"conduction": "var_conductivity", "anti_clumping": "var_core_radius",
             "artificial_viscosity": "var_alpha"}
    for name, symbol in reads.items():
        assert len(_pair_functions(cpp[name])) == len(_pair_functions(cpp_full)) - 1, name
        assert cpp[name].count(symbol) < cpp_full.count(symbol), name
        assert len(cpp[name]) < len(cpp_full), name
    # with no tensor term the stresses are scalars, not d x d matrices
    assert make_rate_kernels(Effects(), 2, wp.float32, "groups").stress_t is wp.float32


@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_graph_captured_steps_equal_plain_launches(integrator):
    """A step recorded once as a graph and replayed gives the same trajectory bit for bit
    (Warp's CPU device supports capture too, so this runs in CI)."""
    rng = np.random.default_rng(8)
    x, v, u = random_configuration(rng, 3, 80, BOX)
    runs = []
    for capture in (False, True):
        b = Batch(x, v, u, box=BOX, target_temperature=0.8, gradient_coefficient=1.0,
                  physics=PHYSICS, dt=0.02, device="cpu", integrator=integrator,
                  graph_capture=capture)
        b.step(12)
        assert (b._graph is not None) == capture
        runs.append((b.state(), b.energies()["thermostat_work"], b._step_counter.numpy()[0]))
    for key in ("positions", "velocities", "internal_energy"):
        np.testing.assert_array_equal(runs[0][0][key], runs[1][0][key])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2] == 12
