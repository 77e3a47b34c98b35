"""Numerical stability: the hard cases with the automatic time step (warpvdw.timestep), what
the health check does with the ones out of reach, and NaN isolation between replicas.

Every case asserts: no NaN/inf, rho b < 1 everywhere, the energy doing what the thermostat
dictates (on: mean T -> target; off: total energy conserved), and one physical sanity check,
named in a comment. docs/stability.md has the numbers these settings come from.
Small systems on Warp's CPU device; the long runs are marked slow.
"""

import warnings

import numpy as np
import pytest

from conftest import lattice_configuration
from warpvdw import Batch, Effects, Physics
from warpvdw.eos import coexistence, spinodal
from warpvdw.engine.neighbours import find_pairs
from warpvdw.scenes.runner import run_scene
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.initial import initial_condition
from warpvdw.engine.timestep import (SAFETY, TimeStep, apply_time_step, check_time_step,
                                     stable_time_step, time_step_for_batch)

B = 0.5  # excluded volume b of the default fluid


# ---------------------------------------------------------------------------- helpers
def scene_batch(params: SceneParameters, seeds=(1,), thermostat=True):
    """A quench-scene batch (jittered lattice) at params.initial_temperature, targets
    params.temperature not yet set (the caller equilibrates first)."""
    ic = initial_condition("quench", params, [params.temperature] * len(seeds), list(seeds))
    effects = Effects.from_physics(params.physics(), [params.M], thermostat=thermostat,
                                   **params.effects)
    return Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
                 box=ic.box, target_temperature=ic.start_temperature,
                 gradient_coefficient=[params.M] * len(seeds), physics=params.physics(),
                 effects=effects, integrator=params.integrator, dt=0.01, device="cpu",
                 precision=params.precision)


def quench(params: SceneParameters, seeds=(1,), equilibration=100, steps=300, dt="auto",
           safety=SAFETY):
    """Equilibrate at params.initial_temperature, then hold at params.temperature. ``dt`` is
    'auto' (sized for the start and for the target's liquid) or a number."""
    batch = scene_batch(params, seeds)
    ts = time_step_for_batch(batch, safety=safety, targets=[params.temperature])
    batch.dt = ts.dt if dt == "auto" else float(dt)
    batch.step(equilibration)
    batch.set_target_temperature(params.temperature)
    batch.step(steps)
    return batch, ts


def assert_healthy(batch):
    """All replicas running, every array finite, rho b < 1 everywhere."""
    assert all(s["code"] == 0 for s in batch.replica_status()), batch.replica_status()
    rates = batch.evaluate_rates()
    state = batch.state()
    for key in ("positions", "velocities", "internal_energy"):
        assert np.all(np.isfinite(state[key])), key
    for key in ("rho", "temperature", "dvdt", "dudt"):
        assert np.all(np.isfinite(rates[key])), key
    assert rates["rho"].max() * B < 1.0
    return rates, state


def mean_temperature(rates, state):
    m = state["masses"]
    return (m * rates["temperature"]).sum(axis=1) / m.sum(axis=1)


def pair_distances(batch, radius=1.0):
    pairs = find_pairs(batch.grid, batch.x, batch.replica, batch.box, radius)
    x = batch.x.numpy().astype(float)
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    d -= batch.box * np.round(d / batch.box)
    return np.linalg.norm(d, axis=1)


def dense_batch(rho_mean, core=None, seed=1, T=0.5, n_side=14, jitter=0.1, speed=0.5):
    """A 'compressed' start: jittered square lattice at mean density rho_mean with random
    velocities, in a square box (n_side^2 particles per replica, 2 replicas)."""
    rng = np.random.default_rng(seed)
    L = n_side / np.sqrt(rho_mean)
    x = lattice_configuration(rng, 2, n_side, [L, L], jitter=jitter)
    v = rng.normal(0.0, speed, x.shape)
    physics = Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0)
    if core is not None:
        physics = physics.replace(core_strength=core[0], core_radius=core[1])
    return Batch(x, v, temperature=T, box=[L, L], target_temperature=T, gradient_coefficient=1.0,
                 physics=physics, dt=0.01, device="cpu")


# ---------------------------------------------------------------------------- the rule itself
def test_time_step_rule_scalings_and_warning():
    p = Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0)
    e = Effects.from_physics(p, [1.0])
    ts = stable_time_step(p, e, rho_max=1.0, T_max=1.0, M_max=1.0)
    assert isinstance(ts, TimeStep)
    assert set(ts.limits) == {"acoustic", "viscous", "conduction", "capillary"}
    assert ts.dt == min(ts.limits.values()) == ts.limits[ts.limiting]
    assert ts.dt == pytest.approx(SAFETY * min(ts.bounds.values()))
    # acoustic ~ h / c: 4x the temperature halves it; conduction ~ 1/lambda; capillary ~ 1/sqrt(M)
    hot = stable_time_step(p, e, rho_max=1.0, T_max=4.0, M_max=1.0)
    assert hot.bounds["acoustic"] == pytest.approx(ts.bounds["acoustic"] / 2)
    cond = stable_time_step(p.replace(conductivity=4.0), e, rho_max=1.0, T_max=1.0, M_max=1.0)
    assert cond.bounds["conduction"] == pytest.approx(ts.bounds["conduction"] / 2)
    cap = stable_time_step(p, e, rho_max=1.0, T_max=1.0, M_max=4.0)
    assert cap.bounds["capillary"] == pytest.approx(ts.bounds["capillary"] / 2)
    # c ~ 1 / (1 - rho b) diverges at close packing: rho b 0.5 -> 0.95 is 10x
    dense = stable_time_step(p, e, rho_max=1.9, T_max=1.0, M_max=1.0)
    assert dense.bounds["acoustic"] == pytest.approx(ts.bounds["acoustic"] / 10)
    assert dense.limiting == "acoustic"
    with pytest.raises(ValueError, match="close packing"):
        stable_time_step(p, e, rho_max=2.0, T_max=1.0)
    # terms that are off have no limit; RK4 allows a larger step
    bare = stable_time_step(p, Effects(), rho_max=1.0, T_max=1.0)
    assert set(bare.limits) == {"acoustic"}
    assert stable_time_step(p, Effects(), rho_max=1.0, T_max=1.0, integrator="rk4").dt > 2 * bare.dt
    # the check: quiet at the recommended step, a warning naming the limit beyond it
    assert check_time_step(ts.dt, ts) is None
    # rounding over the limit is not a warning (a run's neighbour search may sum the probe's
    # bound in another order), a real excess is
    assert check_time_step(ts.dt * (1 + 1e-6), ts) is None
    assert check_time_step(ts.dt * (1 + 1e-3), ts) is not None
    msg = check_time_step(2 * ts.dt, ts)
    assert msg is not None and ts.limiting in msg and "2.00x" in msg
    assert check_time_step(2 * ts.dt, p, e, rho_max=1.0, T_max=1.0, M_max=1.0) == msg


def test_measuring_the_step_does_not_change_the_trajectory():
    params = SceneParameters(n_particles=150, initial_temperature=1.2, mean_density=0.6, seed=3)
    a, b = scene_batch(params, (1, 2)), scene_batch(params, (1, 2))
    for batch in (a, b):
        batch.dt = 0.04
        batch.step(5)
    ts = time_step_for_batch(b)  # mid-run, with the Verlet cache valid
    assert b.integrator.rates_valid and ts.dt > 0
    a.step(5)
    b.step(5)
    for key in ("positions", "velocities", "internal_energy", "temperature"):
        np.testing.assert_array_equal(a.state()[key], b.state()[key], err_msg=key)


# ---------------------------------------------------------------------------- quenches
def test_quench_just_below_critical_point():
    """T = 1.15 (T_c = 1.185), conduction-limited step. Sanity: the coexistence gap there is
    narrow (rho_g 0.45, rho_l 0.90) and the growth slow (critical slowing down), so after 250
    steps the density spread is still well inside the gap and no dense liquid appeared."""
    params = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=1.15, seed=1)
    batch, ts = quench(params, equilibration=50, steps=250)
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([1.15], rel=2e-3)
    coex = coexistence(1.15)
    assert np.ptp(rates["rho"]) < 0.5 * (coex.rho_liquid - coex.rho_gas)
    assert rates["rho"].max() < coex.rho_liquid


def test_deep_quench():
    """T = 0.3 (0.25 T_c): the liquid forms near close packing (rho_l b = 0.92), the step is
    acoustic-limited. Sanity: spinodal decomposition has started: some particles beyond the
    upper spinodal density and some below the lower one."""
    params = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=0.3, seed=1)
    batch, ts = quench(params, equilibration=100, steps=300)
    assert ts.limiting == "acoustic"
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([0.3], rel=2e-3)
    lo, hi = spinodal(0.3)
    assert rates["rho"].max() > hi and rates["rho"].min() < 0.5  # vapour at the density floor
    assert np.sum(rates["rho"] > hi) >= 10


@pytest.mark.parametrize("equilibration", [0, 100])
def test_hot_start_quenched_at_once(equilibration):
    """Start at T = 5 (at once, or after 100 steps there, with the flow that builds up), then
    the thermostat takes it to T = 0.5 in one step. Sanity: the thermostat removed at least
    the thermal energy k_b (5 - 0.5) per unit mass (its work is recorded), and a liquid denser
    than the upper spinodal forms."""
    params = SceneParameters(n_particles=200, initial_temperature=5.0, temperature=0.5, seed=1)
    batch, ts = quench(params, equilibration=equilibration, steps=300)
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([0.5], rel=2e-3)
    e = batch.energies()
    assert e["thermostat_work"][0] < -params.n_particles * 4.5 * batch.physics.kb
    assert rates["rho"].max() > spinodal(0.5)[1]


@pytest.mark.parametrize("M, form", [(0.0, "tensor"), (21.0, "tensor"), (21.0, "energy")])
def test_capillary_extremes_conserve_energy(M, form):
    """M = 0 and M = 21 (the paper's tensor and the energy-derived force), thermostat off (total
    energy conserved, E_cap in it for the energy form), homogeneous start at T = 0.8 inside the
    spinodal. Sanity: without capillarity the density fluctuations grow (spinodal
    decomposition); M = 21 cuts off every mode shorter than 2 pi sqrt(M rho / |dp/drho|) ~ 25,
    the box, so the lattice noise is smoothed out instead."""
    params = SceneParameters(n_particles=200, initial_temperature=0.8, temperature=0.8, M=M, seed=1,
                             capillary_form=form)
    batch = scene_batch(params, (1, 2), thermostat=False)
    apply_time_step(batch, "auto")
    std0 = batch.evaluate_rates()["rho"].std(axis=1)
    e0 = batch.energies()["total"]
    batch.step(300)
    rates, state = assert_healthy(batch)
    e1 = batch.energies()["total"]
    np.testing.assert_allclose(e1, e0, rtol=2e-4)
    np.testing.assert_allclose(batch.energies()["thermostat_work"], 0.0)
    momentum = (state["masses"][..., None] * state["velocities"]).sum(axis=1)
    assert np.abs(momentum).max() < 1e-4
    std1 = rates["rho"].std(axis=1)
    if M == 0.0:
        assert np.all(std1 > 1.1 * std0)
    else:
        assert np.all(std1 < 0.6 * std0)


# ---------------------------------------------------------------------------- close packing
def test_compressed_fluid_needs_the_core():
    """Mean density 1.8 (rho b = 0.9) with thermal noise, T = 0.5. A fixed-h SPH fluid this
    dense survives 300 steps at the auto step but its particles pair up (the pairing
    instability of a kernel with ~40 neighbours); the anti-clumping core (c = 2, sigma = 0.6)
    prevents that. Sanity: minimum pair distance and number of pairs closer than 0.3."""
    plain = dense_batch(1.8)
    cored = dense_batch(1.8, core=(2.0, 0.6))
    for batch in (plain, cored):
        ts = apply_time_step(batch, "auto")
        assert ts.limiting == "acoustic"
        batch.step(300)
    r_plain, s_plain = assert_healthy(plain)
    r_cored, s_cored = assert_healthy(cored)
    for r, s in ((r_plain, s_plain), (r_cored, s_cored)):
        assert mean_temperature(r, s) == pytest.approx([0.5, 0.5], rel=2e-3)
    d_plain, d_cored = pair_distances(plain), pair_distances(cored)
    assert d_cored.min() > 2.5 * d_plain.min()
    assert np.sum(d_plain < 0.3) >= 20 * max(1, np.sum(d_cored < 0.3))
    assert d_cored.min() > 0.2


def test_too_dense_start_is_frozen_as_close_packing():
    """Mean density 2.05 (rho b > 1): no stable step exists, and the health check freezes both
    replicas at the first step with reason 'close packing' instead of producing NaN."""
    batch = dense_batch(2.05, n_side=15, jitter=0.02, speed=0.0)
    assert batch.evaluate_rates()["rho"].min() * B > 1.0
    with pytest.raises(ValueError, match="close packing"):
        time_step_for_batch(batch)
    batch.step(5)
    for s in batch.replica_status():
        assert s["step"] == 1 and "close packing" in s["reason"]
    state = batch.state()
    for key in ("positions", "velocities", "internal_energy"):
        assert np.all(np.isfinite(state[key])), key


def test_beyond_reach_is_caught_not_nan():
    """Mean density 1.9 (rho b = 0.95) with thermal noise is out of reach of the fixed-h fluid
    at any step (it fails at the same physical time with 0.3x the auto step): the expansion
    after the first compression cools it to a negative temperature, which the health check
    catches; no replica produces NaN."""
    batch = dense_batch(1.9, core=(2.0, 0.6))
    apply_time_step(batch, "auto")
    batch.step(200)
    status = batch.replica_status()
    assert all(s["code"] != 0 for s in status)
    assert all("negative temperature" in s["reason"] for s in status)


# ---------------------------------------------------------------------------- two-phase scenes
@pytest.mark.parametrize("scene,T", [("droplet", 0.5), ("bubble", 0.6)])
def test_droplet_and_bubble(scene, T):
    """A droplet in almost empty vapour (T = 0.5: rho_g = 0.005, raised to the density floor)
    and a bubble in liquid, auto step, thermostat on. Sanity: the inner phase survives (the
    liquid density near the binodal) and, for the droplet, the Laplace
    pressure jump is positive (inside above outside)."""
    held = {}

    def auto(batch):
        held["ts"] = apply_time_step(batch, "auto")
        held["batch"] = batch

    params = SceneParameters(n_particles=200, temperature=T, equilibration_steps=0, steps=300,
                             sample_every=50, histogram_bins=40, seed=1)
    ds = run_scene(scene, params, device="cpu", on_batch=auto)
    # two phases, but 200 particles hold no bulk plateau (docs/validation.md): no number
    assert ds.status.item() == "no_plateau", ds.status_reason.item()
    rates, state = assert_healthy(held["batch"])
    assert ds.mean_temperature.isel(time=-1).item() == pytest.approx(T, rel=5e-3)
    # the liquid holds most particles: the mode of the particle densities is the liquid's
    hist = ds.density_histogram.values.ravel()
    mode = ds.density_bin.values[np.argmax(hist)]
    assert abs(mode - coexistence(T).rho_liquid) < 0.15
    assert ds.rho_inside.item() * (1 if scene == "droplet" else 2) > ds.rho_outside.item()
    if scene == "droplet":
        assert ds.pressure_jump.item() > 0


# ---------------------------------------------------------------------------- the rule's edge
def test_a_step_just_over_its_limit_prints_how_far_over():
    """A step 3e-4 over the acoustic limit: the warning's numbers must differ where dt and the
    limit do (at 4 digits both read 0.08709 and the ratio 1.00x, a warning that contradicts
    itself), and a step 13 % over keeps the short form."""
    ts = TimeStep(dt=0.087093, limiting="acoustic", limits={"acoustic": 0.087093},
                  bounds={"acoustic": 0.174186})
    message = check_time_step(0.087093 * 1.0003, ts)
    assert "1.0003x the acoustic limit" in message
    assert "dt = 0.0871191 exceeds" in message and "recommended 0.087093," in message
    assert check_time_step(0.087093 * (1 + 1e-6), ts) is None     # float32 rounding: not over
    assert "1.13x the acoustic limit" in check_time_step(0.087093 * 1.13, ts)


def test_auto_step_is_stable_and_twice_it_is_caught():
    """The default quench (T 1.5 -> 0.8, h 2.5, H 5, eta 0.1, lambda 2, M 1): the auto step
    (conduction-limited) runs; twice it is flagged by check_time_step and, within 500 steps,
    blown up and frozen by the health check (negative temperature from the conduction
    overshoot). Sanity: at the auto step the thermostat holds T = 0.8."""
    params = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=0.8, seed=1)
    batch, ts = quench(params, seeds=(1, 2), equilibration=100, steps=400)
    assert ts.limiting == "conduction"
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([0.8, 0.8], rel=2e-3)

    assert check_time_step(ts.dt, ts) is None
    assert "conduction" in check_time_step(2 * ts.dt, ts)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        apply_time_step(scene_batch(params), 2 * ts.dt, targets=[0.8])
    assert any("exceeds the recommended step" in str(w.message) for w in caught)

    fast, _ = quench(params, seeds=(1, 2), equilibration=100, steps=400, dt=2 * ts.dt)
    status = fast.replica_status()
    assert all(s["code"] != 0 for s in status)
    assert all("negative temperature" in s["reason"] for s in status)
    assert all(s["step"] > 100 for s in status)  # after the quench, not during equilibration


# ---------------------------------------------------------------------------- NaN isolation
def test_nan_in_one_replica_freezes_only_that_replica():
    rng = np.random.default_rng(11)
    box = np.array([12.0, 11.0])
    x = lattice_configuration(rng, 4, 9, box, jitter=0.3)
    v = rng.normal(0.0, 0.1, x.shape)
    physics = Physics(h=2.5, H=5.0, eta=0.1, conductivity=1.0)

    def make():
        return Batch(x, v, temperature=[0.9, 1.0, 1.1, 1.2], box=box,
                     target_temperature=[0.8, 0.9, 1.0, 1.1], gradient_coefficient=1.0,
                     physics=physics, dt=0.03, device="cpu")

    clean, hit = make(), make()
    clean.step(10)
    hit.step(10)
    s = hit.state()
    pos = s["positions"]
    pos[2, 17, 0] = np.nan
    hit.set_state(positions=pos)
    # the same set_state (it drops the Verlet rate cache) without the NaN: the reference run
    clean.set_state(positions=clean.state()["positions"])
    clean.step(15)
    hit.step(15)
    status = hit.replica_status()
    assert status[2]["reason"].startswith("non-finite") and status[2]["step"] == 11
    assert [s["code"] for k, s in enumerate(status) if k != 2] == [0, 0, 0]
    a, b = clean.state(), hit.state()
    keep = [0, 1, 3]
    for key in ("positions", "velocities", "internal_energy", "density", "temperature"):
        assert np.array_equal(a[key][keep], b[key][keep]), key
    assert np.array_equal(clean.energies()["thermostat_work"][keep],
                          hit.energies()["thermostat_work"][keep])


# ---------------------------------------------------------------------------- long runs
@pytest.mark.slow
@pytest.mark.parametrize("case", ["quench", "hot"])
def test_auto_step_long_run(case):
    """2000 steps at the auto step, 400 particles, 2 replicas: the default quench and the hot
    start stay healthy and at the target."""
    T0, T = (1.5, 0.8) if case == "quench" else (5.0, 0.5)
    params = SceneParameters(n_particles=400, initial_temperature=T0, temperature=T, seed=1)
    batch, ts = quench(params, seeds=(1, 2), equilibration=100, steps=1900)
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([T, T], rel=2e-3)
    assert rates["rho"].max() > spinodal(T)[1]  # a liquid formed


def test_a_frozen_replica_is_retried_alone_at_half_the_step():
    """`retry_unstable`: the quench above at twice its auto step freezes (negative
    temperature); with one retry each frozen replica runs again alone at half that step (the
    auto step), survives, and the dataset records the step and the retry; without it the
    replica stays unstable with NaN numbers."""
    from warpvdw.scenes.runner import run_scene
    from warpvdw.scenes.time_step import time_step_for_scene

    base = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=0.8, seed=1,
                           equilibration_steps=100, steps=400, sample_every=25)
    auto = time_step_for_scene("quench", base, [0.8], [1.0]).dt
    fast = base.replace(dt=2 * auto)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        plain = run_scene("quench", fast, n_replicas=2, device="cpu")
        retried = run_scene("quench", fast.replace(retry_unstable=1), n_replicas=2, device="cpu")
    assert list(plain.status.values.ravel()) == ["unstable", "unstable"]
    assert np.isnan(plain.mean_temperature.values).all()
    assert "unstable" not in retried.status.values.ravel()
    assert retried.retries.values.ravel().tolist() == [1, 1]
    np.testing.assert_allclose(retried.replica_dt.values.ravel(), auto)
    assert float(retried.dt) == pytest.approx(2 * auto)
    assert all("retried alone at dt" in r for r in retried.status_reason.values.ravel())
    # the retried replica's series cover the same sample times
    assert retried.mean_temperature.isel(time=-1).values.ravel() == pytest.approx([0.8, 0.8], rel=5e-3)
