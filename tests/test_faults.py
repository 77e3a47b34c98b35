"""What a user types and what a crash leaves behind: one clear line and the right exit code for
bad input, and every fault path resumes or says what failed (warpvdw.cli, warpvdw.sweep)."""

import errno
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr
from conftest import TINY_SWEEP, die_after_checkpoint

import warpvdw.io
import warpvdw.schema
import warpvdw.sweep.run
from warpvdw import sweep as sw
from warpvdw.cli import main
from warpvdw.sweep.directory import _locked

REPO = Path(__file__).resolve().parents[1]
QUICK = (REPO / "sweeps" / "quick.yaml").read_text()


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("args,needle", [
    (["theory", "-T", "-1"], "--temperature: got -1; allowed: a finite number > 0"),
    (["theory", "-T", "0"], "--temperature: got 0"),
    (["theory", "-T", "nan"], "--temperature: got nan"),
    (["theory", "-T", "0.8", "--b", "-1"], "--b: got -1; allowed: a finite number > 0"),
    (["scene", "quench", "--set", "steps=10", "--set", "steps=20"], "steps given twice"),
    (["scene", "quench", "--set", "steps=10"], "sample_every is at its default 50"),
])
def test_bad_command_line_values_are_one_line_and_exit_2(args, needle, capsys, tmp_path):
    code, out, err = run_cli(args + (["--out", str(tmp_path / "o")] if args[0] == "scene" else []),
                             capsys)
    assert code == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_out_must_be_a_writable_directory(tmp_path, capsys):
    sweep = tmp_path / "tiny.yaml"
    sweep.write_text(TINY_SWEEP)
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    for cmd in (["run", str(sweep), "--out", str(afile)],
                ["scene", "quench", "--out", str(afile)],
                ["run", str(sweep), "--out", "/proc/warpvdw-test"]):
        code, _, err = run_cli(cmd, capsys)
        last = err.strip().splitlines()[-1]              # after the file's own warnings
        assert code == 2 and last.startswith("error: --out:") and "Traceback" not in err
    assert afile.read_text() == "keep me"


def test_analyze_of_a_directory_that_is_not_a_sweep(tmp_path, capsys):
    code, _, err = run_cli(["analyze", str(tmp_path), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "no sweep here" in err and not (tmp_path / "r").exists()


def test_binary_sweep_file(tmp_path, capsys):
    p = tmp_path / "bin.yaml"
    p.write_bytes(bytes(range(256)) * 4)
    code, _, err = run_cli(["validate", str(p)], capsys)
    assert code == 2 and "not a text file" in err and "Traceback" not in err


def test_missing_device_leaves_no_directory(tmp_path, capsys):
    p = tmp_path / "c7.yaml"
    p.write_text(TINY_SWEEP.replace("device: cpu", "device: cuda:7"))
    code, _, err = run_cli(["run", str(p), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "device: got 'cuda:7'" in err and "allowed: 'cpu'" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change,needle", [
    (("steps: 20", "steps: 1000000000000"), "steps / sample_every: "),
    (("n_particles: 64", "n_particles: 1000000000"), "n_particles: got 1000000000"),
    (("steps: 20", "steps: 20\ndt: 10"), "dt: got 10; allowed: dt < "),
])
def test_validate_refuses_what_run_could_not_do(change, needle, tmp_path, capsys):
    p = tmp_path / "s.yaml"
    p.write_text(TINY_SWEEP.replace(*change))
    for cmd in (["validate", str(p)], ["run", str(p), "--out", str(tmp_path / "out")]):
        code, _, err = run_cli(cmd, capsys)
        assert code == 2 and needle in err, err
    assert not (tmp_path / "out").exists()


def test_ctrl_c_says_how_to_resume(tmp_path, capsys, monkeypatch):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY_SWEEP)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(warpvdw.sweep.run, "run_sweep", interrupted)
    code, _, err = run_cli(["run", str(p), "--out", str(tmp_path / "out")], capsys)
    assert code == 130 and "run the same command again to resume" in err


# ----------------------------------------------------------------------------- faults
def test_status_while_a_run_holds_the_directory(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY_SWEEP)
    out = tmp_path / "out"
    sw.run_sweep(p, out, progress=False)
    with _locked(out):
        text, _ = sw.sweep_status(out)
    assert "running: a `warpvdw run` holds this directory (host " in text and "pid" in text
    assert "rerun" not in text
    text, complete = sw.sweep_status(out)
    assert complete and "running" not in text


def test_lost_manifest_is_rebuilt_from_the_sweep_file_and_the_batches(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY_SWEEP)
    out = tmp_path / "out"
    sw.run_sweep(p, out, progress=False)
    first = sorted((out / "batches").glob("*.nc"))
    (out / "batches" / first[0].name).unlink()       # one batch to redo
    (out / "manifest.json").unlink()
    text, complete = sw.sweep_status(out)
    assert not complete and "manifest.json is missing: this view is rebuilt" in text
    assert "3 finished" in text and "1 pending" in text
    summary = sw.run_sweep(p, out, progress=False)
    assert summary.ok and len(summary.ran) == 1 and len(summary.skipped) == 3
    assert (out / "manifest.json").exists()


def test_summary_says_batches_resumed_from_checkpoints(tmp_path, monkeypatch):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY_SWEEP.replace("batch_size: 4", "batch_size: 12\ncheckpoint_every: 1"))
    out = tmp_path / "out"
    restore = die_after_checkpoint(monkeypatch, KeyboardInterrupt)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(p, out, progress=False)
    restore()
    summary = sw.run_sweep(p, out, progress=False)
    assert summary.resumed and "resumed from checkpoints of an earlier run: 1 of the 2" in \
        summary.report()


def test_a_failing_write_keeps_the_earlier_files_and_says_what_failed(tmp_path, monkeypatch,
                                                                     capsys):
    """Disk full (simulated) on the third batch file: the two finished files are intact, the
    failure names the file and the error, the command exits 1, and a rerun finishes."""
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY_SWEEP)
    out = tmp_path / "out"
    real = warpvdw.io.write_dataset_atomic
    calls = []

    def full(ds, path):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(ds, path)

    monkeypatch.setattr(warpvdw.schema, "write_dataset_atomic", full)   # batch files: schema.write_dataset
    # --workers 1: the simulated disk is in this process
    code, stdout, _ = run_cli(["run", str(p), "--out", str(out), "--quiet", "--workers", "1"],
                              capsys)
    assert code == 1 and "No space left on device" in stdout
    files = sorted((out / "batches").glob("*.nc"))
    assert len(files) == 3
    for f in files:
        xr.open_dataset(f).close()                   # complete, readable
    assert not list((out / "batches").glob("*.tmp"))
    monkeypatch.setattr(warpvdw.schema, "write_dataset_atomic", real)
    summary = sw.run_sweep(p, out, progress=False)
    assert summary.ok and len(summary.ran) == 1


@pytest.mark.slow
def test_sigkill_at_random_moments_always_resumes_to_the_same_result(tmp_path):
    """`warpvdw run` killed with SIGKILL at 12 random moments (checkpoints after every sample)
    and rerun each time: the finished sweep equals an uninterrupted run exactly (CPU)."""
    text = TINY_SWEEP.replace("batch_size: 4", "batch_size: 6\ncheckpoint_every: 2") \
        .replace("n_particles: 64", "n_particles: 120").replace("steps: 20", "steps: 1500") \
        .replace("sample_every: 10", "sample_every: 25")      # about 20 s a run
    p = tmp_path / "tiny.yaml"
    p.write_text(text)
    ref, out = tmp_path / "ref", tmp_path / "out"
    sw.run_sweep(p, ref, progress=False)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    rng = random.Random(1)
    kills = 0
    for _ in range(40):
        proc = subprocess.Popen([sys.executable, "-m", "warpvdw", "run", str(p), "--out", str(out),
                                 "--quiet"], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=rng.uniform(2.0, 8.0))
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            kills += 1
            if kills < 12:
                continue
        if proc.returncode == 0 or kills >= 12:
            break
    final = subprocess.run([sys.executable, "-m", "warpvdw", "run", str(p), "--out", str(out),
                            "--quiet"], env=env, capture_output=True, text=True, timeout=600)
    assert final.returncode == 0, final.stdout + final.stderr
    assert kills >= 3
    with sw.open_sweep(ref) as a, sw.open_sweep(out) as b:
        xr.testing.assert_equal(a.load(), b.load())
