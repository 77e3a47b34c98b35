"""Sweep orchestration (warpvdw.sweep): tiling, batch files, resume after a kill, failures,
refusal of another sweep's directory, the Dask path, open_sweep and the CLI.

Tiny systems on Warp's CPU device: 64 particles per replica in a 10.3 x 10.3 box (>= 2H),
20 production steps; every batch takes a fraction of a second once the kernels are cached."""

import collections
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import warpvdw.scenes.runner
import warpvdw.sweep.run
from warpvdw import sweep as sw
from warpvdw.cli import main
from warpvdw.problems import ConfigError
from warpvdw.sweep.config import parse_sweep
from conftest import fail_batch_at, faulty_workers, TINY_SWEEP, assert_index_matches, load_script

REPO = Path(__file__).resolve().parents[1]

TINY = TINY_SWEEP


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def load_all(out) -> xr.Dataset:
    with sw.open_sweep(out) as ds:
        return ds.load()


def assert_same_results(a, b):
    """Every variable and coordinate equal (NaN == NaN); attributes (times) may differ."""
    xr.testing.assert_equal(load_all(a), load_all(b))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of TINY (4 batches): (sweep file, directory, summary)."""
    d = tmp_path_factory.mktemp("reference")
    path = write(d / "tiny.yaml", TINY)
    summary = sw.run_sweep(path, d / "out", progress=False)
    return path, d / "out", summary


@pytest.fixture
def counting(monkeypatch):
    """Wraps run_scene; records the temperatures / Ms / seeds of every batch it runs."""
    calls = []
    real = warpvdw.scenes.runner.run_scene

    def fake(scene, params, temperatures=None, gradient_coefficients=None, **kw):
        calls.append((tuple(temperatures), tuple(gradient_coefficients), params.seed))
        return real(scene, params, temperatures=temperatures,
                    gradient_coefficients=gradient_coefficients, **kw)

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", fake)
    return calls


# ----------------------------------------------------------------------------- tiling

@pytest.mark.parametrize("batch_size", [1, 2, 3, 4, 5, 8, 13, 100])
def test_tiling_covers_grid_once(batch_size):
    cfg = parse_sweep(TINY.replace("temperatures: [0.7, 0.9]", "temperatures: [0.6, 0.7, 0.8, 0.9, 1.0]")
                      .replace("M: [0.0, 1.0]", "M: [0.0, 0.5, 1.0, 2.0]").replace("replicas: 3", "replicas: 4"))
    specs = sw.plan_batches(cfg, batch_size)
    seen = collections.Counter()
    for s in specs:
        assert s.n_points <= batch_size
        # M = 0 (capillary off) never shares a batch with M > 0
        assert all(m == 0 for m in s.Ms) or all(m > 0 for m in s.Ms)
        assert ("capillary" in s.effects) == (s.Ms[0] > 0)
        for T in s.temperatures:
            for M in s.Ms:
                for r in range(s.replica_start, s.replica_stop):
                    seen[(T, M, r)] += 1
    grid = {(T, M, r) for T in cfg.temperatures for M in cfg.Ms for r in range(cfg.replicas)}
    assert set(seen) == grid and set(seen.values()) == {1}
    assert len({s.batch_id for s in specs}) == len(specs)
    # blocks are contiguous hyper-rectangles of the sorted axes
    for s in specs:
        i = cfg.temperatures.index(s.temperatures[0])
        assert cfg.temperatures[i:i + len(s.temperatures)] == s.temperatures
    # ids depend on the content only
    again = parse_sweep(TINY.replace("temperatures: [0.7, 0.9]", "temperatures: [1.0, 0.9, 0.8, 0.7, 0.6]")
                        .replace("M: [0.0, 1.0]", "M: [2.0, 1.0, 0.5, 0.0]").replace("replicas: 3", "replicas: 4")
                        + "# comment\n")
    assert [s.batch_id for s in sw.plan_batches(again, batch_size)] == [s.batch_id for s in specs]


def test_tiling_shapes():
    cfg = parse_sweep(TINY.replace("replicas: 3", "replicas: 10"))
    specs = sw.plan_batches(cfg, 4)  # 10 replicas > 4: replica blocks 0-3, 4-7, 8-9
    assert sorted({(s.replica_start, s.replica_stop) for s in specs}) == [(0, 4), (4, 8), (8, 10)]
    assert len(specs) == 2 * 2 * 3
    cfg = parse_sweep(TINY.replace("[0.7, 0.9]", "[0.6, 0.7, 0.8, 0.9, 1.0]"))
    specs = sw.plan_batches(cfg, 64)  # everything of one effect set in one batch
    assert len(specs) == 2 and {len(s.temperatures) for s in specs} == {5}
    steps30 = parse_sweep(TINY.replace("steps: 20", "steps: 30"))
    assert {s.batch_id for s in sw.plan_batches(steps30, 4)}.isdisjoint(
        s.batch_id for s in sw.plan_batches(parse_sweep(TINY), 4))
    assert sw.default_batch_size(cfg.params, "cpu") == sw.CPU_BATCH_REPLICAS
    assert sw.default_batch_size(cfg.params, "cuda:0", free_memory=80 * 2**30) == \
        sw.GPU_TARGET_PARTICLES // 64
    # memory-capped: at most half the free memory, the neighbour list included
    from warpvdw.sweep.resources import device_bytes_per_particle
    per_replica = device_bytes_per_particle(cfg.params) * 64
    assert device_bytes_per_particle(cfg.params) > 1024 + 4 * 50    # the list is counted
    assert sw.default_batch_size(cfg.params, "cuda:0", free_memory=2**20) == \
        (2**19) // per_replica
    # fine particles on a big card: the batch's neighbour list stays within its 32-bit index
    from warpvdw.engine.neighbour_list import MAX_ENTRIES
    from warpvdw.scenes.parameters import SceneParameters
    from warpvdw.sweep.resources import list_entries_per_particle
    fine = SceneParameters(n_particles=8266, mass=0.25, h=3.0, H=6.0)
    size = sw.default_batch_size(fine, "cuda:0", free_memory=140 * 2**30)
    entries = size * 8266 * list_entries_per_particle(fine)
    assert size < sw.GPU_TARGET_PARTICLES // 8266 and MAX_ENTRIES - 8266 * 1200 < entries <= MAX_ENTRIES


# ----------------------------------------------------------------------------- run, files, resume

def test_run_writes_batches_and_manifest(reference, counting):
    path, out, summary = reference
    assert summary.ok and len(summary.ran) == 4 and not summary.skipped and summary.n_batches == 4
    assert "4 run now" in summary.report()
    manifest = json.loads((out / "manifest.json").read_text())
    assert (out / "sweep.yaml").read_text() == TINY
    cfg = parse_sweep(TINY)
    assert manifest["sweep_hash"] == cfg.sweep_hash and manifest["batch_size"] == 4
    points = collections.Counter()
    for b in manifest["batches"]:
        f = out / b["file"]
        assert sw.is_complete(f, b["id"], cfg.sweep_hash)
        with xr.open_dataset(f) as ds:
            assert ds.attrs["complete"] == 1 and ds.attrs["batch_id"] == b["id"]
            assert ds.attrs["config_hash"] == b["id"]
            assert ds.attrs["sweep_file_text"] == TINY
            assert ds.attrs["sweep_file_sha256"] == cfg.text_sha256
            for key in ("warpvdw_version", "git_commit", "warp_version", "device", "config"):
                assert ds.attrs[key]
            assert list(ds.replica.values) == list(range(*b["replica"]))
            assert (ds.seed.values == ds.replica.values[None, None, :]).all()  # seed 0 + replica
        for T in b["temperature"]:
            for M in b["M"]:
                for r in range(*b["replica"]):
                    points[(T, M, r)] += 1
    assert len(points) == 12 and set(points.values()) == {1}
    # a rerun finds everything done and runs nothing
    again = sw.run_sweep(path, out, progress=False)
    assert counting == [] and again.ok and len(again.skipped) == 4 and not again.ran


def test_open_sweep_full_grid(reference):
    _, out, _ = reference
    ds = sw.open_sweep(out)
    import dask.array as da

    assert isinstance(ds.density_histogram.data, da.Array)  # lazy
    assert isinstance(ds.status.data, da.Array)
    assert dict(ds.sizes)["temperature"] == 2 and ds.sizes["M"] == 2 and ds.sizes["replica"] == 3
    assert list(ds.temperature.values) == [0.7, 0.9] and list(ds.M.values) == [0.0, 1.0]
    assert ds.density_histogram.dims == ("temperature", "M", "replica", "density_bin")
    assert ds.temperature.attrs["long_name"] and ds.rho_liquid.attrs["units"]
    assert ds.attrs["complete"] == 1 and ds.attrs["batches_finished"] == 4
    st = ds.status.values
    assert set(st.ravel()) <= {"ok", "not_separated", "unstable"}
    assert (ds.seed.values == np.arange(3)[None, None, :]).all()
    assert len(set(ds.batch_id.values.ravel())) == 4


def test_resume_after_interrupt(reference, tmp_path, counting, monkeypatch):
    path, ref_out, _ = reference
    out = tmp_path / "out"
    real = warpvdw.scenes.runner.run_scene
    inner = []

    def dies_on_third(*a, **kw):  # a kill (Ctrl-C) while the third batch runs
        inner.append(1)
        if len(inner) == 3:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(path, out, progress=False)
    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", real)
    manifest = json.loads((out / "manifest.json").read_text())
    ids = [b["id"] for b in manifest["batches"]]
    done = [i for i in ids if sw.is_complete(sw.batch_path(out, i), i)]
    todo = [i for i in ids if i not in done]
    assert done == ids[:2] and len(todo) == 2
    # leftovers a kill can leave: a temporary file; and a damaged file under a final name
    stray = out / "batches" / f".{todo[0]}.nc.abc123.tmp"
    stray.write_bytes(b"CDF\x01 partial")
    first = sw.batch_path(out, done[0]).read_bytes()
    sw.batch_path(out, todo[1]).write_bytes(first[: len(first) // 2])
    assert not sw.is_complete(sw.batch_path(out, todo[1]), todo[1])
    text, complete = sw.sweep_status(out)
    assert not complete and "2 finished, 0 failed, 2 pending" in text and "temporary file" in text

    # a partial sweep opens: pending points NaN with status "pending"
    part = sw.open_sweep(out).load()
    assert part.attrs["complete"] == 0 and part.attrs["batches_finished"] == 2
    pend = part.status.values == "pending"
    assert pend.sum() == 6 and np.isnan(part.rho_liquid.values[pend]).all()
    assert np.isnan(part.density_histogram.values[pend]).all()
    assert (part.seed.values == np.arange(3)[None, None, :]).all()
    ref = load_all(ref_out)
    done_mask = ~pend
    for name in ("rho_liquid", "status", "seed", "density_histogram", "total_energy"):
        np.testing.assert_array_equal(part[name].values[done_mask], ref[name].values[done_mask])

    # resume: only the two missing batches run; the result equals an uninterrupted run
    summary = sw.run_sweep(path, out, progress=False)
    assert summary.ok and sorted(summary.ran) == sorted(todo) and sorted(summary.skipped) == sorted(done)
    assert len(counting) == 4  # 2 before the kill, 2 on resume
    assert {(c[0][0], c[1][0]) for c in counting[2:]} == {
        (b["temperature"][0], b["M"][0]) for b in manifest["batches"] if b["id"] in todo}
    assert not stray.exists()
    assert_same_results(out, ref_out)


def test_kill_during_write_leaves_no_finished_looking_file(reference, tmp_path):
    """SIGKILL while the second batch file is being written: the first batch survives, the
    second is pending (only its temporary file exists), and a rerun completes the sweep."""
    path, ref_out, _ = reference
    out = tmp_path / "out"
    marker = tmp_path / "writing"
    script = textwrap.dedent(f"""
        import os, time, pathlib
        import warpvdw.sweep as sw
        real = os.replace
        seen = []
        def replace(src, dst):
            if str(dst).endswith(".nc"):
                seen.append(dst)
                if len(seen) == 2:
                    pathlib.Path({str(marker)!r}).write_text(str(src))
                    time.sleep(600)
            return real(src, dst)
        os.replace = replace
        sw.run_sweep({str(path)!r}, {str(out)!r}, progress=False)
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the subprocess never reached the second write"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    tmp_file = Path(marker.read_text())
    assert tmp_file.exists() and tmp_file.name.endswith(".tmp")
    finals = sorted((out / "batches").glob("*.nc"))
    assert len(finals) == 1  # the batch being written is not under its final name
    manifest = json.loads((out / "manifest.json").read_text())
    assert finals[0].stem == manifest["batches"][0]["id"]
    text, complete = sw.sweep_status(out)
    assert not complete and "1 finished" in text and "3 pending" in text
    summary = sw.run_sweep(path, out, progress=False)
    assert summary.ok and len(summary.ran) == 3 and len(summary.skipped) == 1
    assert not tmp_file.exists()
    assert_same_results(out, ref_out)


def test_failing_batch_others_finish(tmp_path, monkeypatch, capsys):
    path = write(tmp_path / "tiny.yaml", TINY)
    out = tmp_path / "out"
    restore = fail_batch_at(monkeypatch, 0.9, 1.0)   # "simulated device failure"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 1
    report = capsys.readouterr().out
    assert "3 run now" in report and "1 failed" in report and "simulated device failure" in report
    assert "NOT ok" in report
    failures = list((out / "failures").glob("*.json"))
    assert len(failures) == 1
    info = json.loads(failures[0].read_text())
    assert "RuntimeError: simulated device failure" in info["reason"]
    assert "Traceback" in info["traceback"] and info["batch"]["temperature"] == [0.9]
    bad_id = failures[0].stem
    assert len(list((out / "batches").glob("*.nc"))) == 3

    assert main(["status", str(out)]) == 1
    status = capsys.readouterr().out
    assert f"failed  {bad_id}" in status and "3 finished, 1 failed, 0 pending" in status

    ds = sw.open_sweep(out).load()  # the failed block reads as pending
    blk = ds.sel(temperature=0.9, M=1.0)
    assert (blk.status.values == "pending").all()
    assert all(r.startswith("batch failed: RuntimeError") for r in blk.failure_reason.values)
    assert (ds.status.values != "pending").sum() == 9

    restore()  # fixed: the rerun retries it only
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert "1 run now, 3 already done, 0 failed" in capsys.readouterr().out
    assert not list((out / "failures").glob("*.json"))
    assert main(["status", str(out)]) == 0


def test_unstable_replicas_in_summary(tmp_path, monkeypatch):
    path = write(tmp_path / "one.yaml", TINY.replace("[0.7, 0.9]", "[0.8]").replace("[0.0, 1.0]", "[1.0]")
                 .replace("replicas: 3", "replicas: 2"))
    real = warpvdw.scenes.runner.run_scene

    def one_unstable(*a, **kw):
        ds = real(*a, **kw)
        ds["status"][0, 0, 1] = "unstable"
        ds["failure_step"][0, 0, 1] = 7
        ds["failure_reason"][0, 0, 1] = "rho b >= 1"
        return ds

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", one_unstable)
    summary = sw.run_sweep(path, tmp_path / "out", progress=False)
    assert not summary.ok and not summary.failed
    assert summary.unstable == [{"temperature": 0.8, "M": 1.0, "replica": 1, "failure_step": 7,
                                 "failure_reason": "rho b >= 1", "batch_id": summary.ran[0]}]
    assert "T=0.8 M=1 replica=1 step 7: rho b >= 1" in summary.report()


def test_refuses_another_sweep(reference, tmp_path, capsys):
    path, ref_out, _ = reference
    out = tmp_path / "copy"
    shutil.copytree(ref_out, out)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    other = write(tmp_path / "other.yaml", TINY.replace("steps: 20", "steps: 30"))
    with pytest.raises(ConfigError) as info:
        sw.run_sweep(other, out, progress=False)
    msg = str(info.value)
    assert "holds sweep" in msg and "scene.steps: 20 -> 30" in msg and "Nothing was overwritten" in msg
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2
    assert "holds sweep" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    # without the manifest, the batch files still identify the other sweep
    (out / "manifest.json").unlink()
    with pytest.raises(ConfigError, match="holds batches of sweep"):
        sw.run_sweep(other, out, progress=False)


def test_dask_local_cluster(reference, tmp_path, monkeypatch):
    """On an existing scheduler, with one batch that raises on its first try and one whose
    worker dies under it: both are tried again (cluster.retries, the scheduler's
    allowed-failures) and the sweep equals the uninterrupted one."""
    import dask

    distributed = pytest.importorskip("distributed")
    path, ref_out, _ = reference
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    preload = faulty_workers(tmp_path, raise_at=(0.9, 1.0), die_at=(0.7, 0.0))
    with dask.config.set({"distributed.worker.preload": [preload]}), \
            distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                     dashboard_address=None) as cluster:
        summary = sw.run_sweep(path, tmp_path / "out", scheduler=cluster.scheduler_address,
                               progress=False)
    assert (tmp_path / "raise").exists() and (tmp_path / "die").exists()   # both faults struck
    assert summary.ok and len(summary.ran) == 4, summary.report()
    assert not (tmp_path / "out" / "failures").exists() or \
        not any((tmp_path / "out" / "failures").iterdir())
    assert_same_results(tmp_path / "out", ref_out)
    df = assert_index_matches(tmp_path / "out")     # the client kept the index as tasks ended
    assert (df.batch_state == "finished").all()


@pytest.mark.parametrize("temps,Ms,replicas,workers,expect_batches", [
    ([0.6, 0.65, 0.7], [1.0], 2, 2, 2),          # sweeps/quick.yaml: 3 T x 1 replica a core
    ([0.6, 0.7], [1.0], 3, 3, 6),                # 2 points a core: 3 replicas a T won't split
    ([0.6, 0.7, 0.8, 0.9], [0.0, 1.0], 4, 2, 2),  # one batch per compiled effect set
    ([0.6, 0.7, 0.8, 0.9], [1.0], 4, 4, 4),
])
def test_cpu_tiling_gives_every_worker_the_same_work(temps, Ms, replicas, workers,
                                                     expect_batches):
    """The tiling cut for W single-threaded workers finishes in ceil(points / W) replica-runs
    a worker, the best any tiling can do, and with no more batches than that needs."""
    from warpvdw.sweep.plan import cpu_batch_size, plan_batches

    text = TINY.replace("batch_size: 4\n", "").replace("temperatures: [0.7, 0.9]",
                                                       f"temperatures: {temps}")
    text = text.replace("M: [0.0, 1.0]", f"M: {Ms}").replace("replicas: 3",
                                                           f"replicas: {replicas}")
    cfg = parse_sweep(text)
    specs = plan_batches(cfg, cpu_batch_size(cfg, workers))
    sizes = [s.n_points for s in specs]
    n_points = len(temps) * len(Ms) * replicas
    assert sum(sizes) == n_points
    rounds = -(-len(sizes) // workers)
    assert rounds * max(sizes) == -(-n_points // workers)
    assert len(specs) == expect_batches


@pytest.mark.parametrize("fork", [True, False])
def test_local_cpu_workers_are_forked_with_warpvdw_loaded(fork):
    """CPU workers are forked from the running process (its modules loaded: no fresh
    interpreter's imports before the first batch); GPU workers are spawned."""
    import warpvdw.engine.batch  # noqa: F401  (loaded here, so a forked worker has it)
    from warpvdw.sweep.config import Cluster

    where = warpvdw.sweep.run._Where(requested="cpu", scheduler=None, workers=2,
                                     cluster=Cluster(), gpu_resource="GPU")
    with warpvdw.sweep.run._dask_client(where, None, fork=fork) as client:
        loaded = client.run(lambda: "warpvdw.engine.batch" in sys.modules)
    assert len(loaded) == 2 and set(loaded.values()) == {fork}


def test_cpu_runs_use_every_core_by_default(tmp_path, monkeypatch, capsys, dashboard_port_taken):
    """`warpvdw run` on the CPU: one worker process per core (2 here, whatever the machine),
    a tiling cut for them, and the same numbers as a run in turn. Its local cluster does not
    warn when the default dashboard port is taken (a second sweep on the machine)."""
    monkeypatch.setattr(warpvdw.sweep.run, "usable_cores", lambda: 2)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    path = write(tmp_path / "tiny.yaml", TINY.replace("batch_size: 4\n", ""))
    assert main(["run", str(path), "--out", str(tmp_path / "auto"), "--quiet"]) == 0
    report, err = capsys.readouterr()
    assert "already in use" not in err, err
    assert "2 batches at a time, one worker process per CPU core" in report
    manifest = json.loads((tmp_path / "auto" / "manifest.json").read_text())
    assert len(manifest["batches"]) == 2        # M = 0 and M = 1: one batch a core
    assert main(["run", str(path), "--out", str(tmp_path / "serial"), "--quiet",
                 "--workers", "1"]) == 0
    report = capsys.readouterr().out
    assert "worker process" not in report
    assert json.loads((tmp_path / "serial" / "manifest.json").read_text())["batch_size"] == 64
    assert_same_results(tmp_path / "auto", tmp_path / "serial")


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_bad_workers_is_one_line_naming_the_flag(value, tmp_path, capsys):
    path = write(tmp_path / "tiny.yaml", TINY)
    with pytest.raises(SystemExit) as exc:
        main(["run", str(path), "--out", str(tmp_path / "o"), "--workers", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--workers" in err and "allowed: an integer >= 1 or auto" in err
    assert not (tmp_path / "o").exists()


def test_quick_yaml_like_run_via_cli(tmp_path, capsys):
    """sweeps/quick.yaml, shrunk to test size: the opened dataset has the grid it asked for."""
    spec = yaml.safe_load((REPO / "sweeps" / "quick.yaml").read_text())
    spec.update(equilibration_steps=10, steps=20, sample_every=10)   # the geometry as shipped
    path = write(tmp_path / "quick_small.yaml", yaml.safe_dump(spec))
    out = tmp_path / "q"
    assert main(["run", str(path), "--out", str(out), "--device", "cpu", "--quiet"]) == 0
    assert "result: ok" in capsys.readouterr().out
    assert main(["status", str(out)]) == 0
    assert "complete" in capsys.readouterr().out
    ds = sw.open_sweep(out)
    assert list(ds.temperature.values) == sorted(spec["temperatures"])
    assert list(ds.M.values) == sorted(spec["M"])
    assert list(ds.replica.values) == list(range(spec["replicas"]))
    assert not (ds.status.values == "pending").any()
    assert ds.attrs["sweep_file_text"] == path.read_text()


def test_status_and_open_of_empty_directory(tmp_path):
    text, complete = sw.sweep_status(tmp_path)
    assert not complete and "no sweep here" in text
    with pytest.raises(FileNotFoundError):
        sw.open_sweep(tmp_path)


def test_auto_time_step_is_resolved_once_and_recorded_as_auto(tmp_path):
    """``dt: auto`` in a sweep file: every batch runs at the one step resolved for the grid,
    and its file says the step came from the automatic rule (not "fixed")."""
    text = TINY.replace("batch_size: 4", "batch_size: 2\ndt: auto").replace("replicas: 3", "replicas: 1")
    path = write(tmp_path / "auto.yaml", text)
    cfg = sw.resolve_time_step(sw.load_sweep(path))
    assert isinstance(cfg.params.dt, float) and cfg.params.dt > 0
    summary = sw.run_sweep(path, tmp_path / "out", progress=False)
    assert summary.ok
    files = sorted((tmp_path / "out" / "batches").glob("*.nc"))
    assert len(files) == 2
    for f in files:
        with xr.open_dataset(f) as ds:
            assert float(ds["dt"]) == pytest.approx(cfg.params.dt, rel=1e-12)
            assert ds.attrs["dt_rule"].startswith("auto, resolved once for the sweep grid: dt = ")
            assert ds.attrs["dt_limiting_effect"] == cfg.dt_limiting_effect != ""


def test_dry_run_prints_the_plan_the_run_then_follows(tmp_path, capsys):
    """--dry-run: the batches, particles, memory and an estimated time; nothing written; the
    run that follows makes exactly the batches the plan listed."""
    path = write(tmp_path / "tiny.yaml", TINY)
    out = tmp_path / "out"
    assert main(["run", str(path), "--dry-run", "--workers", "1"]) == 0
    plan = capsys.readouterr().out
    assert "estimated wall time" in plan and "device GiB" in plan and "64 a replica" in plan
    assert not out.exists()
    assert main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    capsys.readouterr()
    ids = [b["id"] for b in json.loads((out / "manifest.json").read_text())["batches"]]
    assert len(ids) == 4 and all(f"  {i} " in plan for i in ids)


def test_set_overrides_sweep_keys_and_names_bad_ones(tmp_path, capsys):
    path = write(tmp_path / "tiny.yaml", TINY)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1",
                 "--set", "steps=40", "--set", "temperatures=[0.8]", "--set",
                 "scene.n_particles=80"]) == 0
    capsys.readouterr()
    ds = sw.open_sweep(out)
    assert list(ds.temperature.values) == [0.8]
    assert ds.sizes["time"] == 40 // 10 + 1
    assert yaml.safe_load((out / "sweep.yaml").read_text())["scene"]["n_particles"] == 80
    for setting, words in (("bogus=1", "--set bogus: not a sweep key; allowed: description"),
                           ("scene.mass=-1", "scene.mass"),
                           ("steps.x=1", "--set steps.x: not a sweep key")):
        code = main(["run", str(path), "--out", str(tmp_path / "bad"), "--set", setting])
        err = capsys.readouterr().err
        assert code == 2 and words in err and "Traceback" not in err, err
        assert not (tmp_path / "bad").exists()


def test_whole_run_reads_each_batch_phases(reference, capsys):
    """benchmarks/whole_run.py: per batch the particles and steps of the sweep file, the
    stepping as the sum of the equilibration and production seconds, within the batch's
    wall time (whole seconds)."""
    whole_run = load_script("benchmarks/whole_run.py")
    _, out, summary = reference
    files = sorted((out / "batches").glob("*.nc"))
    rows = [whole_run.batch_row(f) for f in files]
    assert len(rows) == 4
    for row in rows:
        assert row["particles"] == 64 * 3 and row["steps"] == 10 + 20   # 1 T x 1 M x 3 replicas
        assert row["stepping"] == row["equilibration"] + row["production_steps"] > 0
        assert row["stepping"] <= row["wall"] + 1.0
    assert whole_run.main([str(out), "--wall", "100"]) == 0
    assert "whole run: 100.0 s" in capsys.readouterr().out
