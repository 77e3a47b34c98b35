"""The super-time-stepped conduction (Physics.conduction_scheme = "sts",
warpvdw.engine.conduction_split): the RKL2 update against the exact solution of the same
linear ODE, its conservation, the split step's order, energy and stability, the equilibrium,
the time-step rule, checkpoints and frozen replicas. Small systems on Warp's CPU device."""

import warnings

import numpy as np
import pytest
import test_integrators as ti
from conftest import random_configuration
from reference_numpy import lucy_F, pair_separations, reference_rates
from scipy.linalg import expm
from test_checkpoint import _assert_identical, _snapshot
from test_checkpoint import _batch as checkpoint_batch
from test_stability import assert_healthy, mean_temperature, quench, scene_batch

from warpvdw import Batch, Effects, Physics
from warpvdw.engine.checkpoint import load_checkpoint, save_checkpoint
from warpvdw.engine.terms.conduction import rkl2_coefficients, rkl2_stages
from warpvdw.engine.timestep import (
    apply_time_step,
    conduction_rate_bound,
    stable_time_step,
    time_step_for_batch,
)
from warpvdw.scenes.parameters import SceneParameters

BOX = np.array([12.0, 10.5])
LAMBDA = 1.5


def random_batch(seed=0, R=2, N=60, cohesion=True):
    """Random positions (wrapping around the periodic box), random u, float64, split scheme."""
    rng = np.random.default_rng(seed)
    x, v, u = random_configuration(rng, R, N, BOX, u_range=(0.5, 2.5))
    physics = Physics(h=2.5, H=5.0, conductivity=LAMBDA, conduction_scheme="sts")
    effects = Effects.from_physics(physics, [0.0], thermostat=False, cohesion=cohesion)
    b = Batch(x, v, u, box=BOX, physics=physics, effects=effects, dt=0.05, device="cpu",
              precision="float64")
    b.evaluate_rates()
    return b, x, u


def exact_conduction(x, u, tau, cohesion=True, a=2.0, kb=1.0, h=2.5):
    """NumPy float64: u(tau) of du_i/dt = -sum_j m_j/(rho_i rho_j) 2 lambda (T_i - T_j) F_ij at
    fixed x, T = (u + a rhobar)/k_b: with w = k_b T, dw/dt = -(2 lambda / k_b) (D - W) w,
    W_ij = m_j F_ij / (rho_i rho_j) (i != j), D = diag(sum_j W_ij), solved by expm."""
    m = np.ones(len(u))
    ref = reference_rates(x, np.zeros_like(x), u, m, BOX, conductivity=LAMBDA, cohesion=cohesion)
    rho, rhobar = ref["rho"], ref["rhobar"]
    _, r = pair_separations(x, BOX)
    W = m[None, :] * lucy_F(r, h, 2) / (rho[:, None] * rho[None, :])
    np.fill_diagonal(W, 0.0)
    L = -(2.0 * LAMBDA / kb) * (np.diag(W.sum(axis=1)) - W)
    shift = a * rhobar if cohesion else 0.0
    return expm(L * tau) @ (u + shift) - shift, np.abs(L).sum(axis=1).max()


def test_rkl2_coefficients_and_stage_rule():
    """Consistency of the RKL2 weights (each stage's Y-weights sum to 1; with L = const the
    method integrates exactly: sum of the effective weights on L is 1) and the stage rule:
    s^2 + s - 2 >= dt margin G, s >= 2."""
    for s in (2, 3, 7):
        c = rkl2_coefficients(s)
        # y' = 1 (L = 1): Y_j = Y_0 + c_j tau with c_j = mu c_{j-1} + nu c_{j-2} + mu~ + gamma~
        cs = [0.0, c[0][2]]
        for mu, nu, mut, gam in c[1:]:
            cs.append(mu * cs[-1] + nu * cs[-2] + mut + gam)
        assert cs[-1] == pytest.approx(1.0)
    assert rkl2_stages(0.05, 0.0) == 2
    for dt, G in ((0.05, 34.0), (0.075, 34.0), (1.0, 50.0)):
        s = rkl2_stages(dt, G)
        assert s * s + s - 2 >= dt * 2.0 * G > (s - 1) ** 2 + (s - 1) - 2 or s == 2


@pytest.mark.parametrize("cohesion", [True, False])
def test_rkl2_matches_exact_solution_second_order(cohesion):
    """One replica's u after n RKL2 steps (s = 3) over t = 0.6 against expm; error falls 4x per
    halving (second order); the total internal energy sum m u is conserved to round-off at
    every stage count; the other replica, frozen, is untouched bit for bit."""
    b, x, u = random_batch(cohesion=cohesion)
    exact, row = exact_conduction(x[0], u[0], 0.6, cohesion=cohesion)
    # the Warp Gershgorin bound is the reference's (2 x the largest off-diagonal row sum)
    assert conduction_rate_bound(b, [True, False]) == pytest.approx(row, rel=1e-9)
    u0 = b.u.numpy().copy()
    errors = []
    for n in (8, 16, 32):
        b.u.assign(u0)
        b.status.assign(np.array([0, 2], dtype=np.int32))   # replica 1 frozen
        for _ in range(n):
            b.integrator.advance(0.6 / n, 3)
        got = b.u.numpy().reshape(2, -1)
        errors.append(np.abs(got[0] - exact).max())
        assert np.array_equal(got[1], u0.reshape(2, -1)[1])
        assert got[0].sum() == pytest.approx(u0.reshape(2, -1)[0].sum(), rel=1e-13)
    assert np.abs(exact - u[0]).max() > 50 * errors[0]   # conduction did act
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(order - 2.0) < 0.3), (errors, order)


def test_rkl2_is_stable_far_beyond_the_explicit_edge():
    """tau = 10x forward Euler's edge 2 / G with the s of rkl2_stages: every step shrinks the
    temperature deviation from the mean (|R(z)| <= 1 on the spectrum; the operator is
    symmetric with unit masses), 20 steps land on the exact solution, energy is conserved;
    forward Euler at that tau grows > 4x in one step (the limit is real)."""
    b, x, u = random_batch(seed=3)
    G = conduction_rate_bound(b)
    tau = 10 * 2.0 / G
    s = rkl2_stages(2 * tau, G, margin=1.0)
    rhobar = b.rhobar.numpy().reshape(2, -1)

    def deviation(w):
        return np.linalg.norm(w - w.mean(axis=1, keepdims=True), axis=1)

    dev = deviation(u + 2.0 * rhobar)
    for _ in range(20):
        b.integrator.advance(tau, s)
        new = deviation(b.u.numpy().reshape(2, -1) + 2.0 * rhobar)
        assert np.all(new <= dev * (1 + 1e-12))
        dev = new
    got = b.u.numpy().reshape(2, -1)
    for r in range(2):
        exact, _ = exact_conduction(x[r], u[r], 20 * tau)
        assert np.abs(got[r] - exact).max() < 0.02 * np.abs(exact - u[r]).max()
        assert got[r].sum() == pytest.approx(u[r].sum(), rel=1e-13)
    rate = (exact_conduction(x[0], u[0], 1e-7)[0] - u[0]) / 1e-7
    euler = u[0] + tau * rate
    assert deviation((euler + 2.0 * rhobar[0])[None]) > 4 * deviation((u[0] + 2.0 * rhobar[0])[None])


@pytest.mark.parametrize("integrator,dts,order", [("verlet", (0.04, 0.02, 0.01), 2.0),
                                                  ("rk4", (0.08, 0.04, 0.02), 2.0)])
def test_split_step_is_second_order(integrator, dts, order):
    """The whole split step (all effects but AV and the core, lambda = 2) against RK4 of the
    unsplit equations at a tiny step: second order with both integrators (Verlet needs the
    conduction lead of its predicted evaluation; without it this test measured order 1.1)."""
    physics = ti.ALL_DISSIPATION.replace(alpha=0.0, beta=0.0, core_strength=0.0, core_radius=0.0,
                                         conductivity=2.0)

    def run(integ, dt, scheme):
        b = ti.make_batch(physics.replace(conduction_scheme=scheme), integ, dt, M=1.0)
        b.step(int(round(2.0 / dt)))
        s = b.state()
        return s["positions"][0], s["velocities"][0], s["internal_energy"][0]

    ref = run("rk4", 0.00625, "explicit")
    errors = [ti._error(run(integrator, dt, "sts"), ref) for dt in dts]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(observed - order) < 0.3), (errors, observed)


@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_split_step_conserves_energy_like_the_unsplit(integrator):
    """Thermostat off, every dissipative term on: the total energy drift of the split step is
    no worse than 2x the unsplit integrator's at the same dt (and below 1e-4 relative), and
    conduction did move heat (the temperature spread shrank)."""
    physics = ti.ALL_DISSIPATION.replace(conductivity=2.0)
    drift = {}
    for scheme in ("explicit", "sts"):
        b = ti.make_batch(physics.replace(conduction_scheme=scheme), integrator, 0.01, M=1.0)
        u = b.state()["internal_energy"]   # hot and cold particles, so conduction has work
        b.set_state(internal_energy=u + np.random.default_rng(1).uniform(-0.4, 0.4, u.shape))
        b.evaluate_rates()
        e0 = b.energies()["total"][0]
        spread0 = b.evaluate_rates()["temperature"].std()
        b.step(300)
        drift[scheme] = abs(b.energies()["total"][0] - e0) / abs(e0)
        assert b.evaluate_rates()["temperature"].std() < 0.5 * spread0
    assert drift["sts"] < max(2 * drift["explicit"], 1e-9)
    assert drift["sts"] < 1e-4, drift


def test_hard_case_runs_where_explicit_freezes():
    """The issue's case: conductivity 5 (SPAC's value), all effects of the default quench
    (eta 0.1, M 1, cohesion, thermostat), T 1.5 -> 0.8, Verlet at dt = 0.05 (the explicit rule
    gives 0.0205). Explicit: every replica frozen (negative temperature) within 100 steps;
    split: 1100 steps, nobody frozen, T held at the target, a liquid forming."""
    params = SceneParameters(n_particles=200, initial_temperature=1.5, temperature=0.8, seed=1,
                             conductivity=5.0)
    fast, ts = quench(params, seeds=(1, 2), equilibration=100, steps=0, dt=0.05)
    assert ts.limiting == "conduction" and ts.dt < 0.025
    assert all("negative temperature" in s["reason"] for s in fast.replica_status())
    sts = params.replace(conduction_scheme="sts")
    batch, ts = quench(sts, seeds=(1, 2), equilibration=100, steps=1000, dt=0.05)
    assert ts.limiting != "conduction" and ts.dt > 0.05 and ts.state["conduction_stages"] >= 2
    rates, state = assert_healthy(batch)
    assert mean_temperature(rates, state) == pytest.approx([0.8, 0.8], rel=2e-3)
    assert np.ptp(rates["rho"]) > 0.5   # phase separation under way


@pytest.mark.parametrize("cohesion", [True, False])
def test_conduction_relaxes_to_the_right_uniform_temperature(cohesion):
    """Why the split leaves the equilibrium alone: H is the unsplit integrator without the
    conduction pair, and C's only fixed point is the isothermal state. An isothermal start
    (u = k_b T - a rhobar over a non-uniform density) is unchanged by C to round-off; a random
    u relaxes, over many long RKL2 steps, to the uniform T that conserves sum m u,
    T_eq = (sum m u + a sum m rhobar) / (k_b sum m), computed here in NumPy. A wrong T
    (u / k_b with cohesion) or a lost energy would fail both."""
    b, x, u = random_batch(seed=5, cohesion=cohesion)
    rhobar = b.rhobar.numpy().astype(float)
    a = 2.0 if cohesion else 0.0
    iso = 1.3 - a * rhobar
    b.u.assign(iso)
    b.integrator.advance(5.0, 12)
    np.testing.assert_allclose(b.u.numpy(), iso, rtol=0, atol=1e-12)
    b.u.assign(u.reshape(-1))
    G = conduction_rate_bound(b)
    for _ in range(40):
        b.integrator.advance(4.0, rkl2_stages(8.0, G))
    T = b.temperature.numpy().reshape(2, -1)
    T_eq = (u + a * rhobar.reshape(2, -1)).mean(axis=1)
    np.testing.assert_allclose(T, T_eq[:, None] * np.ones_like(T), rtol=1e-6)
    assert np.ptp(u + a * rhobar.reshape(2, -1)) > 1.0   # it was far from uniform


@pytest.mark.slow
def test_slab_liquid_density_unchanged():
    """The equilibrium itself: a liquid slab at T = 0.65 (the quick sweep's slab with lambda = 5,
    4 replicas, about 67 time units each) gives the same bulk liquid density with the explicit
    scheme at its auto step (0.0256) and with the split one at its own (0.0438), within 3
    combined standard errors of the replica means, and both within 1 % of the exact binodal.
    Measured (docs/stability.md): 1.5865 +- 0.0006 and 1.5869 +- 0.0005 (exact 1.5927). 50 s."""
    from warpvdw.eos import coexistence
    from warpvdw.scenes.runner import run_scene

    base = SceneParameters(n_particles="auto", aspect_ratio=4.0, slab_fraction=0.4,
                           vapour_floor_factor=0.0, eta=0.5, conductivity=5.0, seed=0,
                           equilibration_steps=1000, steps=1600, sample_every=40, dt="auto",
                           temperature=0.65, pressure_tensor=False)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for scheme in ("explicit", "sts"):
            params = base.replace(conduction_scheme=scheme)
            if scheme == "sts":   # about the same physical time at the larger step
                params = params.replace(equilibration_steps=600, steps=960, sample_every=24)
            ds = run_scene("slab", params, n_replicas=4, device="cpu")
            rho = ds.rho_liquid.values.ravel()
            out[scheme] = (rho[np.isfinite(rho)], float(ds.dt))
    (r_e, dt_e), (r_s, dt_s) = out["explicit"], out["sts"]
    assert dt_s > 1.5 * dt_e and len(r_e) >= 3 and len(r_s) >= 3
    se = np.sqrt(r_e.var(ddof=1) / len(r_e) + r_s.var(ddof=1) / len(r_s))
    assert abs(r_e.mean() - r_s.mean()) < 3 * se
    exact = coexistence(0.65).rho_liquid
    assert r_e.mean() == pytest.approx(exact, rel=0.01) and r_s.mean() == pytest.approx(exact, rel=0.01)


def test_time_step_rule_knows_the_split():
    """With "sts" the conduction limit is gone (the acoustic one caps dt), the stage count is
    reported and follows dt and G; apply_time_step hands G to the batch; a bad scheme name
    is refused naming the allowed ones."""
    p = Physics(h=2.5, H=5.0, eta=0.1, conductivity=5.0)
    explicit = stable_time_step(p, rho_max=1.0, T_max=1.0, M_max=1.0)
    split = stable_time_step(p.replace(conduction_scheme="sts"), rho_max=1.0, T_max=1.0, M_max=1.0)
    assert explicit.limiting == "conduction" and "conduction" not in split.limits
    assert split.dt > 2 * explicit.dt
    G = split.state["conduction_rate"]
    assert split.state["conduction_stages"] == rkl2_stages(split.dt, G) >= 2
    with pytest.raises(ValueError, match="conduction_scheme"):
        Physics(conduction_scheme="implicit")
    params = SceneParameters(n_particles=150, conductivity=5.0, conduction_scheme="sts", seed=2)
    b = scene_batch(params)
    ts = apply_time_step(b, "auto")
    assert b.conduction_rate_bound == ts.state["conduction_rate"] > 0
    assert b.dt == ts.dt and ts.limiting != "conduction"
    assert time_step_for_batch(b).state["conduction_stages"] == b.conduction_stages(b.dt)


@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_split_checkpoint_continues_bit_for_bit(tmp_path, integrator):
    """Save mid-run with the split scheme, reload, continue: identical to the straight run
    (the rate bound that sets the stage count travels in the metadata)."""
    physics = Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0, conduction_scheme="sts")
    straight = checkpoint_batch(integrator, physics=physics)
    straight.step(16)
    first = checkpoint_batch(integrator, physics=physics)
    first.step(8)
    resumed = load_checkpoint(save_checkpoint(first, tmp_path / "c.npz"), device="cpu")
    assert resumed.conduction_rate_bound == first.conduction_rate_bound is not None
    resumed.step(8)
    _assert_identical(_snapshot(straight), _snapshot(resumed))


def test_split_frozen_replica_stays_frozen():
    """A replica frozen by the health check (NaN put in) keeps its state bit for bit through
    the conduction stages; the others run on."""
    physics = Physics(h=2.5, H=5.0, eta=0.1, conductivity=5.0, conduction_scheme="sts")
    b = checkpoint_batch("verlet", physics=physics)
    b.step(3)
    u = b.state()["internal_energy"]
    u[1, 4] = np.nan
    b.set_state(internal_energy=u)
    b.step(1)
    assert b.replica_status()[1]["reason"].startswith("non-finite")
    frozen = b.state()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b.step(5)
    after = b.state()
    for key in ("positions", "velocities", "internal_energy", "temperature"):
        assert np.array_equal(frozen[key][1], after[key][1], equal_nan=True), key
        assert not np.array_equal(frozen[key][0], after[key][0]), key
    assert b.replica_status()[0]["code"] == 0


def test_sweep_resolves_the_stage_count_once_for_its_grid():
    """A sweep with conduction_scheme: sts and conduction_stages: auto gets one integer stage
    count for its whole grid (with dt), so a replica's stages never depend on its batch; an
    explicit count is kept, and one below 2 or a bad scheme is refused."""
    from conftest import TINY_SWEEP

    from warpvdw.problems import ConfigError
    from warpvdw.sweep.config import parse_sweep
    from warpvdw.sweep.plan import resolve_time_step

    text = TINY_SWEEP.replace("  aspect_ratio: 1.0\n", "  aspect_ratio: 1.0\n  conductivity: 5.0\n"
                              "  conduction_scheme: sts\n")
    auto = resolve_time_step(parse_sweep(text.replace("steps: 20\n", "steps: 20\ndt: auto\n")))
    assert isinstance(auto.params.conduction_stages, int) and auto.params.conduction_stages >= 2
    assert auto.params.dt > 0.05 and "conduction" not in auto.dt_rule
    fixed = resolve_time_step(parse_sweep(text))   # dt 0.05 (the default), stages resolved
    assert isinstance(fixed.params.conduction_stages, int) and fixed.params.dt == 0.05
    given = parse_sweep(text.replace("  conduction_scheme: sts\n",
                                     "  conduction_scheme: sts\n  conduction_stages: 4\n"))
    assert resolve_time_step(given).params.conduction_stages == 4
    for bad, field in (("  conduction_stages: 1\n", "conduction_stages"),
                       ("  conduction_scheme: implicit\n", "conduction_scheme")):
        with pytest.raises(ConfigError, match=field):
            parse_sweep(text.replace("  conduction_scheme: sts\n", bad))


@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_split_step_under_graph_capture(integrator):
    """One step recorded as a graph and replayed (Warp records on the CPU too) gives the same
    trajectory as launching it, and the stage count keys the graph: a new bound that changes
    s records a new one."""
    rng = np.random.default_rng(4)
    x, v, _ = random_configuration(rng, 2, 60, BOX)
    physics = Physics(h=2.5, H=5.0, eta=0.1, conductivity=5.0, conduction_scheme="sts")

    def run(capture):
        b = Batch(x, v, temperature=1.2, box=BOX, gradient_coefficient=1.0, physics=physics,
                  integrator=integrator, dt=0.05, device="cpu", graph_capture=capture)
        b.step(6)
        graph = b._graph
        b.conduction_rate_bound = 10 * b.conduction_rate_bound   # more stages from here on
        b.step(4)
        return b.state(), graph, b._graph

    plain, _, _ = run(False)
    captured, first, second = run(True)
    assert first is not None and second is not first
    for key in ("positions", "velocities", "internal_energy", "temperature"):
        assert np.array_equal(plain[key], captured[key]), key
