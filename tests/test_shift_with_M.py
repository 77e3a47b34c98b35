"""warpvdw.analysis.shift_with_M: whether M moves the bulk densities beyond their errors, and
the pooled critical-point fit refused where it does."""

import numpy as np
import pytest
import xarray as xr
from scipy.stats import ttest_ind_from_stats

from warpvdw.analysis import coexistence_table, critical_point_fits
from warpvdw.analysis.shift_with_M import SIGNIFICANCE, beyond_errors, shift_with_M
from warpvdw.eos import VanDerWaals

T3 = [0.8, 0.9, 1.0]


def table(liquid, gas, err=0.001, n_liquid=4, n_gas=4, T=T3, Ms=(0.0, 1.0)):
    """A coexistence table with the columns shift_with_M reads: arrays (T, M) or scalars."""
    def col(v):
        return xr.DataArray(np.broadcast_to(np.asarray(v, float), (len(T), len(Ms))).copy(),
                            dims=("temperature", "M"), coords={"temperature": T, "M": list(Ms)})

    return xr.Dataset(dict(rho_liquid=col(liquid), rho_liquid_err=col(err), n_ok=col(n_liquid),
                           rho_gas=col(gas), rho_gas_err=col(err),
                           n_vapour_resolved=col(n_gas)))


def test_p_value_is_welchs_test_of_the_two_means():
    """Against scipy's Welch test from the summary statistics (std = se sqrt(n))."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        means = 1.0 + 0.01 * rng.standard_normal(2)
        se = 0.002 + 0.004 * rng.random(2)
        n = rng.integers(2, 9, 2)
        t = table([[means[0], means[1]]] * 3, 0.2, err=[[se[0], se[1]]] * 3,
                  n_liquid=[[n[0], n[1]]] * 3)
        s = shift_with_M(t).sel(M=1.0, temperature=0.9)
        ref = ttest_ind_from_stats(means[1], se[1] * np.sqrt(n[1]), n[1],
                                   means[0], se[0] * np.sqrt(n[0]), n[0], equal_var=False)
        assert float(s.rho_liquid_shift_p_value) == pytest.approx(ref.pvalue, rel=1e-9)
        assert float(s.rho_liquid_shift) == pytest.approx(means[1] - means[0], rel=1e-12)
        assert float(s.rho_liquid_shift_err) == pytest.approx(np.hypot(*se), rel=1e-12)


def test_paired_p_value_is_scipys_related_samples_test():
    """From a sweep dataset the replicas pair across M (same start): scipy's ttest_rel on the
    pairs where both are results, while the replicas' own time errors are small."""
    from scipy.stats import ttest_rel

    ds = _sweep(0.002, n_rep=5, noise=0.004, seed=2)
    ds["rho_liquid_err"][:] = 1e-6
    ds["status"][2, 1, 4] = "unstable"          # replica 4 at T[2], M = 1: not a pair
    s = shift_with_M(ds)
    assert s.attrs["test"].startswith("paired")
    for iT in (0, 2):
        x0 = ds.rho_liquid.isel(temperature=iT, M=0).values
        x1 = ds.rho_liquid.isel(temperature=iT, M=1).values
        keep = ds.status.isel(temperature=iT, M=1).values == "ok"
        ref = ttest_rel(x1[keep], x0[keep])
        r = s.isel(temperature=iT).sel(M=1.0)
        assert float(r.rho_liquid_shift) == pytest.approx(np.mean(x1[keep] - x0[keep]), rel=1e-12)
        assert float(r.rho_liquid_shift_p_value) == pytest.approx(ref.pvalue, rel=1e-9)


def test_pairing_sees_a_shift_that_a_spread_of_starts_hides():
    """Each start moves both M alike by up to +-1 %; M moves the liquid by 0.1 %. The paired
    test finds it at every T, the unpaired one (from the table) at none."""
    ds = _sweep(0.0015, n_rep=4, noise=0.0002, seed=5)
    start = 0.012 * np.random.default_rng(9).standard_normal(ds.sizes["replica"])
    ds["rho_liquid"] = ds["rho_liquid"] + xr.DataArray(start, dims="replica")
    paired = shift_with_M(ds)
    unpaired = shift_with_M(coexistence_table(ds))
    assert set(paired["rho_liquid_shift_verdict"].sel(M=1.0).values) == {"beyond_errors"}
    assert set(unpaired["rho_liquid_shift_verdict"].sel(M=1.0).values) == {"within_errors"}
    assert unpaired.attrs["test"].startswith("Welch")


def test_verdicts_say_why_a_shift_is_or_is_not_tested():
    liquid = [[1.40, 1.41], [1.30, 1.3003], [1.20, 1.20]]     # 10 errors, 0.3, 0
    gas = [[np.nan, 0.10], [0.12, 0.12], [0.20, 0.19]]
    t = table(liquid, gas, n_liquid=[[4, 4], [4, 4], [1, 4]], n_gas=[[0, 4], [4, 4], [4, 4]])
    s = shift_with_M(t)
    v = {ph: list(s[f"rho_{ph}_shift_verdict"].sel(M=1.0).values) for ph in ("liquid", "gas")}
    assert v["liquid"] == ["beyond_errors", "within_errors", "too_few_replicas"]
    assert v["gas"] == ["not_resolved", "within_errors", "beyond_errors"]
    assert set(s["rho_liquid_shift_verdict"].sel(M=0.0).values) == {"reference"}
    # one replica: the shift is a measured difference, but untested
    one = s.sel(M=1.0, temperature=1.0)
    assert float(one.rho_liquid_shift) == 0.0 and np.isnan(float(one.rho_liquid_shift_p_value))
    assert np.isnan(float(s.sel(M=1.0, temperature=0.8).rho_gas_shift))
    assert float(s.sel(M=1.0, temperature=1.0).rho_gas_shift_rel) == pytest.approx(-0.05)
    assert np.all(np.isnan(s["rho_liquid_shift"].sel(M=0.0)))
    assert beyond_errors(s) == [(1.0, "liquid", [0.8]), (1.0, "vapour", [1.0])]
    assert shift_with_M(t.isel(M=[0])) is None


def test_family_wise_needs_bonferronis_level():
    """A shift at p ~ 0.01 is beyond point by point but not over 6 tests (0.05 / 6 = 0.0083)."""
    # Welch with n = 4 each and equal errors: nu = 6; t = 3.71 gives p ~ 0.01
    liquid = [[1.4, 1.4 + 3.71 * np.hypot(0.001, 0.001)], [1.3, 1.3], [1.2, 1.2]]
    s = shift_with_M(table(liquid, [[0.1, 0.1]] * 3))
    p = float(s.sel(M=1.0, temperature=0.8).rho_liquid_shift_p_value)
    assert SIGNIFICANCE / 6 < p < SIGNIFICANCE
    assert beyond_errors(s) == [(1.0, "liquid", [0.8])]
    assert beyond_errors(s, family_wise=True) == []


def _sweep(shift_liquid, n_rep=6, noise=0.006, seed=4):
    """A synthetic sweep over the exact binodal at M = 0 and 1, the liquid at M = 1 moved."""
    T = np.linspace(0.5, 1.15, 11)
    c = VanDerWaals().coexistence(T)
    rng = np.random.default_rng(seed)
    shape = (len(T), 2, n_rep)
    rl = c.rho_liquid[:, None, None] + noise * rng.standard_normal(shape)
    rl[:, 1] += shift_liquid
    rg = c.rho_gas[:, None, None] + noise * rng.standard_normal(shape)
    dims = ("temperature", "M", "replica")
    ok = np.full(shape, "ok")
    return xr.Dataset({"rho_liquid": (dims, rl), "rho_gas": (dims, rg),
                       "rho_liquid_err": (dims, np.full(shape, noise / 3)),
                       "rho_gas_err": (dims, np.full(shape, noise / 3)),
                       "status": (dims, ok), "vapour_status": (dims, ok)},
                      coords={"temperature": T, "M": [0.0, 1.0], "replica": np.arange(n_rep)})


def test_pooled_critical_fit_is_refused_where_M_moves_the_liquid():
    """Same law at both M: the pooled fit stands. The liquid at M = 1 moved by 0.03 (~8 of its
    errors): each M's own fit stands, the pooled one is refused, naming the phase and M."""
    fits = critical_point_fits(coexistence_table(_sweep(0.0)))
    assert [f.M for f in fits] == [0.0, 1.0, None] and all(f.success for f in fits), \
        [f.message for f in fits]
    fits = critical_point_fits(coexistence_table(_sweep(0.03)))
    assert fits[0].success and fits[1].success
    pooled = fits[2]
    assert not pooled.success and np.isnan(pooled.T_c)
    assert "pooling the M" in pooled.message and "M = 1 the liquid at T = 0.5, 0.565" in pooled.message
    assert "vapour" not in pooled.message


def test_analyze_writes_the_table_and_says_it_in_the_summary_and_report(tmp_path):
    from warpvdw.analysis import analyze

    paths = analyze(_sweep(0.03), tmp_path / "report", figures=False)
    import pandas as pd

    df = pd.read_csv(paths["shift_with_M_csv"]).set_index(["temperature", "M"])
    assert set(df.loc[(slice(None), 1.0), "rho_liquid_shift_verdict"]) == {"beyond_errors"}
    assert df.loc[(slice(None), 1.0), "rho_liquid_shift"].to_numpy() == pytest.approx(0.03, abs=0.01)
    summary = open(paths["summary_txt"]).read()
    assert "the liquid beyond its errors at 11 of 11 tested T" in summary
    assert "family-wise over the 22 tested points" in summary and "M = 1 moves the liquid" in summary
    assert "## Does M move the bulk densities?" in open(paths["report_md"]).read()
    # one M: no table, no line
    one = analyze(_sweep(0.0).isel(M=[0]), tmp_path / "one", figures=False)
    assert "shift_with_M_csv" not in one and "against M" not in open(one["summary_txt"]).read()


def test_joined_shift_pairs_two_sweeps_as_one_and_refuses_what_does_not_pair(tmp_path, capsys):
    """benchmarks/coexistence/joined_shift.py (`pair_sweeps`): M = 0 of one sweep against M = 1
    of another gives the table of the one sweep holding both; a sweep whose M, replicas or
    temperatures do not pair gets one line naming what, exit 2."""
    import pandas as pd
    from conftest import TINY_SWEEP, load_script

    from warpvdw import open_sweep
    from warpvdw.sweep import run_sweep

    def sweep(name, text):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        run_sweep(path, tmp_path / name, progress=False)
        return str(tmp_path / name)

    both = sweep("both", TINY_SWEEP)
    zero = sweep("zero", TINY_SWEEP.replace("M: [0.0, 1.0]", "M: [0.0]"))
    one = sweep("one", TINY_SWEEP.replace("M: [0.0, 1.0]", "M: [1.0]"))
    fewer = sweep("fewer", TINY_SWEEP.replace("M: [0.0, 1.0]", "M: [1.0]")
                       .replace("replicas: 3", "replicas: 2"))
    hotter = sweep("hotter", TINY_SWEEP.replace("M: [0.0, 1.0]", "M: [1.0]")
                        .replace("temperatures: [0.7, 0.9]", "temperatures: [0.7, 1.0]"))
    script = load_script("benchmarks/coexistence/joined_shift.py")
    out = tmp_path / "joined.csv"
    assert script.main([zero, one, "--out", str(out)]) == 0
    joined = pd.read_csv(out)
    with open_sweep(both) as ds:
        expected = shift_with_M(ds.load()).to_dataframe().reset_index()
    pd.testing.assert_frame_equal(joined, expected[joined.columns], check_dtype=False)
    capsys.readouterr()
    for args, words in (([zero, both], "M = 0 is in both sweeps"),
                        ([zero, fewer], "the replicas do not pair"),
                        ([zero, hotter], "allowed: the same temperatures")):
        assert script.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err


def test_join_tables_gives_welchs_test_of_two_reports_and_refuses_what_does_not_join(
        tmp_path, capsys):
    """benchmarks/coexistence/joined_shift.py --unpaired (`join_tables`): M = 0 of one report's
    coexistence table against M = 1 of another's gives Welch's test of the two tables' means
    (scipy's, from the summary statistics); a table holding the reference M too, or other
    temperatures, or without a column it needs, gets one line naming what, exit 2."""
    import pandas as pd
    from conftest import load_script

    def report(name, M, liquid, gas, err, n, T=(0.8,)):
        d = tmp_path / name
        d.mkdir()
        rows = dict(temperature=list(T), M=[M] * len(T), rho_liquid=liquid, rho_liquid_err=err,
                    n_ok=n, rho_gas=gas, rho_gas_err=err, n_vapour_resolved=n)
        pd.DataFrame(rows).to_csv(d / "coexistence.csv", index=False)
        pd.DataFrame(columns=["M"]).to_csv(d / "critical_point.csv", index=False)
        return str(d)

    zero = report("zero", 0.0, 1.45431, 0.07324, 0.00011, 2)
    one = report("one", 1.0, 1.45300, 0.07200, 0.00020, 3)
    script = load_script("benchmarks/coexistence/joined_shift.py")
    out = tmp_path / "joined.csv"
    assert script.main(["--unpaired", zero, one, "--out", str(out)]) == 0
    row = pd.read_csv(out).set_index("M").loc[1.0]
    for name, x0, x1 in (("rho_liquid", 1.45431, 1.45300), ("rho_gas", 0.07324, 0.07200)):
        ref = ttest_ind_from_stats(x1, 0.00020 * np.sqrt(3), 3, x0, 0.00011 * np.sqrt(2), 2,
                                   equal_var=False)
        assert row[name + "_shift"] == pytest.approx(x1 - x0, rel=1e-9)
        assert row[name + "_shift_err"] == pytest.approx(np.hypot(0.00011, 0.00020), rel=1e-9)
        assert row[name + "_shift_p_value"] == pytest.approx(ref.pvalue, rel=1e-9)
        assert row[name + "_shift_verdict"] == ("beyond_errors" if ref.pvalue < SIGNIFICANCE
                                                else "within_errors")
    capsys.readouterr()
    also_zero = report("also_zero", 0.0, 1.4530, 0.0720, 0.0002, 3)
    hotter = report("hotter", 1.0, 1.4530, 0.0720, 0.0002, 3, T=(0.9,))
    no_errors = report("no_errors", 1.0, 1.4530, 0.0720, 0.0002, 3)
    pd.read_csv(f"{no_errors}/coexistence.csv").drop(columns="rho_gas_err").to_csv(
        f"{no_errors}/coexistence.csv", index=False)
    no_M = report("no_M", 1.0, 1.4530, 0.0720, 0.0002, 3)
    pd.read_csv(f"{no_M}/coexistence.csv").drop(columns="M").to_csv(
        f"{no_M}/coexistence.csv", index=False)
    for args, words in (([zero, also_zero], "M = 0 is in both tables"),
                        ([zero, hotter], "allowed: the same temperatures"),
                        ([zero, no_errors], "other table: no rho_gas_err"),
                        ([no_M, one], "coexistence.csv: no column M")):
        assert script.main(["--unpaired", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err
