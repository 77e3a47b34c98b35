"""``warpvdw consolidate DIR --out FILE`` (warpvdw.sweep.consolidate): every batch of a sweep in
one CF-1.8 netCDF file that reopens to the dataset open_sweep gives, with the sweep's global
attributes and the per-batch provenance; one-line errors (exit 2) for what cannot be done.
The tiny quench sweep of conftest (4 batches: M = 0 and M > 0 compile different effects)."""

import errno
import json
import os

import netCDF4
import numpy as np
import pytest
import xarray as xr

import warpvdw.scenes.runner
from warpvdw import sweep as sw
from warpvdw.analysis.report import analyze
from warpvdw.cli import main
from warpvdw.schema import open_dataset
from conftest import fail_batch_at, TINY_SWEEP, cf_check


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """(sweep file, a finished directory)."""
    d = tmp_path_factory.mktemp("consolidate")
    path = d / "tiny.yaml"
    path.write_text(TINY_SWEEP)
    assert sw.run_sweep(path, d / "out", progress=False).ok
    return path, d / "out"


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def batch_attrs(out) -> dict[str, dict]:
    """batch id -> the global attributes of its file, read with netCDF4 directly."""
    found = {}
    for f in sorted((out / "batches").glob("*.nc")):
        with netCDF4.Dataset(f) as nc:
            found[f.stem] = {k: nc.getncattr(k) for k in nc.ncattrs()}
    return found


def test_consolidated_file_reopens_to_open_sweep(swept, tmp_path, capsys):
    _, out = swept
    target = tmp_path / "sub" / "all.nc"
    code, stdout, _ = run_cli(["consolidate", str(out), "--out", str(target)], capsys)
    assert code == 0 and str(target) in stdout
    want = sw.open_sweep(out).load()
    with open_dataset(target) as got:
        got = got.load()
    xr.testing.assert_equal(got.drop_dims("batch"), want)
    # the sweep's attributes, not the first file's
    files = batch_attrs(out)
    for key in ("sweep_hash", "sweep_file_text", "batches_total", "batches_finished", "complete",
                "scene", "Conventions"):
        assert got.attrs[key] == want.attrs[key], key
    assert got.attrs["start_time"] == min(a["start_time"] for a in files.values())
    assert got.attrs["end_time"] == max(a["end_time"] for a in files.values())
    assert len({a["effects"] for a in files.values()}) == 2      # M = 0 and M > 0 differ ...
    assert "effects" not in got.attrs and "batch_id" not in got.attrs
    # ... so they are kept per batch, with every batch's own times and configuration
    manifest_ids = [b["id"] for b in json.loads((out / "manifest.json").read_text())["batches"]]
    assert list(got.batch.values) == manifest_ids
    for bid in manifest_ids:
        row = got.sel(batch=bid)
        assert str(row.batch_state.values) == "finished"
        for key in ("effects", "start_time", "config"):
            assert str(row["batch_" + key].values) == files[bid][key], (bid, key)
        assert float(row.batch_seconds_sampling) == pytest.approx(files[bid]["seconds_sampling"])
        assert int(row.batch_replica_stop) == files[bid]["replica_stop"]
    assert set(np.unique(got.batch_id.values)) == set(manifest_ids)   # the points name it


def test_consolidated_file_passes_cf_and_analyses_the_same(swept, tmp_path):
    _, out = swept
    target = tmp_path / "all.nc"
    sw.consolidate_sweep(out, target)
    passed, problems = cf_check(target, tmp_path)
    assert passed and not problems, problems
    analyze(sw.open_sweep(out), tmp_path / "from_dir", figures=False)
    with open_dataset(target, chunks={}) as ds:
        analyze(ds, tmp_path / "from_file", figures=False)
    for table in ("coexistence.csv", "thermal.csv", "critical_point.csv"):
        assert (tmp_path / "from_file" / table).read_text() == \
            (tmp_path / "from_dir" / table).read_text(), table


def test_partial_sweep_and_a_failed_batch(tmp_path, monkeypatch):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY_SWEEP)
    fail_batch_at(monkeypatch, 0.9, 1.0)   # "simulated device failure"
    assert not sw.run_sweep(path, tmp_path / "out", progress=False).ok
    sw.consolidate_sweep(tmp_path / "out", tmp_path / "part.nc")
    with open_dataset(tmp_path / "part.nc") as got:
        got = got.load()
    xr.testing.assert_equal(got.drop_dims("batch"), sw.open_sweep(tmp_path / "out").load())
    assert got.attrs["complete"] == 0 and got.attrs["batches_failed"] == 1
    blk = got.sel(temperature=0.9, M=1.0)
    assert (blk.status.values == "pending").all() and np.isnan(blk.rho_liquid_peak.values).all()
    failed = got.batch_state.values == "failed"
    assert failed.sum() == 1
    assert str(got.batch_reason.values[failed][0]) == "RuntimeError: simulated device failure"
    assert str(got.batch_config.values[failed][0]) == ""         # no file, no provenance
    assert np.isnan(got.batch_seconds_sampling.values[failed]).all()


def test_bad_input_is_one_line_and_exit_2(swept, tmp_path, capsys, monkeypatch):
    _, out = swept
    target = tmp_path / "x.nc"
    cases = [
        (["consolidate", str(tmp_path / "missing"), "--out", str(target)], "no sweep here"),
        (["consolidate", str(tmp_path), "--out", str(target)], "no sweep here"),
        (["consolidate", str(out), "--out", str(tmp_path)], "is a directory"),
        (["consolidate", str(out), "--out", str(out / "batches" / "all.nc")], "batches/"),
        (["consolidate", str(out), "--out", "/proc/version"], "--out:"),   # exists, unwritable
        (["consolidate", str(out), "--out", "/proc/warpvdw-test/all.nc"], "--out:"),
    ]
    for args, needle in cases:
        code, _, err = run_cli(args, capsys)
        assert code == 2 and err.startswith("error: ") and needle in err, (args, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not target.exists() and not list((out / "batches").glob("all.nc"))

    # a sweep none of whose batches finished
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY_SWEEP)

    def broken(*a, **kw):
        raise RuntimeError("simulated device failure")

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", broken)
    sw.run_sweep(path, tmp_path / "none", progress=False)
    new_dir = tmp_path / "new" / "x.nc"
    code, _, err = run_cli(["consolidate", str(tmp_path / "none"), "--out", str(new_dir)], capsys)
    assert code == 2 and "no batch has finished" in err
    assert not (tmp_path / "new").exists()                  # nothing created


def test_a_failing_write_keeps_the_earlier_file(swept, tmp_path, capsys, monkeypatch):
    """Disk full (simulated) while the file is written: the earlier file under the name is
    untouched, no temporary file is left, and the error is one line."""
    _, out = swept
    target = tmp_path / "all.nc"
    sw.consolidate_sweep(out, target)
    before = target.read_bytes()

    def full(self, path, *a, **kw):
        with open(path, "wb") as f:
            f.write(b"CDF\x01 partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(xr.Dataset, "to_netcdf", full)
    code, _, err = run_cli(["consolidate", str(out), "--out", str(target)], capsys)
    assert code == 2 and "No space left on device" in err and "Traceback" not in err
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["all.nc"]
