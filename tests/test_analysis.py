"""Tests of warpvdw.analysis / warpvdw.analysis.figures on synthetic sweeps with known answers."""
from __future__ import annotations

import csv
import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

dask = pytest.importorskip("dask")
pytest.importorskip("warpvdw.eos")

from conftest import assert_readable_figure, legend_texts  # noqa: E402

from warpvdw import analysis as A  # noqa: E402
from warpvdw import units as U  # noqa: E402
from warpvdw.analysis import figures as F  # noqa: E402
from warpvdw.analysis.report import read_tables, redraw_figures  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TC_EXACT = 32.0 / 27.0
RHOC_EXACT = 2.0 / 3.0


# ----------------------------------------------------------------------------------------
# synthetic sweep builder (the sweep schema, with known answers)
# ----------------------------------------------------------------------------------------

def _gauss_mix(centres, peaks, sigma, weights):
    h = np.zeros_like(centres)
    for p, wt in zip(peaks, weights):
        h += wt * np.exp(-0.5 * ((centres - p) / sigma) ** 2)
    return h


def make_sweep(temperatures=(0.8, 0.9, 1.0, 1.1), Ms=(0.5, 1.0, 2.0, 4.0), n_rep=6, *,
               law=None, noise=0.004, seed=0, slab=True, width_exponent=0.5,
               width_amp=(1.5, 2.0, 2.5, 3.0), width_noise=0.02, n_time=40, n_bins=80,
               unstable=(), pending=(), floor=0.01, time_error=None):
    """Synthetic sweep.

    law=None: per-replica densities = exact binodal + N(0, noise).  law=dict(Tc, rhoc, A, B,
    beta): densities from the rectilinear diameter + scaling law.  T >= Tc -> not_separated.
    ``unstable``/``pending``: iterables of (iT, iM, iR) / (iT, iM) index tuples. ``floor``: the
    density floor; a vapour draw below VAPOUR_RESOLUTION x floor is ``floor_limited``.
    ``time_error``: each replica's own (time-block) error, default noise / 3.
    Returns (ds, truth) where truth holds the noise-free densities and the raw draws.
    """
    rng = np.random.default_rng(seed)
    T = np.asarray(temperatures, float)
    M = np.asarray(Ms, float)
    nT, nM = len(T), len(M)
    shape = (nT, nM, n_rep)
    if law is None:
        g, l = A.exact_binodal(T)
        Tc = TC_EXACT
    else:
        Tc = law["Tc"]
        dT = np.clip(Tc - T, 0, None)
        d = law["rhoc"] + law["A"] * dT
        s = law["B"] * dT ** law["beta"]
        g, l = d - s / 2, d + s / 2
        g = np.where(T < Tc, g, np.nan)
        l = np.where(T < Tc, l, np.nan)
    sep = np.isfinite(g)
    rl = l[:, None, None] + noise * rng.standard_normal(shape)
    rg = g[:, None, None] + noise * rng.standard_normal(shape)
    status = np.where(sep[:, None, None], "ok", "not_separated").astype("<U13")
    status = np.broadcast_to(status, shape).copy()
    for idx in unstable:
        status[idx] = "unstable"
    for iT, iM in pending:
        status[iT, iM, :] = "pending"
    good = status == "ok"
    rl_ds = np.where(good, rl, np.nan)
    from warpvdw.scenes.coexistence import VAPOUR_RESOLUTION

    vapour_status = np.where(good & (rg < VAPOUR_RESOLUTION * floor), "floor_limited", status)
    vapour_good = vapour_status == "ok"
    rg_ds = np.where(vapour_good, rg, np.nan)
    terr = noise / 3.0 if time_error is None else time_error

    # density histograms: two Gaussian peaks at the replica's coexistence densities
    edges = np.linspace(0.0, 2.0, n_bins + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    width = np.diff(edges)
    hist = np.empty(shape + (n_bins,))
    for i in range(nT):
        for j in range(nM):
            for k in range(n_rep):
                if good[i, j, k]:
                    h = _gauss_mix(c, (rg[i, j, k], rl[i, j, k]), 0.04, (0.4, 0.6))
                else:  # one broad supercritical peak
                    h = _gauss_mix(c, (0.6,), 0.15, (1.0,))
                hist[i, j, k] = h / np.sum(h * width)
    pend = status == "pending"
    hist[pend] = np.nan

    coords = {
        "temperature": ("temperature", T, {**U.TEMPERATURE,
                                           "long_name": "thermostat target temperature"}),
        "M": ("M", M, {"long_name": "gradient coefficient"}),
        "replica": ("replica", np.arange(n_rep)),
        "density_bin": ("density_bin", c, {"bounds": "density_bin_bounds",
                                           "long_name": "particle mass density"}),
        "time": ("time", np.linspace(0.0, 10.0, n_time)),
    }
    dims3 = ("temperature", "M", "replica")
    dims4 = dims3 + ("time",)
    data = {
        "density_bin_bounds": (("density_bin", "nv"), np.stack([edges[:-1], edges[1:]], -1)),
        "density_histogram": (dims3 + ("density_bin",), hist),
        "rho_liquid": (dims3, rl_ds),
        "rho_gas": (dims3, rg_ds),
        "rho_liquid_err": (dims3, np.where(good, terr, np.nan)),
        "rho_gas_err": (dims3, np.where(vapour_good, terr, np.nan)),
        "status": (dims3, status),
        "vapour_status": (dims3, vapour_status),
        "vapour_resolved": (dims3, vapour_good.astype(np.int8)),
        "density_floor": ((), floor, {"long_name": "m W(0, h)", **U.DENSITY}),
    }
    tt = np.broadcast_to(T[:, None, None, None], shape + (n_time,))
    mt = tt * (1 + 0.01 * rng.standard_normal(shape + (n_time,)))
    work = np.cumsum(0.01 * rng.standard_normal(shape + (n_time,)), axis=-1)
    ke = mt.copy()
    ie = 3.0 + 0.1 * rng.standard_normal(shape + (n_time,))
    te = 10.0 + work
    for name, arr in (("mean_temperature", mt), ("kinetic_energy", ke), ("internal_energy", ie),
                      ("total_energy", te), ("thermostat_work", work)):
        arr = arr.copy()
        arr[pend] = np.nan
        data[name] = (dims4, arr)
    truth = {"rho_liquid": l, "rho_gas": g, "rl_draw": rl_ds, "rg_draw": rg_ds, "rg_all": rg}
    if slab:
        amp = np.asarray(width_amp, float)[:nT]
        w = amp[:, None, None] * M[None, :, None] ** width_exponent
        w = w * (1 + width_noise * rng.standard_normal(shape))
        w = np.where(good, w, np.nan)
        gam = M[None, :, None] * (rl - rg) ** 2 / (3 * w)
        gam = np.where(good, gam * (1 + 0.01 * rng.standard_normal(shape)), np.nan)
        data["interface_width"] = (dims3, w)
        data["surface_tension"] = (dims3, gam)
        data["rho_liquid_profile"] = (dims3, rl_ds)
        data["rho_gas_profile"] = (dims3, rg_ds)
        truth["w_draw"] = w
    ds = xr.Dataset(data, coords=coords)
    ds.attrs = {"warpvdw_version": "0.0.test", "git_commit": "deadbeef", "config_hash": "abc",
                "warp_version": "none", "device": "cpu", "scene": "slab" if slab else "bulk"}
    return ds, truth


# ----------------------------------------------------------------------------------------
# coexistence table
# ----------------------------------------------------------------------------------------

def test_table_means_and_standard_errors():
    ds, truth = make_sweep(unstable=[(0, 0, 0), (1, 2, 3)])
    t = A.coexistence_table(ds)
    assert set(t.dims) == {"temperature", "M"}
    rl = truth["rl_draw"]
    n = np.isfinite(rl).sum(-1)
    mean = np.nanmean(np.where(n[..., None] > 0, rl, 0.0), -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.nanstd(rl, -1, ddof=1) / np.sqrt(n)
    sep = n > 0
    np.testing.assert_allclose(t.rho_liquid.values[sep], mean[sep], rtol=1e-12)
    np.testing.assert_allclose(t.rho_liquid_se.values[sep], se[sep], rtol=1e-10)
    # T = 1.1 < T_c = 1.185: separated at all temperatures here; the means are within
    # 4 standard errors of the exact binodal the draws were made around
    z = (t.rho_liquid - t.rho_liquid_exact) / t.rho_liquid_se
    assert float(abs(z).max()) < 4.5
    z = (t.rho_gas - t.rho_gas_exact) / t.rho_gas_se
    assert float(abs(z).max()) < 4.5
    # the standard error matches the known noise / sqrt(n)
    np.testing.assert_allclose(float(t.rho_gas_se.median()), 0.004 / np.sqrt(6), rtol=0.4)
    assert int(t.n_unstable.sum()) == 2
    assert int(t.n_ok.sel(temperature=0.8, M=0.5)) == 5
    assert (t.n_replicas == 6).all()
    assert t.rho_liquid.attrs["units"] and t.rho_liquid.attrs["long_name"]
    assert t.rho_liquid_rel_error.attrs["units"] == "1"
    # relative error = (sim - exact)/exact
    np.testing.assert_allclose(t.rho_gas_rel_error, (t.rho_gas - t.rho_gas_exact) / t.rho_gas_exact)
    # exact binodal: NaN above T_c, the eos values below
    assert np.all(np.isfinite(t.rho_liquid_exact.values))


def test_table_single_replica_and_above_tc():
    ds, _ = make_sweep(temperatures=(0.9, 1.25), n_rep=3, unstable=[(0, 1, 0), (0, 1, 1)])
    t = A.coexistence_table(ds)
    # n = 1: mean defined, error NaN
    assert int(t.n_ok.isel(temperature=0, M=1)) == 1
    assert np.isfinite(t.rho_liquid.isel(temperature=0, M=1))
    assert np.isnan(t.rho_liquid_se.isel(temperature=0, M=1))
    # above T_c: not separated, exact NaN
    assert np.isnan(float(t.rho_liquid_exact.sel(temperature=1.25)))
    assert int(t.n_not_separated.sel(temperature=1.25).sum()) == 3 * 4
    assert np.isnan(t.rho_liquid.sel(temperature=1.25)).all()


# ----------------------------------------------------------------------------------------
# critical point
# ----------------------------------------------------------------------------------------

LAW = dict(Tc=1.05, rhoc=0.62, A=0.35, B=1.4, beta=0.5)


def test_critical_point_fit_recovers_known_law():
    T = np.linspace(0.70, 1.02, 9)
    ds, _ = make_sweep(temperatures=T, Ms=(1.0, 2.0), n_rep=8, law=LAW, noise=0.003,
                       slab=False, seed=3)
    t = A.coexistence_table(ds)
    fit = A.estimate_critical_point(t, M=1.0)
    assert fit.success, fit.message
    assert fit.M == 1.0
    assert abs(fit.T_c - LAW["Tc"]) < 3 * fit.T_c_err
    assert abs(fit.rho_c - LAW["rhoc"]) < 3 * fit.rho_c_err
    assert 0 < fit.T_c_err < 0.02 and 0 < fit.rho_c_err < 0.01
    # not simply the exact van der Waals value
    assert fit.T_c_exact == pytest.approx(TC_EXACT)
    assert abs(fit.T_c - TC_EXACT) > 5 * fit.T_c_err
    assert fit.beta == 0.5 and not fit.beta_free
    # pooled over M
    pooled = A.estimate_critical_point(t)
    assert pooled.M is None and pooled.n_points == 2 * len(T)
    assert abs(pooled.T_c - LAW["Tc"]) < 3 * pooled.T_c_err
    fits = A.critical_point_fits(t)
    assert [f.M for f in fits] == [1.0, 2.0, None]
    d = pooled.to_dict()
    assert d["M"] == "all" and "T_c_err" in d


def test_critical_point_free_beta():
    law = dict(LAW, beta=0.38)
    T = np.linspace(0.75, 1.03, 10)
    ds, _ = make_sweep(temperatures=T, Ms=(1.0,), n_rep=10, law=law, noise=0.002,
                       slab=False, seed=5)
    t = A.coexistence_table(ds)
    fit = A.estimate_critical_point(t, fit_beta=True, form="leading")
    assert fit.success and fit.beta_free
    assert abs(fit.beta - 0.38) < 3 * fit.beta_err
    assert abs(fit.T_c - 1.05) < 3 * fit.T_c_err
    assert abs(fit.rho_c - 0.62) < 3 * fit.rho_c_err


def test_critical_point_too_few_points():
    ds, _ = make_sweep(temperatures=(0.8, 0.9), Ms=(1.0,), slab=False)
    fit = A.estimate_critical_point(A.coexistence_table(ds))
    assert not fit.success and "temperatures" in fit.message


# ----------------------------------------------------------------------------------------
# histograms
# ----------------------------------------------------------------------------------------

def test_mean_histogram_normalised_and_peaks():
    ds, truth = make_sweep(temperatures=(0.8, 1.0), Ms=(1.0, 2.0), pending=[(1, 1)])
    h = A.mean_histogram(ds)
    hm = h.density_histogram_mean
    assert hm.dims == ("temperature", "M", "density_bin")
    norm = (hm * h.density_bin_width).sum("density_bin")
    np.testing.assert_allclose(norm.values[np.isfinite(hm.values).all(-1)], 1.0, rtol=1e-10)
    assert np.isnan(hm.isel(temperature=1, M=1)).all()
    assert int(h.n_histograms.isel(temperature=1, M=1)) == 0
    pk = A.histogram_peaks(h)
    bw = float(h.density_bin_width[0])
    ok = np.isfinite(pk.rho_gas_peak.values)
    exp_g = np.broadcast_to(truth["rho_gas"][:, None], ok.shape)
    exp_l = np.broadcast_to(truth["rho_liquid"][:, None], ok.shape)
    assert np.all(abs(pk.rho_gas_peak.values[ok] - exp_g[ok]) <= bw)
    assert np.all(abs(pk.rho_liquid_peak.values[ok] - exp_l[ok]) <= bw)
    assert float(h.density_floor) == 0.01


# ----------------------------------------------------------------------------------------
# interface
# ----------------------------------------------------------------------------------------

def test_interface_exponent_and_square_gradient():
    p_true = 0.42
    ds, truth = make_sweep(temperatures=(0.8, 0.9, 1.0), Ms=(0.5, 1, 2, 4, 8), n_rep=8,
                           width_exponent=p_true, width_noise=0.02, seed=11)
    it = A.interface_table(ds)
    assert it is not None
    w = truth["w_draw"]
    np.testing.assert_allclose(it.interface_width.values, np.nanmean(w, -1), rtol=1e-12)
    np.testing.assert_allclose(it.interface_width_se.values,
                               np.nanstd(w, -1, ddof=1) / np.sqrt(8), rtol=1e-10)
    p, pe = it.width_exponent.values, it.width_exponent_err.values
    assert np.all(pe > 0) and np.all(pe < 0.05)
    assert np.all(abs(p - p_true) < 3.5 * pe)
    pp = it.attrs["width_exponent_pooled"]
    ppe = it.attrs["width_exponent_pooled_err"]
    assert abs(pp - p_true) < 3 * ppe and ppe < abs(p_true - 0.5)  # resolves p != 1/2
    assert it.attrs["width_exponent_theory"] == 0.5
    # the synthetic gamma is the square-gradient value with 1 % noise
    np.testing.assert_allclose(it.surface_tension_ratio.values, 1.0, atol=0.02)


def test_interface_absent_returns_none():
    ds, _ = make_sweep(slab=False)
    assert A.interface_table(ds) is None


# ----------------------------------------------------------------------------------------
# partial and dask-backed sweeps
# ----------------------------------------------------------------------------------------

def test_partial_sweep_reported(tmp_path):
    ds, _ = make_sweep(pending=[(3, 0), (3, 1), (2, 3)], unstable=[(0, 0, 1)])
    t = A.coexistence_table(ds)
    assert int(t.n_pending.sel(temperature=1.1, M=0.5)) == 6
    assert np.isnan(float(t.rho_liquid.sel(temperature=1.1, M=0.5)))
    assert np.isfinite(float(t.rho_liquid.sel(temperature=1.1, M=2.0)))
    paths = A.analyze(ds, tmp_path / "rep", figures=False)
    rep = open(paths["report_md"]).read()
    assert "partial" in rep
    assert "| 1.1 | 0.5 | pending 6 |" in rep and "| 1 | 4 | pending 6 |" in rep
    assert "| 0.8 | 0.5 | ok 5, unstable 1 |" in rep


def test_all_pending_sweep(tmp_path):
    ds, _ = make_sweep(temperatures=(0.9, 1.0), Ms=(1.0,), pending=[(0, 0), (1, 0)])
    paths = A.analyze(ds, tmp_path)
    assert os.path.getsize(paths["phase_diagram_png"]) > 0
    assert "partial" in open(paths["report_md"]).read()


def _counting_scheduler(calls):
    def get(dsk, keys, **kw):
        calls.append(1)
        return dask.get(dsk, keys, **kw)
    return get


def test_dask_chunked_matches_in_memory(tmp_path):
    ds, _ = make_sweep(pending=[(3, 2)], unstable=[(1, 1, 1)])
    path = tmp_path / "sweep.nc"
    ds.to_netcdf(path)
    t_mem = A.coexistence_table(ds)
    i_mem = A.interface_table(ds)
    with xr.open_dataset(path, chunks={"temperature": 1, "replica": 2}) as dsk:
        assert dsk.rho_liquid.chunks is not None
        calls = []
        with dask.config.set(scheduler=_counting_scheduler(calls)):
            t_dask = A.coexistence_table(dsk)
        assert len(calls) == 1  # one pass over the data
        # inputs stay lazy, outputs are small numpy arrays
        assert dsk.rho_liquid.chunks is not None and not dsk.density_histogram.variable._in_memory
        for v in t_dask.variables.values():
            assert not isinstance(v.data, dask.array.Array)
        assert t_dask.nbytes < 20_000
        xr.testing.assert_allclose(t_mem, t_dask)
        i_dask = A.interface_table(dsk)
        xr.testing.assert_allclose(i_mem, i_dask)
        h_mem, h_dask = A.mean_histogram(ds), A.mean_histogram(dsk)
        xr.testing.assert_allclose(h_mem, h_dask)
        th_mem, th_dask = A.thermal_summary(ds), A.thermal_summary(dsk)
        xr.testing.assert_allclose(th_mem, th_dask)
        # the full analysis computes all reductions in one pass
        calls.clear()
        with dask.config.set(scheduler=_counting_scheduler(calls)):
            paths = A.analyze(dsk, tmp_path / "rep", figures=False)
        assert len(calls) <= 3
        assert os.path.exists(paths["report_md"])


def test_open_mfdataset_directory_and_script(tmp_path):
    ds, _ = make_sweep(temperatures=(0.8, 0.9, 1.0), Ms=(1.0, 2.0), pending=[(2, 0)])
    d = tmp_path / "sweep"
    d.mkdir()
    for i in range(ds.sizes["temperature"]):  # one file per point, (T=0.9, M=2) missing
        for j in range(ds.sizes["M"]):
            if (i, j) != (1, 1):
                ds.isel(temperature=[i], M=[j]).to_netcdf(d / f"point_{i:02d}_{j:02d}.nc")
    out = tmp_path / "report"
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, os.path.join(REPO, "analysis", "coexistence_curve.py"),
                        str(d), "--out", str(out), "--no-figures"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").exists() and (out / "coexistence.csv").exists()
    t_script = xr.open_dataset(out / "derived.nc")
    t_mem = A.coexistence_table(ds)
    exp = t_mem.rho_liquid.values.copy()
    exp[1, 1] = np.nan
    np.testing.assert_allclose(t_script.rho_liquid.values, exp)
    # the missing point and the pending one are both reported as pending
    assert int(t_script.n_pending[1, 1]) == 6 and int(t_script.n_pending[2, 0]) == 6
    assert int(t_script.n_pending.sum()) == 12
    t_script.close()
    rep = (out / "report.md").read_text()
    assert "| 0.9 | 2 | pending 6 |" in rep and "| 1 | 1 | pending 6 |" in rep


# ----------------------------------------------------------------------------------------
# analyze and figures
# ----------------------------------------------------------------------------------------

def test_analyze_writes_files(tmp_path):
    ds, _ = make_sweep(temperatures=(0.7, 0.8, 0.9, 1.0, 1.1), unstable=[(0, 1, 2)],
                       width_amp=(1.3, 1.5, 2.0, 2.5, 3.0))
    paths = A.analyze(ds, tmp_path / "out", fit_beta=True)
    for key in ("coexistence_csv", "critical_point_csv", "interface_csv", "interface_fit_csv",
                "thermal_csv", "derived_nc", "phase_diagram_png", "density_histograms_png",
                "interface_width_png", "surface_tension_png", "report_md"):
        assert key in paths, key
        assert os.path.getsize(paths[key]) > 0, key
    for key, p in paths.items():
        assert os.path.exists(p)
        if p.endswith(".png"):
            with open(p, "rb") as fh:
                assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
        if p.endswith(".csv"):
            with open(p, newline="") as fh:
                rows = list(csv.DictReader(fh))
            assert rows, key
    rows = list(csv.DictReader(open(paths["coexistence_csv"])))
    assert len(rows) == 5 * 4 and "rho_liquid_se" in rows[0] and "rho_liquid_err" in rows[0]
    cp = list(csv.DictReader(open(paths["critical_point_csv"])))
    assert {r["M"] for r in cp} >= {"all"} and len(cp) == 2 * (4 + 1)
    pooled = [r for r in cp if r["M"] == "all" and r["beta_free"] == "False"][0]
    # the synthetic data follow the exact binodal: T_c close to 32/27
    assert pooled["success"] == "True", pooled["message"]
    assert abs(float(pooled["T_c"]) - TC_EXACT) < 0.01
    rep = open(paths["report_md"]).read()
    for name in ("phase_diagram.png", "density_histograms.png", "interface_width.png",
                 "surface_tension.png"):
        assert f"]({name})" in rep
    assert "coexistence.csv" in rep and "| T |" in rep
    der = xr.open_dataset(paths["derived_nc"])
    assert {"rho_liquid", "density_histogram_mean", "interface_width", "width_exponent",
            "mean_temperature_tail"} <= set(der.data_vars)
    assert der.attrs["git_commit"] == "deadbeef"
    der.close()


def test_figures_return_figures(tmp_path):
    from matplotlib.figure import Figure

    ds, _ = make_sweep()
    t = A.coexistence_table(ds)
    fit = A.estimate_critical_point(t)
    fig = F.phase_diagram(t, fit=fit, path=tmp_path / "pd.png")
    assert isinstance(fig, Figure) and os.path.getsize(tmp_path / "pd.png") > 0
    fig = F.density_histograms(ds, path=tmp_path / "h.png", logy=True)
    assert isinstance(fig, Figure) and len(fig.axes) >= 4
    it = A.interface_table(ds)
    assert isinstance(F.interface_width(it, path=tmp_path / "w.png"), Figure)
    assert isinstance(F.surface_tension(it), Figure)


def test_analyze_bulk_scene_and_bytes_status(tmp_path):
    ds, _ = make_sweep(slab=False, unstable=[(0, 0, 0)])
    ds["status"] = ds["status"].astype("S13")  # char-array encodings decode to bytes
    t = A.coexistence_table(ds)
    assert int(t.n_unstable.sum()) == 1 and int(t.n_ok.sum()) == 4 * 4 * 6 - 1
    paths = A.analyze(ds, tmp_path, figures=False)
    assert "interface_csv" not in paths and "interface_width_png" not in paths
    assert "not a slab scene" in open(paths["report_md"]).read()


def test_field_tension_reported_beside_the_virial_tension():
    """A sweep with both tensions: each is averaged on its own, and the virial one's excess over
    square-gradient theory shows in its ratio while the field one's ratio stays near 1."""
    ds, truth = make_sweep(temperatures=(0.8,), Ms=(1, 8), n_rep=6, seed=4)
    field = ds["surface_tension"].copy()
    ds["surface_tension_field"] = field
    ds["surface_tension"] = 4.0 * field  # the non-local cohesive part, as measured in validation
    it = A.interface_table(ds)
    np.testing.assert_allclose(it.surface_tension_field.values,
                               field.mean("replica").values, rtol=1e-12)
    np.testing.assert_allclose(it.surface_tension_ratio.values, 4.0, atol=0.1)
    np.testing.assert_allclose(it.surface_tension_field_ratio.values, 1.0, atol=0.03)


def test_floor_limited_vapour_is_nan_with_its_flag_in_every_table_and_figure(tmp_path):
    """Vapour below VAPOUR_RESOLUTION x the floor at T = 0.8 and 0.9 (floor 0.1: limit 0.15):
    no vapour number there in the table, the CSV, derived.nc or the report, the count of
    floor-limited replicas instead; the liquid of the same replicas stays; the phase diagram
    draws the floor and marks the unresolved points in its legend."""
    ds, truth = make_sweep(temperatures=(0.8, 0.9, 1.0, 1.1), Ms=(1.0,), floor=0.1, slab=False)
    t = A.coexistence_table(ds)
    limited = truth["rho_gas"] < 0.15
    assert limited.tolist() == [True, True, False, False]
    assert np.all(np.isnan(t.rho_gas.values[limited])) and np.all(np.isfinite(t.rho_liquid.values))
    assert t.n_vapour_floor_limited.values[limited].tolist() == [[6], [6]]
    assert np.all(np.isnan(t.order_parameter.values[limited]))   # needs both phases
    paths = A.analyze(ds, tmp_path)
    rows = list(csv.DictReader(open(paths["coexistence_csv"])))
    assert [r["rho_gas"] == "" for r in rows] == [True, True, False, False]
    der = xr.open_dataset(paths["derived_nc"])
    assert int(der.n_vapour_floor_limited.sum()) == 12
    der.close()
    rep = open(paths["report_md"]).read()
    assert "| 0.8 | 1 | ok 6 | floor_limited 6 |" in rep
    assert "not resolved" in open(paths["summary_txt"]).read()
    fig = F.phase_diagram(t)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any(lab.startswith("density floor") for lab in labels)
    assert any(lab.startswith("open: vapour not resolved")
               and " ".join(lab.split()).endswith(" 2 (T, M) points") for lab in labels)
    # the fit needs both phases at 5 temperatures: refused, drawn as text, not as a point
    fit = A.estimate_critical_point(t)
    assert not fit.success
    fig = F.phase_diagram(t, refused=fit.message)
    assert any("refused" in txt.get_text() for txt in fig.axes[0].texts)


def test_replica_and_time_errors_are_both_reported_and_the_larger_is_quoted():
    """One replica per point: no spread over replicas (NaN), the quoted error is the one from
    the replica's own time blocks; with many replicas of tiny time errors, the spread rules."""
    ds, _ = make_sweep(temperatures=(0.8,), Ms=(1.0,), n_rep=1, time_error=0.002, slab=False)
    t = A.coexistence_table(ds)
    assert np.isnan(t.rho_liquid_se.item())
    assert t.rho_liquid_se_time.item() == pytest.approx(0.002)
    assert t.rho_liquid_err.item() == pytest.approx(0.002)
    ds, _ = make_sweep(temperatures=(0.8,), Ms=(1.0,), n_rep=8, noise=0.01, time_error=1e-5,
                       slab=False)
    t = A.coexistence_table(ds)
    assert t.rho_liquid_err.item() == pytest.approx(t.rho_liquid_se.item())
    assert t.rho_liquid_se_time.item() == pytest.approx(1e-5 / np.sqrt(8))


# ----------------------------------------------------------------------------------------
# what the figures say (issue 14)
# ----------------------------------------------------------------------------------------

def _words(unit_attrs: dict) -> set[str]:
    """The words of a variable's reduced_units ("mass / length^d" -> {"mass", "length"})."""
    import re

    return {w.lower() for w in re.findall(r"[a-zA-Z]{2,}", unit_attrs["reduced_units"])} - {"b"}


def _label_words(label: str) -> str:
    return label.replace("$", "").replace("{", "").replace("}", "").lower()


def test_every_axis_names_its_quantity_in_the_files_reduced_units():
    """Each axis of the four analysis figures is labelled, in no undefined unit, with its
    dimension as the data's own ``reduced_units`` say it; all text is readable."""
    ds, _ = make_sweep()
    t = A.coexistence_table(ds)
    it = A.interface_table(ds)
    figs = {"phase": F.phase_diagram(t, fit=A.estimate_critical_point(t)),
            "hist": F.density_histograms(ds), "width": F.interface_width(it),
            "tension": F.surface_tension(it)}
    for fig in figs.values():
        for ax in assert_readable_figure(fig):
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert "reduced units" in label, label
    ax = figs["phase"].axes[0]
    y, x = _label_words(ax.get_ylabel()), _label_words(ax.get_xlabel())
    assert y.startswith("temperature") and all(w in y for w in _words(ds.temperature.attrs))
    assert "density" in x and all(w in x for w in _words(ds.rho_liquid.attrs if "reduced_units"
                                                         in ds.rho_liquid.attrs else U.DENSITY))
    ax = figs["width"].axes[0]
    assert all(w in _label_words(ax.get_ylabel()) for w in _words(U.LENGTH))


def test_phase_diagram_legend_follows_the_drawing_and_fill_says_what_is_a_result():
    """Legend: the exact binodal, spinodal and critical point first, then one entry per M in
    the table's order, then what is not a result. Filled markers are exactly the trusted
    densities of the table; open markers sit at the temperatures without a trusted vapour
    (floor-limited at T = 0.8, 0.9) or liquid (every replica of T = 1.0, M = 2 unstable)."""
    from matplotlib.colors import to_rgba

    Ms = (0.5, 2.0)
    ds, truth = make_sweep(temperatures=(0.8, 0.9, 1.0, 1.1), Ms=Ms, floor=0.1, slab=False,
                           unstable=[(2, 1, r) for r in range(6)])
    t = A.coexistence_table(ds)
    ax = F.phase_diagram(t).axes[0]
    texts = legend_texts(ax.get_legend())
    assert [s.split(" (")[0].split(":")[0] for s in texts[:3]] == [
        "exact binodal", "exact spinodal", "exact critical point"]
    data = [i for i, s in enumerate(texts) if s.startswith("M = ")]
    assert [float(texts[i].split(":")[0][len("M = "):]) for i in data] == list(Ms)
    assert data == list(range(data[0], data[0] + len(Ms)))              # together
    not_results = [i for i, s in enumerate(texts) if s.startswith("open")]
    assert len(not_results) == 2 and min(not_results) > max(data)
    assert any("floor" in s for s in texts[max(data):])

    points = []
    for c in ax.containers:                        # the results, with their error bars
        line = c.lines[0]
        assert to_rgba(line.get_markerfacecolor()) == to_rgba(line.get_color())   # filled
        points += list(zip(*(np.round(v, 12) for v in line.get_data())))
    trusted = [(round(float(v), 12), round(float(T), 12)) for ph in ("liquid", "gas")
               for T, row in zip(t.temperature.values, t[f"rho_{ph}"].values)
               for v in row if np.isfinite(v)]
    assert sorted(points) == sorted(trusted)
    open_T = sorted(float(T) for line in ax.lines if line.get_marker() not in ("None", "")
                    and line.get_markerfacecolor() == "none" for T in line.get_ydata())
    assert open_T == [0.8, 0.9, 1.0]
    assert truth["rho_gas"][:2].max() < 0.15 < truth["rho_gas"][2:].min()   # the premise


@pytest.mark.parametrize("amp, pending", [((1.5, 2.0, 2.5, 3.0), [(3, 3)]),
                                          ((3.0, 2.5, 2.0, 1.5), [])])
def test_width_legend_lists_the_temperatures_as_their_points_lie_top_to_bottom(amp, pending):
    """w = amp(T) M^(1/2): the widest series is on top; its temperature is listed first,
    also when it misses its largest M (pending)."""
    T = (0.8, 0.9, 1.0, 1.1)
    ds, _ = make_sweep(temperatures=T, width_amp=amp, pending=pending)
    fig = F.interface_width(A.interface_table(ds))
    shown = [float(s.split(":")[0][len("T = "):]) for s in legend_texts(fig.axes[0].get_legend())
             if s.startswith("T = ")]
    assert shown == [T[i] for i in np.argsort(amp)[::-1]]


def test_histogram_legend_and_tension_markers():
    """Histograms: one legend, the temperatures in their order, then the exact coexistence
    densities and the floor. Tension: measured filled, the square-gradient prediction open."""
    ds, _ = make_sweep()
    fig = F.density_histograms(ds)
    (legend,) = fig.legends
    texts = legend_texts(legend)
    assert texts[:4] == [f"T = {T:g}" for T in ds.temperature.values]
    assert any(s.startswith("exact coexistence") for s in texts[4:])
    assert any("floor" in s for s in texts[4:])
    ax = F.surface_tension(A.interface_table(ds)).axes[0]
    for c in ax.containers:
        mfc = c.lines[0].get_markerfacecolor()
        assert (mfc == "none") == c.get_label().endswith("predicted"), c.get_label()
    assert {c.get_label().rsplit(", ", 1)[1] for c in ax.containers} == {"measured", "predicted"}


def test_critical_point_fit_reads_back_from_its_row():
    ds, _ = make_sweep()
    t = A.coexistence_table(ds)
    for fit in (A.estimate_critical_point(t), A.estimate_critical_point(t.isel(temperature=[0]))):
        back = A.CriticalPointFit.from_dict({k: str(v) for k, v in fit.to_dict().items()})
        for k, v in fit.to_dict().items():
            got = back.to_dict()[k]
            assert got == v or (isinstance(v, float) and np.isnan(v) and np.isnan(got)), k


def test_figures_redrawn_from_the_csv_tables_are_the_same(tmp_path):
    """`redraw_figures` from a report's CSV tables alone draws the phase diagram, the width
    and the tension figures pixel for pixel as `analyze` drew them from the sweep."""
    from PIL import Image

    ds, _ = make_sweep(temperatures=(0.7, 0.8, 0.9, 1.0, 1.1), floor=0.05,
                       width_amp=(1.3, 1.5, 2.0, 2.5, 3.0))
    paths = A.analyze(ds, tmp_path / "a")
    again = tmp_path / "b"
    again.mkdir()
    for name in ("coexistence.csv", "critical_point.csv", "interface.csv", "interface_fit.csv"):
        (again / name).write_bytes(open(paths[name.replace(".", "_")], "rb").read())
    redrawn = redraw_figures(again)
    assert set(redrawn) == {"phase_diagram_png", "interface_width_png", "surface_tension_png"}
    for key, path in redrawn.items():
        a = np.asarray(Image.open(paths[key]).convert("RGB"))
        b = np.asarray(Image.open(path).convert("RGB"))
        assert a.shape == b.shape and (a == b).all(), key
    products = read_tables(again)
    assert products.hist is None and float(products.table.density_floor) == 0.05


def test_width_legend_keys_only_the_lines_drawn():
    """One M: no power law and no sqrt(M) line can be fitted, so none is in the legend."""
    ds, _ = make_sweep(Ms=(1.0,))
    texts = legend_texts(F.interface_width(A.interface_table(ds)).axes[0].get_legend())
    assert all(s.startswith("T = ") for s in texts) and len(texts) == ds.sizes["temperature"]
    ds, _ = make_sweep()
    texts = legend_texts(F.interface_width(A.interface_table(ds)).axes[0].get_legend())
    assert sum(not s.startswith("T = ") for s in texts) == 2


def test_a_two_point_width_exponent_is_refused_with_its_reason():
    """Two M values fix c and p of w = c M^p exactly, with no degree of freedom for an
    uncertainty: the exponent is NaN, the status says why, and the figure draws no fit line
    (the sqrt(M) theory line, one amplitude, is still drawn). Three M values are fitted."""
    ds, _ = make_sweep(Ms=(1.0, 8.0), n_rep=8)
    it = A.interface_table(ds)
    assert np.all(np.isnan(it.width_exponent.values))
    assert np.all(np.isnan(it.width_amplitude.values))
    assert np.all(np.isfinite(it.width_amplitude_sqrt.values))
    assert all(s.startswith("refused: the power law needs widths at >= 3 M, has 2 (M = 1, 8)")
               for s in it.width_fit_status.values)
    texts = legend_texts(F.interface_width(it).axes[0].get_legend())
    assert not any("fit" in s for s in texts) and any("theory" in s for s in texts)
    # the pooled exponent (one p, an amplitude per temperature) has a degree of freedom from
    # two temperatures of 2 M each, and is still fitted
    assert ds.sizes["temperature"] >= 2 and np.isfinite(it.attrs["width_exponent_pooled_err"])
    assert abs(it.attrs["width_exponent_pooled"] - 0.5) < 4 * it.attrs["width_exponent_pooled_err"]
    with pytest.raises(ValueError, match="min_points: got 2"):
        A.fit_interface_width(it, min_points=2)
    ds, _ = make_sweep(Ms=(1.0, 4.0, 8.0), n_rep=8)
    it = A.interface_table(ds)
    assert np.all(np.isfinite(it.width_exponent_err.values))
    assert list(it.width_fit_status.values) == ["ok"] * ds.sizes["temperature"]
