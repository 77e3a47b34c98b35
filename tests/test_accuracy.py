"""The accuracy-cost study (`warpvdw.studies.accuracy`): the Pareto front and the order estimate on
synthetic data, the grids, and a reduced run of the quick study through the command line
(Warp's CPU device, a tiny grid)."""

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_readable_figure

from warpvdw.studies import accuracy
from warpvdw.studies.accuracy import Setting, StudyConfig, observed_orders, pareto_front

REPO = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- Pareto front
def _dominates(a, b):
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


def test_pareto_front_of_known_points():
    cost = [1.0, 2.0, 3.0, 4.0, 2.5, 1.0, 5.0, np.nan, 3.0]
    err = [9.0, 4.0, 1.0, 0.5, 5.0, 10.0, 0.5, 0.01, np.inf]
    front = pareto_front(cost, err)
    # (1, 9), (2, 4), (3, 1), (4, 0.5) are the front; (2.5, 5) is dominated by (2, 4),
    # (1, 10) by (1, 9), (5, 0.5) by (4, 0.5); non-finite points are never on it
    assert front.tolist() == [True, True, True, True, False, False, False, False, False]


def test_pareto_front_is_non_dominated_and_complete():
    rng = np.random.default_rng(7)
    pts = np.exp(rng.normal(size=(300, 2)))
    front = pareto_front(pts[:, 0], pts[:, 1])
    assert 0 < front.sum() < len(pts)
    on, off = pts[front], pts[~front]
    # nothing dominates a front point
    assert not any(_dominates(q, p) for p in on for q in pts)
    # every other point is dominated by a front point
    assert all(any(_dominates(q, p) for q in on) for p in off)
    # sorted by cost, the front's error falls strictly
    order = np.argsort(on[:, 0])
    assert np.all(np.diff(on[order, 1]) < 0)


def test_pareto_front_ties_and_edge_cases():
    assert pareto_front([1.0, 1.0], [2.0, 2.0]).tolist() == [True, True]  # equal: neither dominates
    assert pareto_front([1.0, 1.0], [2.0, 3.0]).tolist() == [True, False]
    assert pareto_front([], []).tolist() == []
    assert pareto_front([np.nan], [1.0]).tolist() == [False]
    with pytest.raises(ValueError, match="shapes"):
        pareto_front([1.0, 2.0], [1.0])


# ----------------------------------------------------------------------------- orders
def test_observed_orders_of_synthetic_power_laws():
    rows = []
    for integ, p, C in (("verlet", 2.0, 0.3), ("rk4", 4.0, 5.0)):
        for dt in (0.2, 0.1, 0.05):
            rows.append(dict(metric="energy_error", integrator=integ, precision="float64",
                             mass=1.0, h=2.5, H_over_h=2.0, dt=dt, error=C * dt ** p))
    rows.append(dict(rows[0], metric="rho_liquid_error"))  # other metrics are ignored
    orders = observed_orders(rows)
    assert len(orders) == 4
    for o in orders:
        assert o["order"] == pytest.approx(2.0 if o["integrator"] == "verlet" else 4.0)
        assert o["dt_large"] == pytest.approx(2 * o["dt_small"])


def test_step_seconds_ignores_a_burst_of_other_work():
    chunks = [(10, 0.01), (10, 0.011), (20, 0.5), (10, 0.009)]
    steps, seconds, measured = accuracy.step_seconds(chunks)
    assert steps == 50
    assert measured == pytest.approx(10 * 0.01 + 10 * 0.011 + 20 * 0.5 + 10 * 0.009)
    assert seconds == pytest.approx(50 * 0.0105)
    assert accuracy.step_seconds([]) == (0, 0.0, 0.0)


def _fake(problem, setting, seconds, n_ok=3, **values):
    R = 3
    base = dict(problem=problem, setting=setting, n_particles=100, replicas=R, n_ok=n_ok,
                steps=100, simulated_time=100 * setting.dt, wall_seconds=seconds,
                wall_seconds_measured=seconds)
    if problem == "slab":
        base.update(status=["ok"] * R, liquid_source="profile fit",
                    rho_liquid_histogram=np.full(R, 1.4), rho_gas_histogram=np.full(R, 0.26),
                    surface_tension=np.full(R, 0.9),
                    density_floor=5 * setting.mass / (math.pi * setting.h ** 2))
    base.update({k: np.asarray(v, float) for k, v in values.items()})
    return base


def test_metric_rows_rank_only_what_can_be_trusted():
    from warpvdw.eos import coexistence

    coex = coexistence(0.8)
    energy = [_fake("energy", Setting("verlet", 0.1), 1.0, energy_error=[1e-3, 2e-3, 3e-3],
                    energy_drift=[0, 0, 0]),
              _fake("energy", Setting("rk4", 0.1), 4.0, energy_error=[1e-6, 1e-6, 1e-6],
                    energy_drift=[0, 0, 0]),
              _fake("energy", Setting("verlet", 0.2), 0.5, n_ok=2,
                    energy_error=[1e-2, 1e-2, np.nan], energy_drift=[0, 0, np.nan])]
    liquid = coex.rho_liquid
    slab = [_fake("slab", Setting(mass=1.0), 1.0, rho_liquid_profile=[liquid * 1.02] * 3,
                  rho_gas_profile=[0.2] * 3, interface_width=[2.4, 2.4, 2.4]),
            _fake("slab", Setting(mass=0.25, dt=0.0125), 30.0,
                  rho_liquid_profile=[liquid * 1.001] * 3, rho_gas_profile=[0.075] * 3,
                  interface_width=[1.8, 1.8, 1.8]),
            _fake("slab", Setting(mass=0.125, dt=0.00625), 99.0, n_ok=2,
                  rho_liquid_profile=[liquid, liquid, np.nan], rho_gas_profile=[0.07] * 3,
                  interface_width=[1.7, 1.7, np.nan]),
            _fake("slab", Setting(H_over_h=1.5), 0.8, rho_liquid_profile=[liquid * 1.01] * 3,
                  rho_gas_profile=[0.2] * 3, interface_width=[1.6] * 3)]
    rows = accuracy.metric_rows(energy, slab)
    by = {(r["metric"], r["label"]): r for r in rows}
    e = [r for r in rows if r["metric"] == "energy_error"]
    assert [r["pareto"] for r in e] == [True, True, False]  # the unstable one is not ranked
    assert np.isnan(e[2]["error"]) and e[2]["unranked_error"] == pytest.approx(1e-2)
    assert "1 of 3 replicas unstable" in e[2]["note"]
    assert e[0]["error"] == pytest.approx(2e-3) and e[0]["error_sem"] == pytest.approx(
        np.std([1e-3, 2e-3, 3e-3], ddof=1) / math.sqrt(3))
    base, fine = Setting(mass=1.0).label, Setting(mass=0.25, dt=0.0125).label
    assert by[("rho_liquid_error", base)]["error"] == pytest.approx(0.02)
    # vapour: only m = 0.25 (floor 0.0637 < 0.0717) is ranked
    gas = [r for r in rows if r["metric"] == "rho_gas_error"]
    assert [np.isfinite(r["error"]) for r in gas] == [False, True, False, False]
    assert by[("rho_gas_error", fine)]["error"] == pytest.approx(abs(0.075 - coex.rho_gas) / coex.rho_gas)
    # width: the unstable m = 0.125 run is not the reference; m = 0.25 is
    w = by[("interface_width_error", base)]
    assert w["reference"] == pytest.approx(1.8) and w["error"] == pytest.approx(0.6 / 1.8)
    assert by[("interface_width_error", fine)]["note"].startswith("reference")
    assert "nothing to compare" in by[("interface_width_error", Setting(H_over_h=1.5).label)]["note"]
    for metric in accuracy.METRICS:
        sel = [r for r in rows if r["metric"] == metric]
        front = pareto_front([r["wall_per_replica_per_time"] for r in sel], [r["error"] for r in sel])
        assert [r["pareto"] for r in sel] == front.tolist()


# ----------------------------------------------------------------------------- grids
@pytest.mark.parametrize("make", [accuracy.quick_config, accuracy.full_config])
def test_grids_cover_every_choice(make):
    cfg = make()
    for grid in (cfg.energy_grid, cfg.slab_grid):
        assert len(set(grid)) == len(grid)
        assert {s.integrator for s in grid} == {"verlet", "rk4"}
        assert {s.precision for s in grid} == {"float32", "float64"}
        assert len({s.mass for s in grid}) >= 2 and len({s.H_over_h for s in grid}) >= 2
        assert len({s.dt for s in grid if s.integrator == "verlet"}) >= 2
    assert len({s.dt for s in cfg.energy_grid if s.integrator == "rk4"}) >= 3
    assert cfg.energy_replicas >= 2 and cfg.slab_replicas >= 2
    # every cohesive range fits the periodic boxes (box lengths >= 2 H)
    ebox = accuracy.energy_box(cfg)
    assert all(min(ebox) >= 2 * s.H for s in cfg.energy_grid)
    assert all(min(cfg.slab_box) >= 2 * s.H for s in cfg.slab_grid)
    # the slab's Verlet time step shrinks with the particle mass (conduction in the vapour)
    for s in cfg.slab_grid:
        if s.mass < 1.0 and s.integrator == "verlet":
            assert s.dt <= 0.05 * s.mass + 1e-12


def test_full_grid_is_sized_for_one_gpu():
    cfg = accuracy.full_config()
    assert cfg.energy_replicas == cfg.slab_replicas == 8
    n_max = max(accuracy.slab_particles(cfg, s) for s in cfg.slab_grid)
    assert 2000 <= n_max <= 6000
    base = [s for s in cfg.slab_grid if s == Setting()]
    assert base
    steps = (cfg.slab_equilibration_time + cfg.slab_production_time) / base[0].dt
    assert steps >= 3000  # the slab equilibrates


def test_slab_particles_follow_mass_at_fixed_box():
    cfg = accuracy.quick_config()
    area = 400.0
    n_liquid = 0.4 * 1.4573 * area
    n_vapour = 0.6 * 1.1 * 5.0 / (math.pi * 2.5 ** 2) * area
    # the liquid count scales as 1/m; the vapour starts at 1.1 x the floor m W(0, h), itself
    # proportional to m (while above the exact vapour density), so its count stays
    assert accuracy.slab_particles(cfg, Setting(mass=1.0)) == pytest.approx(n_liquid + n_vapour, abs=1)
    assert accuracy.slab_particles(cfg, Setting(mass=0.5)) == pytest.approx(2 * n_liquid + n_vapour, abs=1)
    # below the exact vapour density the vapour count grows as 1/m too
    n_fine = accuracy.slab_particles(cfg, Setting(mass=0.125))
    assert n_fine == pytest.approx((n_liquid + 0.6 * 0.07174 * area) / 0.125, rel=1e-3)


# ----------------------------------------------------------------------------- reduced run
def tiny_config():
    """Seconds on the CPU: the energy problem at three time steps per integrator (float64,
    plus one float32 point), two slab settings (a mass and its half, at half the dt: the
    conduction limit)."""
    return StudyConfig(
        name="tiny",
        energy_replicas=2, energy_particles=64, energy_time=2.0, energy_samples=4,
        energy_grid=(
            Setting("verlet", 0.1, "float64"), Setting("verlet", 0.05, "float64"),
            Setting("verlet", 0.025, "float64"), Setting("rk4", 0.2, "float64"),
            Setting("rk4", 0.1, "float64"), Setting("rk4", 0.05, "float64"),
            Setting("verlet", 0.05, "float32")),
        slab_replicas=2, slab_box=(40.0, 10.0), slab_equilibration_time=1.0,
        slab_production_time=2.0, slab_samples=2,
        slab_grid=(Setting("verlet", 0.1, "float32"), Setting("verlet", 0.025, "float32", mass=0.5)),
    )


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(accuracy, "quick_config", tiny_config)
        with contextlib.redirect_stdout(buf):
            rc = accuracy.main(["--out", str(out), "--device", "cpu", "--quick"])
    assert rc == 0
    with open(out / "accuracy.json") as f:
        result = json.load(f)
    return out, buf.getvalue(), result


def test_files_and_printout(study):
    out, text, result = study
    for name in ("accuracy.csv", "accuracy.md", "pareto.png", "accuracy.json"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert text.startswith("command: warpvdw accuracy --out ")
    assert "device:  cpu" in text and "observed orders" in text
    cfg = tiny_config()
    with open(out / "accuracy.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(cfg.energy_grid) + 3 * len(cfg.slab_grid)
    assert set(accuracy.CSV_COLUMNS) <= set(rows[0])
    assert {r["metric"] for r in rows} == set(accuracy.METRICS)
    md = (out / "accuracy.md").read_text()
    assert "# Accuracy-cost study (tiny)" in md and "★" in md
    for metric, (_, title, _) in accuracy.METRICS.items():
        assert f"## {title}" in md
    assert result["device"].startswith("cpu") and result["command"].startswith("warpvdw accuracy")


def test_costs_are_per_replica_and_per_time(study):
    _, _, result = study
    for r in result["rows"]:
        assert r["wall_seconds"] > 0 and r["wall_seconds_measured"] > 0 and r["steps"] > 0
        assert r["simulated_time"] == pytest.approx(r["steps"] * r["dt"])
        assert r["wall_per_replica_per_time"] == pytest.approx(
            r["wall_seconds"] / (r["replicas"] * r["simulated_time"]))
        assert r["n_ok"] == r["replicas"]
    energy = [r for r in result["rows"] if r["metric"] == "energy_error"]
    assert all(r["simulated_time"] == pytest.approx(2.0) for r in energy)


def test_energy_error_falls_with_dt_at_the_integrators_order(study):
    _, _, result = study
    rows = [r for r in result["rows"] if r["metric"] == "energy_error"]
    for integ in ("verlet", "rk4"):
        sel = sorted((r for r in rows if r["integrator"] == integ and r["precision"] == "float64"),
                     key=lambda r: -r["dt"])
        errs = [r["error"] for r in sel]
        assert len(errs) == 3 and all(e > 0 for e in errs)
        assert errs[0] > errs[1] > errs[2], (integ, errs)
        assert all(r["error_sem"] < r["error"] for r in sel)  # two replicas give an error bar
    orders = {(o["integrator"], o["dt_small"]): o["order"] for o in result["orders"]
              if o["precision"] == "float64"}
    assert 1.5 < orders[("verlet", 0.025)] < 2.7, orders
    assert 3.0 < orders[("rk4", 0.05)] < 5.5, orders
    # float32 is as good as float64 at this size and dt (far from its round-off floor)
    e32 = next(r for r in rows if r["precision"] == "float32")
    e64 = next(r for r in rows if r["precision"] == "float64" and r["dt"] == e32["dt"]
               and r["integrator"] == e32["integrator"])
    assert e32["error"] == pytest.approx(e64["error"], rel=0.05)


def test_pareto_flags_match_the_front(study):
    _, _, result = study
    for metric in accuracy.METRICS:
        sel = [r for r in result["rows"] if r["metric"] == metric]
        err = [np.nan if r["error"] is None else r["error"] for r in sel]
        front = pareto_front([r["wall_per_replica_per_time"] for r in sel], err)
        assert [r["pareto"] for r in sel] == front.tolist(), metric
    assert any(r["pareto"] for r in result["rows"] if r["metric"] == "energy_error")


def test_slab_rows_against_the_binodal_and_the_floor(study):
    _, _, result = study
    from warpvdw.eos import coexistence

    coex = coexistence(0.8)
    by = {(r["metric"], r["mass"]): r for r in result["rows"] if r["problem"] == "slab"}
    liquid = by[("rho_liquid_error", 1.0)]
    assert liquid["reference"] == pytest.approx(coex.rho_liquid)
    assert 1.2 < liquid["value"] < 1.7  # short run, but a liquid slab
    assert liquid["error"] == pytest.approx(abs(liquid["value"] - coex.rho_liquid) / coex.rho_liquid)
    assert "profile fit" in liquid["note"]  # warpvdw.scenes.measurements provides the slab profile
    # m = 1 and m = 0.5 (h = 2.5): floors 0.255 and 0.127 are above rho_g = 0.0717, so the
    # vapour is reported but not ranked
    for m in (1.0, 0.5):
        gas = by[("rho_gas_error", m)]
        assert gas["error"] is None and "NOT resolved" in gas["note"]
        assert gas["reference"] == pytest.approx(coex.rho_gas)
    floors = {s["setting"]["mass"]: s["density_floor"] for s in result["slab"]}
    assert floors[1.0] == pytest.approx(5.0 / (math.pi * 2.5 ** 2))
    assert floors[0.5] == pytest.approx(0.5 * floors[1.0])
    # the width of m = 1 is measured against the finest mass (m = 0.5), the reference
    assert by[("interface_width_error", 0.5)]["error"] is None
    assert by[("interface_width_error", 0.5)]["note"].startswith("reference (finest mass")
    w1 = by[("interface_width_error", 1.0)]
    assert w1["error"] >= 0 and w1["reference"] == pytest.approx(
        by[("interface_width_error", 0.5)]["value"])


# ----------------------------------------------------------------------------- the figure
def test_pareto_figure_of_the_committed_rows_is_labelled_and_its_fill_is_the_resolution():
    """The H100 rows of docs/accuracy.md drawn again: every axis labelled, readable, and a
    point is filled exactly when it was run at the paper's resolution m = 1, H/h = 2."""
    from matplotlib.colors import to_rgba

    path = REPO / "benchmarks" / "results" / "accuracy-h100-2026-12-13.csv"
    with open(path, newline="") as f:
        raw = list(csv.DictReader(f))
    rows = accuracy.read_csv(path)
    assert len(rows) == len(raw)
    assert rows[0]["wall_per_replica_per_time"] == float(raw[0]["wall_per_replica_per_time"])
    assert {r["pareto"] for r in rows} == {True, False}
    fig = accuracy.plot_pareto(rows)
    assert_readable_figure(fig)
    base = {(float(r["wall_per_replica_per_time"]), float(r["error"])): r["mass"] == "1"
            and r["H_over_h"] == "2" for r in raw if r["error"]}
    seen = 0
    for ax in fig.axes:
        for c in ax.containers:
            line = c.lines[0]
            x, y = (float(v[0]) for v in line.get_data())
            filled = to_rgba(line.get_markerfacecolor()) == to_rgba(line.get_color())
            assert filled == base[(x, y)], (ax.get_title(), x, y)
            seen += 1
    assert seen == sum(1 for r in rows if np.isfinite(r["error"]) and r["error"] > 0)
    assert {True, False} <= set(base.values())
