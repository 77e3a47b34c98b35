"""The netCDF files the package leaves are CF-1.8 by the IOOS compliance-checker (offline): a
sweep's batch files and analyze's derived.nc (the consolidated file: tests/test_consolidate.py),
the file of ``warpvdw scene`` and those of ``warpvdw verify``. The CF form (integer verdict
flags, the time axis as ``sample_time``, string axes as labels) reads back to the schema's form,
and files written before it (string verdicts, a ``time`` axis) read the same.

Two small real sweeps on Warp's CPU device: sweeps/quick.yaml shrunk to 20 steps (a slab:
profiles over x_bin, phase_samples over phase_quantity) and the tests' tiny quench sweep
(M = 0 and M > 0 batches, domain sizes over time); scenes and validation cases of 20 steps."""

import shutil
from pathlib import Path

import dask.array as da
import netCDF4
import numpy as np
import pytest
import xarray as xr
import yaml
from conftest import TINY_SWEEP, cf_check

import warpvdw.scenes.runner
from warpvdw import sweep as sw
from warpvdw.analysis.report import analyze
from warpvdw.cli import main
from warpvdw.io import write_dataset_atomic
from warpvdw.schema import FILE_TIME, decode_dataset, encode_dataset, open_dataset
from warpvdw.studies import validation

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """{"slab": DIR, "quench": DIR}: each sweep run and analysed into DIR/report."""
    d = tmp_path_factory.mktemp("cf")
    spec = yaml.safe_load((REPO / "sweeps" / "quick.yaml").read_text())
    spec.update(equilibration_steps=10, steps=20, sample_every=10, device="cpu")
    texts = {"slab": yaml.safe_dump(spec), "quench": TINY_SWEEP}
    out = {}
    for name, text in texts.items():
        (d / f"{name}.yaml").write_text(text)
        summary = sw.run_sweep(d / f"{name}.yaml", d / name, progress=False)
        assert summary.ok
        analyze(sw.open_sweep(d / name), d / name / "report", figures=False)
        out[name] = d / name
    return out


@pytest.mark.parametrize("name", ["slab", "quench"])
def test_batch_files_pass_cf_1_8(sweeps, name, tmp_path):
    files = sorted((sweeps[name] / "batches").glob("*.nc"))
    assert len(files) == {"slab": 1, "quench": 4}[name]
    for f in files:
        passed, problems = cf_check(f, tmp_path)
        assert passed and not problems, (f.name, problems)


@pytest.mark.parametrize("name", ["slab", "quench"])
def test_derived_nc_passes_cf_1_8(sweeps, name, tmp_path):
    path = sweeps[name] / "report" / "derived.nc"
    passed, problems = cf_check(path, tmp_path)
    assert passed and not problems, problems
    with xr.open_dataset(path) as der:
        assert der.attrs["Conventions"] == "CF-1.8" and "warpvdw analyze" in der.attrs["history"]
        # the interface table's variables keep their names and units in derived.nc
        if name == "slab":
            assert der.interface_width.attrs["long_name"]
            assert der.interface_width.attrs["reduced_units"] == "length"


def test_the_check_fails_on_the_layout_before_cf(sweeps, tmp_path):
    """The same batch written as the schema holds it in memory (string verdicts, a ``time``
    axis, a string axis) by plain xarray fails the check: the test above has teeth."""
    f = min((sweeps["slab"] / "batches").glob("*.nc"))
    plain = tmp_path / "plain.nc"
    with open_dataset(f) as ds:
        ds.load().to_netcdf(plain)
    passed, problems = cf_check(plain, tmp_path)
    text = "\n".join(problems)
    assert not passed
    assert "status does not define either flag_masks or flag_values" in text
    assert "Coordinate variable 'time' should have standard_name='time'" in text
    assert "must not have the _FillValue attribute" in text


def test_file_layout_decodes_to_the_schema(sweeps):
    """In the file: int8 verdict codes whose own flag_meanings name the verdicts open_sweep
    gives, the time axis as sample_time, no 64-bit integers, no fill value on a coordinate."""
    out = sweeps["quench"]
    ds = sw.open_sweep(out).load()
    for f in sorted((out / "batches").glob("*.nc")):
        with xr.open_dataset(f) as raw:
            assert "time" not in raw.dims and raw.sizes[FILE_TIME] == ds.sizes["time"]
            np.testing.assert_array_equal(raw[FILE_TIME].values, ds.time.values)
            for name in ("status", "vapour_status"):
                codes = raw[name]
                assert codes.dtype == np.int8
                meanings = codes.attrs["flag_meanings"].split()
                assert list(codes.attrs["flag_values"]) == list(range(len(meanings)))
                names = np.asarray(meanings, dtype=object)[codes.values]
                expect = ds[name].sel(temperature=raw.temperature, M=raw.M, replica=raw.replica)
                np.testing.assert_array_equal(names, expect.values)
            assert all(v.dtype.itemsize <= 4 for v in raw.variables.values() if v.dtype.kind in "iu")
        with netCDF4.Dataset(f) as nc:
            for coord in ("temperature", "M", "replica", "density_bin", FILE_TIME,
                          "density_bin_bounds"):
                assert "_FillValue" not in nc[coord].ncattrs(), coord
    with xr.open_dataset(min((sweeps["slab"] / "batches").glob("*.nc"))) as raw:
        assert "phase_quantity" not in raw.variables          # a string axis: CF labels
        assert list(raw["phase_quantity_name"].values)[:2] == ["separated", "rho_liquid"]
    with open_dataset(min((sweeps["slab"] / "batches").glob("*.nc"))) as back:
        assert list(back.phase_quantity.values)[:2] == ["separated", "rho_liquid"]
        assert back.phase_samples.dims[-2:] == ("time", "phase_quantity")


def test_encoding_is_lazy_and_reversible(sweeps):
    ds = sw.open_sweep(sweeps["quench"])
    enc = encode_dataset(ds)
    assert isinstance(enc.status.data, da.Array)      # nothing computed to encode
    back = decode_dataset(enc).load()
    xr.testing.assert_equal(back, ds.load())
    bad = ds.load()
    bad["status"].values[0, 0, 0] = "maybe"
    with pytest.raises(ValueError, match="status: 'maybe' is not one of"):
        encode_dataset(bad)


def test_files_written_before_the_cf_layout_read_the_same(sweeps, tmp_path):
    """A sweep directory whose batch files have the earlier layout (string verdicts, a
    ``time`` axis, a string phase_quantity axis): open_sweep, the index and analyze give what
    they give for the CF files."""
    new = sweeps["slab"]
    old = tmp_path / "old"
    shutil.copytree(new, old, ignore=shutil.ignore_patterns("report", "index.csv"))
    for f in (old / "batches").glob("*.nc"):
        with open_dataset(f) as ds:
            ds = ds.load()
        f.unlink()
        ds.to_netcdf(f)                                  # plain xarray: the earlier layout
        with xr.open_dataset(f) as raw:
            assert "time" in raw.dims and raw.status.dtype.kind in "OU"
    xr.testing.assert_equal(sw.open_sweep(old).load(), sw.open_sweep(new).load())
    analyze(sw.open_sweep(old), old / "report", figures=False)
    for table in ("coexistence.csv", "thermal.csv", "interface.csv"):
        assert (old / "report" / table).read_text() == (new / "report" / table).read_text()
    assert sw.run_sweep(old / "sweep.yaml", old, progress=False).skipped   # nothing to redo
    assert (old / "index.csv").read_text() == (new / "index.csv").read_text()


#: 20 production steps, 2 samples: enough for every variable of a scene's file.
SHORT = ["--set", "equilibration_steps=10", "--set", "steps=20", "--set", "sample_every=10"]


def _keep_datasets(monkeypatch, module) -> list:
    """Make ``module.run_scene`` record the datasets it returns (the in-memory form)."""
    real, kept = module.run_scene, []

    def run_scene(*args, **kw):
        kept.append(real(*args, **kw))
        return kept[-1]

    monkeypatch.setattr(module, "run_scene", run_scene)
    return kept


def _assert_cf_form_reads_back(path, ds, tmp_path):
    """``path`` passes CF-1.8, holds the CF form (int8 verdict flags, ``sample_time``) and
    reads back (`open_dataset`) as ``ds``."""
    passed, problems = cf_check(path, tmp_path)
    assert passed and not problems, (path.name, problems)
    with xr.open_dataset(path) as raw:
        assert raw.status.dtype == np.int8 and raw.vapour_status.dtype == np.int8
        assert "time" not in raw.variables and raw.sizes[FILE_TIME] == ds.sizes["time"]
    with open_dataset(path) as back:
        back = back.load()
    assert back.status.values.tolist() == ds.status.values.astype(str).tolist()
    xr.testing.assert_equal(back, ds)


@pytest.mark.parametrize("name, settings", [("quench", ["--set", "n_particles=120"]),
                                            ("slab", [])])
def test_scene_file_passes_cf_1_8_and_reads_back(name, settings, tmp_path, monkeypatch):
    """`warpvdw scene NAME --out DIR` writes DIR/NAME.nc in the CF form; `open_dataset` gives
    the dataset `run_scene` returned; the same dataset written in the earlier layout (string
    verdicts, ``time``) reads the same."""
    kept = _keep_datasets(monkeypatch, warpvdw.scenes.runner)
    out = tmp_path / name
    assert main(["scene", name, *SHORT, *settings, "--replicas", "2", "--device", "cpu",
                 "--out", str(out), "--quiet"]) == 0
    (ds,) = kept
    assert ds.status.dtype.kind in "OU" and "time" in ds.dims      # the in-memory form
    _assert_cf_form_reads_back(out / f"{name}.nc", ds, tmp_path)
    old = write_dataset_atomic(ds, tmp_path / "old.nc")
    with xr.open_dataset(old) as raw:
        assert raw.status.dtype.kind in "OU" and "time" in raw.dims
    with open_dataset(old) as back:
        xr.testing.assert_equal(back.load(), ds)


def test_verify_files_pass_cf_1_8_and_read_back(tmp_path, monkeypatch):
    """`warpvdw verify --out DIR` writes each case's dataset (a slab, the widths slab over
    three M, a droplet) in the CF form, reading back as the case's dataset; the cases are
    `validation.cases(quick=True)` cut to 20 steps (the full --quick takes about a minute)."""
    quick = validation.cases(quick=True)
    tiny = {k: dict(c, params=c["params"].replace(equilibration_steps=10, steps=20,
                                                  sample_every=10)) for k, c in quick.items()}
    monkeypatch.setattr(validation, "cases", lambda quick=False: tiny)
    kept = _keep_datasets(monkeypatch, validation)
    only = ["slab", "widths", min(k for k in tiny if k.startswith("droplet"))]
    out = tmp_path / "verify"
    code = main(["verify", "--out", str(out), "--quick", "--device", "cpu",
                 "--only", ",".join(only)])
    assert code in (0, 1)                 # 1: 20 steps do not pass the physics checks
    assert len(kept) == len(only)
    for name, ds in zip(only, kept):
        _assert_cf_form_reads_back(out / f"{name}.nc", ds, tmp_path)
