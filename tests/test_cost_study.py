"""benchmarks/coexistence/cost_study.py: its rows are what `warpvdw analyze` reports for
the full run, and a run stopped at half its production is re-judged, not re-averaged."""

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from warpvdw.analysis.tables import coexistence_table
from warpvdw.sweep import open_sweep, run_sweep

REPO = Path(__file__).resolve().parents[1]

SLAB_SWEEP = """\
scene:
  name: slab
  aspect_ratio: 4.0
  eta: 0.5
  vapour_floor_factor: 0.0
  seed: 2
temperatures: [0.6, 0.7]
M: [1.0]
replicas: 2
equilibration_steps: 300
steps: 800
sample_every: 40
dt: auto
device: cpu
"""


@pytest.fixture(scope="module")
def cost_study():
    return load_script("benchmarks/coexistence/cost_study.py")


@pytest.fixture(scope="module")
def slab_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cost")
    (d / "slab.yaml").write_text(SLAB_SWEEP)
    run_sweep(d / "slab.yaml", d / "run", progress=False)
    return d / "run"


def test_full_rows_are_the_reports_table_and_half_rows_cost_less(cost_study, slab_run):
    rows = cost_study.study_rows(slab_run, wall_s=100.0)
    ds = open_sweep(slab_run).load()
    table = coexistence_table(ds)
    full = [r for r in rows if r["length"] == "full"]
    half = [r for r in rows if r["length"] == "half"]
    assert len(full) == len(half) == 2
    for r in full:
        t = table.sel(temperature=r["temperature"], M=r["M"])
        assert r["n_liquid_ok"] == int(t.n_ok) and r["n_vapour_ok"] == int(t.n_vapour_resolved)
        for key in ("rho_liquid", "rho_liquid_err", "rho_gas", "rho_liquid_rel_error"):
            assert r[key] == pytest.approx(float(t[key]), nan_ok=True), key
        assert r["seconds_per_state_point"] == pytest.approx(100.0 / 2)
    # 21 samples: the half run stops after sample 10, i.e. 400 production steps of 800
    assert half[0]["seconds_per_state_point"] == pytest.approx(100.0 * (300 + 400) / 1100 / 2)
    assert any(r["n_liquid_ok"] > 0 for r in full), "the cold slab's liquid should be trusted"


def test_a_run_cut_short_shares_its_wall_time_among_its_finished_points(cost_study, slab_run,
                                                                        monkeypatch):
    """A sweep whose batch at T = 0.7 is pending: its rows are T = 0.6's alone, and the wall
    time given (that of the finished batches) is per finished (T, M) point, not over all."""
    ds = open_sweep(slab_run).load()
    status = ds.status.transpose("temperature", "M", "replica").values.astype(str).copy()
    status[1] = "pending"
    ds["status"] = (("temperature", "M", "replica"), status)

    class Opened:
        def load(self):
            return ds

    monkeypatch.setattr(cost_study, "open_sweep", lambda run_dir: Opened())
    rows = cost_study.study_rows(slab_run, wall_s=100.0)
    assert {r["temperature"] for r in rows} == {0.6} and len(rows) == 2
    full = next(r for r in rows if r["length"] == "full")
    assert full["seconds_per_state_point"] == pytest.approx(100.0)


def test_rejudged_keeps_unstable_replicas_and_retakes_the_rest(cost_study, slab_run):
    ds = open_sweep(slab_run).load()
    status = ds.status.transpose("temperature", "M", "replica").values.astype(str).copy()
    status[0, 0, 0] = "unstable"
    ds["status"] = (("temperature", "M", "replica"), status)
    floor, h = float(ds.density_floor), float(cost_study.run_parameters(slab_run)["h"])
    again = cost_study.rejudged(ds, floor, h, stop=ds.sizes["time"])
    st = again.status.transpose("temperature", "M", "replica").values
    assert st[0, 0, 0] == "unstable"
    assert math.isnan(float(again.rho_liquid.transpose("temperature", "M", "replica")[0, 0, 0]))
    # the full window re-takes the run's own verdicts for every other replica
    assert (st.ravel()[1:] == status.ravel()[1:]).all()
    shorter = cost_study.rejudged(ds, floor, h, stop=ds.sizes["time"] // 2)
    assert shorter.status.transpose("temperature", "M", "replica").values[0, 0, 0] == "unstable"
    assert np.asarray(shorter.rho_liquid).shape == np.asarray(ds.rho_liquid).shape


def test_the_committed_cost_figure_redrawn_is_labelled_and_open_means_half(cost_study):
    """cost.png from the committed cost.csv: labelled, readable; the open markers are the
    half-length rows with a finite error, the filled ones the full rows."""
    import pandas as pd
    from conftest import assert_readable_figure

    df = pd.read_csv(REPO / "docs" / "results" / "phase_diagram" / "cost" / "cost.csv")
    fig = cost_study.plot(df)
    axes = assert_readable_figure(fig)
    assert len(axes) == 2
    for ax, phase in zip(axes, ("liquid", "gas")):
        finite = df[np.isfinite(df[f"rho_{phase}_rel_error"])]
        opened = sum(len(line.get_xdata()) for line in ax.lines
                     if line.get_markerfacecolor() == "none")
        filled = sum(len(line.get_xdata()) for line in ax.lines
                     if line.get_markerfacecolor() != "none")
        assert opened == int((finite["length"] == "half").sum())
        assert filled == int((finite["length"] == "full").sum())
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts[:len(set(df.run))] == list(dict.fromkeys(df.run))
