"""warpvdw.scenes.coexistence: the field-based bulk densities and the verdicts, on configurations
and time series with known answers, and on small real runs."""

import math

import numpy as np
import pytest

from warpvdw.scenes.coexistence import (BULK_DEPTH, DRIFT_TOLERANCE, PLATEAU_DEPTH,
                                        VAPOUR_RESOLUTION, count_domains,
                                        fit_interface, interface_model,
                                        interface_model_jacobian, judge, judge_phase,
                                        judge_samples, otsu_threshold, phase_threshold,
                                        sample_phases, signed_distance)
from warpvdw.eos import VanDerWaals, coexistence
from warpvdw.timeseries import stationarity
from warpvdw.scenes.measurements import grid_density
from warpvdw.engine.kernels import lucy_second_moment
from warpvdw.engine.physics import Physics
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.geometry import (bulk_geometry_problems, bulk_thickness,
                                     expected_interface_width, resolve_geometry)


# ----------------------------------------------------------------------------- interface fit
def test_the_interface_fit_jacobian_is_the_model_derivative():
    s = np.linspace(-10.0, 10.0, 201)
    p = np.array([0.9, 0.1, 0.7, 1.8])
    eps = 1e-6
    central = np.column_stack([(interface_model(s, *(p + eps * e)) - interface_model(s, *(p - eps * e)))
                               / (2 * eps) for e in np.eye(4)])
    assert np.allclose(interface_model_jacobian(s, *p), central, rtol=0, atol=1e-8)


def test_the_interface_fit_recovers_a_noisy_profile():
    rng = np.random.default_rng(4)
    s = rng.uniform(-15.0, 15.0, 4000)
    true = (0.95, 0.12, 0.8, 2.2)
    fit = fit_interface(s, interface_model(s, *true) + rng.normal(0.0, 0.02, s.size), 0.5)
    assert np.allclose(fit, true, rtol=0.03, atol=0.03)


# ----------------------------------------------------------------------------- geometry helpers
def test_phase_threshold_splits_midway_between_the_modes():
    """A narrow vapour filling 3/4 of the values and a wider liquid: the isodata threshold
    lies midway between the two means; Otsu's alone sits in the vapour's tail."""
    rng = np.random.default_rng(0)
    v = np.concatenate([rng.normal(0.1, 0.02, 3000), rng.normal(1.4, 0.05, 1000)])
    assert phase_threshold(v) == pytest.approx(0.75, abs=0.01)
    assert otsu_threshold(v) < 0.2


def test_signed_distance_of_a_periodic_stripe():
    """A dense stripe 10 <= x < 20 in a periodic 40-long box: the distance to the nearest
    boundary, positive inside, negative outside, across the wrap at x = 0 too."""
    cell = np.array([0.5, 0.5])
    x = (np.arange(80) + 0.5) * 0.5
    dense = np.broadcast_to(((x >= 10) & (x < 20))[:, None], (80, 8))
    s = signed_distance(dense, cell)[:, 0]
    exact = np.where((x >= 10) & (x < 20), np.minimum(x - 10, 20 - x),
                     -np.minimum(np.abs(x - 10), np.minimum(np.abs(x - 20), np.abs(x - 50))))
    np.testing.assert_allclose(s, exact, atol=1e-12)
    assert s[np.argmin(np.abs(x - 39.75))] == pytest.approx(-10.25)  # to x = 10 across the wrap


def test_count_domains_joins_across_the_periodic_boundary():
    g = np.zeros((40, 40), bool)
    g[5:10, 5:10] = True
    g[20:25, 20:25] = True
    assert count_domains(g) == 2
    h = np.zeros((40, 40), bool)
    h[:3, 10:15] = True
    h[-3:, 10:15] = True     # the same disc, cut by the boundary
    assert count_domains(h) == 1


# ----------------------------------------------------------------------------- the estimator
def _slab_particles(rng, rho_l, rho_v, box, fraction, mass):
    """Uniform random (Poisson) particles: density rho_l in the middle ``fraction`` of x,
    rho_v elsewhere. The true densities are known exactly."""
    Lx, area = box[0], float(np.prod(box))
    n_l = rng.poisson(rho_l * fraction * area / mass)
    n_v = rng.poisson(rho_v * (1 - fraction) * area / mass)
    xl = np.c_[rng.uniform(0.5 * Lx * (1 - fraction), 0.5 * Lx * (1 + fraction), n_l),
               rng.uniform(0, box[1], n_l)]
    xv = np.c_[np.mod(rng.uniform(0.5 * Lx * (1 + fraction), 0.5 * Lx * (3 - fraction), n_v), Lx),
               rng.uniform(0, box[1], n_v)]
    x = np.concatenate([xl, xv])
    return x, np.full(len(x), mass)


@pytest.mark.parametrize("rho_v,mass", [(0.07, 1.0), (0.01, 1.0), (0.07, 0.25), (0.3, 0.25)])
def test_bulk_densities_are_unbiased_even_below_the_density_floor(rho_v, mass):
    """Known answer: random particles at rho_l = 1.45 and rho_v. The bulk means of the field
    recover both within 3 standard errors over 20 configurations, including a vapour 25x
    below the floor m W(0, h) = 0.25 that the particle densities cannot go under; the
    particle densities of the vapour sit at or above the floor."""
    rng = np.random.default_rng(7)
    h, box = 2.5, np.array([100.0, 25.0])
    floor = Physics(h=h).density_floor(mass)
    rows, particle_vapour = [], []
    for _ in range(20):
        x, m = _slab_particles(rng, 1.45, rho_v, box, 0.4, mass)
        field, cell = grid_density(x, m, box, h)
        p = sample_phases(field, cell, h)
        assert p.separated and p.n_domains == 1
        rows.append([p.rho_liquid, p.rho_vapour])
        # the summation density of a vapour particle carries its own weight
        from scipy.spatial import cKDTree
        far = np.abs(x[:, 0] - 50.0) > 30.0
        tree = cKDTree(np.mod(x, box), boxsize=box)
        d, _ = tree.query(np.mod(x[far], box), k=min(50, len(x)), distance_upper_bound=h)
        from warpvdw.scenes.measurements import lucy_w
        particle_vapour.append(np.mean(np.sum(mass * lucy_w(np.where(np.isfinite(d), d, h), h), 1)))
    rows = np.array(rows)
    mean, se = rows.mean(0), rows.std(0, ddof=1) / math.sqrt(len(rows))
    assert abs(mean[0] - 1.45) < 3 * se[0] + 1e-3
    assert abs(mean[1] - rho_v) < 3 * se[1] + 1e-4
    assert np.mean(particle_vapour) >= floor


def test_uniform_gas_is_one_phase_and_its_field_mean_is_its_density():
    """Known answer: a uniform random gas of density 0.05 (m = 1, below the floor 0.25). The
    field's mean is the gas's mass over the area exactly (the estimator has no self-weight
    term); no two phases are found in it."""
    rng = np.random.default_rng(3)
    box = np.array([60.0, 30.0])
    for _ in range(5):
        n = rng.poisson(0.05 * box.prod())
        field, cell = grid_density(rng.random((n, 2)) * box, np.ones(n), box, 2.5)
        assert field.mean() == pytest.approx(n / box.prod(), rel=1e-9)
        assert not sample_phases(field, cell, 2.5).separated


def test_a_slab_too_thin_for_a_plateau_has_no_bulk_density():
    rng = np.random.default_rng(4)
    box = np.array([30.0, 25.0])                  # liquid layer 12 wide: no plateau at w ~ 1
    x, m = _slab_particles(rng, 1.45, 0.3, box, 0.2, 0.25)
    field, cell = grid_density(x, m, box, 2.5)
    p = sample_phases(field, cell, 2.5)
    assert p.separated and math.isnan(p.rho_liquid) and p.liquid_depth < PLATEAU_DEPTH * 2.5


# ----------------------------------------------------------------------------- verdicts
def _series(values, n=21):
    return np.full(n, values, float) if np.isscalar(values) else np.asarray(values, float)


def test_verdicts_on_synthetic_time_series():
    rng = np.random.default_rng(5)
    sep = np.ones(21, bool)
    flat = 1.45 + 0.002 * rng.standard_normal(21)
    v = judge_phase(flat, sep, "liquid")
    assert v.status == "ok" and v.value == pytest.approx(flat.mean()) and 0 < v.error < 0.002
    drifting = np.linspace(1.40, 1.46, 21) + 0.002 * rng.standard_normal(21)
    assert judge_phase(drifting, sep, "liquid").status == "not_equilibrated"
    assert judge_phase(drifting, sep, "liquid", quench=True).status == "coarsening"
    assert judge_phase(_series(np.nan), sep, "liquid").status == "no_plateau"
    # a quench with no plateau while its dense phase is in several domains: coarsening
    assert judge_phase(_series(np.nan), sep, "liquid", quench=True,
                       domains=_series(3)).status == "coarsening"
    assert judge_phase(flat, np.zeros(21, bool), "liquid").status == "not_separated"
    # the vapour below VAPOUR_RESOLUTION x the floor is floor_limited, drifting or not
    floor = 0.25
    low = _series(0.9 * VAPOUR_RESOLUTION * floor) + 1e-4 * rng.standard_normal(21)
    v = judge_phase(low, sep, "vapour", floor=floor)
    assert v.status == "floor_limited" and math.isnan(v.value) and "floor" in v.reason
    ok = _series(1.1 * VAPOUR_RESOLUTION * floor) + 1e-4 * rng.standard_normal(21)
    assert judge_phase(ok, sep, "vapour", floor=floor).status == "ok"


def test_a_significant_drift_below_the_tolerance_is_a_result_with_the_drift_in_its_error():
    """A long window's drift test sees drifts far below the accuracy asked of a phase; below
    DRIFT_TOLERANCE of the density the value stands, its error covering the drift."""
    rng = np.random.default_rng(8)
    sep = np.ones(41, bool)
    noise = 1e-6 * rng.standard_normal(41)
    rise = np.linspace(0.0, 1.0, 41)
    tiny = 1.3 * (1.0 + 0.5 * DRIFT_TOLERANCE["liquid"] * rise) + noise   # ~0.025 %: significant
    st = stationarity(tiny)
    assert not st.stationary and abs(st.drift) < DRIFT_TOLERANCE["liquid"] * 1.3
    v = judge_phase(tiny, sep, "liquid")
    assert v.status == "ok" and v.value == pytest.approx(tiny.mean())
    assert v.error >= abs(st.drift) > 10 * st.error
    # three times the liquid's tolerance: refused for the liquid, with both numbers said ...
    big = 1.3 * (1.0 + 6.0 * DRIFT_TOLERANCE["liquid"] * rise) + noise
    v = judge_phase(big, sep, "liquid")
    assert v.status == "not_equilibrated" and math.isnan(v.value)
    assert "allowed 0.1 %" in v.reason and "standard errors" in v.reason
    # ... but within the vapour's, which is asked for 5 %, not 1 %
    assert judge_phase(0.1 * big, sep, "vapour").status == "ok"
    assert judge_phase(0.1 * (1.0 + 12.0 * DRIFT_TOLERANCE["vapour"] * rise) + noise, sep,
                       "vapour").status == "not_equilibrated"


def test_judge_keeps_the_liquid_of_a_slab_whose_vapour_is_not_resolved():
    """The cold slab of the issue: a clear liquid plateau, the vapour condensed to nothing.
    The liquid is a result; the vapour is NaN with its flag."""
    rng = np.random.default_rng(6)
    S, R = 21, 2
    liquid = 1.626 + 0.001 * rng.standard_normal((S, R))
    vapour = 0.002 + 0.0005 * rng.standard_normal((S, R))
    v = judge(liquid, vapour, np.ones((S, R), bool), floor=0.2546)
    assert list(v["status"]) == ["ok", "ok"] and list(v["vapour_status"]) == ["floor_limited"] * 2
    assert np.all(np.isfinite(v["rho_liquid"])) and np.all(np.isnan(v["rho_gas"]))
    assert list(v["vapour_resolved"]) == [0, 0]


# ----------------------------------------------------------------------------- sizing
def test_square_gradient_width_scales_as_mean_field_theory():
    """w_SG is proportional to sqrt(K) exactly and diverges as (T_c - T)^(-1/2) at T_c."""
    f = VanDerWaals()
    assert f.square_gradient_width(0.9, 4.0) == pytest.approx(2 * f.square_gradient_width(0.9, 1.0),
                                                              rel=1e-9)
    Tc = f.critical_temperature
    t1, t2 = Tc * (1 - 1e-3), Tc * (1 - 4e-3)
    assert f.square_gradient_width(t1, 1.0) / f.square_gradient_width(t2, 1.0) == \
        pytest.approx(2.0, rel=5e-3)


def test_lucy_second_moment_against_quadrature():
    from scipy.integrate import quad

    from warpvdw.scenes.measurements import lucy_w

    m2 = quad(lambda r: r * r * lucy_w(r, 1.0, 2) * 2 * math.pi * r, 0, 1)[0]
    m3 = quad(lambda r: r * r * lucy_w(r, 1.0, 3) * 4 * math.pi * r * r, 0, 1)[0]
    assert lucy_second_moment(2) == pytest.approx(m2, rel=1e-9)
    assert lucy_second_moment(3) == pytest.approx(m3, rel=1e-9)


@pytest.mark.parametrize("scene", ["slab", "droplet", "bubble"])
@pytest.mark.parametrize("T", [0.6, 0.9, 1.1])
def test_auto_geometry_holds_bulk_plateaus_at_every_temperature(scene, T):
    params = resolve_geometry(scene, SceneParameters(), [T], [1.0])
    assert isinstance(params.n_particles, int) and params.box is not None
    assert bulk_geometry_problems(scene, params, [T], [1.0]) == []
    box = np.asarray(params.box)
    need = bulk_thickness(params, T, 1.0)
    if scene == "slab":
        assert min(0.4, 0.6) * box[0] >= need * (1 - 1e-9) and box[1] >= 2 * params.H
    # the geometry grows with the interface width as T -> T_c
    hotter = resolve_geometry(scene, SceneParameters(), [T + 0.05], [1.0])
    assert hotter.n_particles > params.n_particles


def test_the_default_400_particle_slab_is_refused_at_T_0_9_with_the_size_needed():
    problems = bulk_geometry_problems("slab", SceneParameters(n_particles=400), [0.9], [1.0])
    assert len(problems) == 1
    need = resolve_geometry("slab", SceneParameters(), [0.9], [1.0])
    assert f"n_particles: auto (here {need.n_particles}" in problems[0]
    w = expected_interface_width(SceneParameters(), 0.9, 1.0)
    assert f"{2 * (BULK_DEPTH * w + PLATEAU_DEPTH * 2.5):.3g}" in problems[0]


# ----------------------------------------------------------------------------- real runs
def test_cold_slab_keeps_its_liquid_when_the_vapour_condenses():
    """The issue's cold slab (m = 1): the vapour condenses onto the liquid (one histogram
    peak), the liquid plateau stays: the liquid is a result near the binodal, the vapour is
    not, and the profile fit agrees with the bulk density (the same field, another route)."""
    from warpvdw.scenes.runner import run_scene

    params = SceneParameters(temperature=0.6, aspect_ratio=4.0, eta=0.5, vapour_floor_factor=0.0,
                             equilibration_steps=1000, steps=1600, sample_every=40, dt="auto",
                             seed=2)
    ds = run_scene("slab", params, n_replicas=1, device="cpu")
    exact = coexistence(0.6)
    assert ds.status.item() == "ok", ds.status_reason.item()
    assert ds.vapour_status.item() == "floor_limited" and ds.vapour_resolved.item() == 0
    assert np.isnan(ds.rho_gas.item())
    assert abs(ds.rho_liquid.item() / exact.rho_liquid - 1) < 0.01
    # the y-averaged profile over the middle of the liquid layer (20 % of the box, the slab
    # recentred at 0.5) reads the same plateau
    profile = ds.density_profile.isel(temperature=0, M=0, replica=0)
    middle = float(profile.where(abs(profile.x_bin - 0.5) < 0.1).mean())
    assert ds.rho_liquid.item() == pytest.approx(middle, rel=2e-3)
    series = ds.rho_liquid_series.values.ravel()
    assert np.isfinite(series[len(series) // 2:]).all()
    # the recorded samples re-take the same verdict; a run half as long would be judged on
    # the second half of its own samples
    samples = ds.phase_samples.isel(temperature=0, M=0).values
    floor = float(ds.density_floor)
    again = judge_samples(samples, floor, params.h)
    assert again["status"][0] == ds.status.item() and again["rho_liquid"][0] == ds.rho_liquid.item()
    half = judge_samples(samples, floor, params.h, stop=samples.shape[1] // 2)
    assert half["status"][0] in ("ok", "no_plateau", "not_equilibrated")


def test_issue_quench_gives_no_ok_liquid_off_the_binodal_and_no_critical_point(tmp_path):
    """Two quenches of the issue's sweep (300 particles, T = 0.8 and 0.85, 3000 steps): none
    of its replicas is ok with a liquid more than 5 % off the binodal, and the critical-point
    fit refuses with a reason."""
    from warpvdw import analysis as A
    from warpvdw.scenes.runner import run_scene

    params = SceneParameters(n_particles=300, steps=3000, sample_every=50)
    ds = run_scene("quench", params, temperatures=[0.8, 0.85], n_replicas=2, device="cpu")
    exact = coexistence(np.array([0.8, 0.85])).rho_liquid
    ok = ds.status.values == "ok"
    err = np.abs(ds.rho_liquid.values / exact[:, None, None] - 1)
    assert not np.any(ok & (err > 0.05))
    assert np.all(np.isnan(ds.rho_liquid.values[~ok]))
    fit = A.estimate_critical_point(A.coexistence_table(ds))
    assert not fit.success and fit.message.startswith("refused")
