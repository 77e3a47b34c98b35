"""A scene run killed mid-way resumes from its last checkpoint to the same dataset."""

import numpy as np
import pytest
from conftest import die_after_checkpoint

from warpvdw.scenes import runner
from warpvdw.scenes.runner import run_scene
from warpvdw.scenes.parameters import SceneParameters

PARAMS = SceneParameters(n_particles=150, aspect_ratio=1.2, equilibration_steps=5, steps=60,
                         sample_every=10)
RESULT_VARS = ("density_histogram", "rho_liquid", "rho_gas", "mean_temperature", "total_energy",
               "thermostat_work", "interface_width", "surface_tension", "density_profile")


class Killed(Exception):
    pass


def _compare(a, b):
    for name in RESULT_VARS:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert (a.status.values == b.status.values).all()


def test_killed_scene_resumes_from_checkpoint_to_the_same_dataset(tmp_path, monkeypatch):
    straight = run_scene("slab", PARAMS, n_replicas=2, device="cpu")
    stem = tmp_path / "ckpt" / "slab"

    # killed right after the second checkpoint (sample 4 of 7)
    restore = die_after_checkpoint(monkeypatch, Killed, at=2)
    with pytest.raises(Killed):
        run_scene("slab", PARAMS, n_replicas=2, device="cpu", checkpoint=stem, checkpoint_every=2)
    assert runner.RunCheckpoint(stem).exists()
    restore()

    resumed = run_scene("slab", PARAMS, n_replicas=2, device="cpu", checkpoint=stem,
                        checkpoint_every=2)
    _compare(straight, resumed)
    assert not runner.RunCheckpoint(stem).exists()  # removed once done


def test_resume_really_starts_from_the_checkpoint(tmp_path, monkeypatch):
    """Guard: the resumed run takes fewer steps than a fresh one (it did not start over)."""
    stem = tmp_path / "slab"
    restore = die_after_checkpoint(monkeypatch, Killed)
    with pytest.raises(Killed):
        run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=stem, checkpoint_every=3)
    restore()
    steps = []
    run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=stem, checkpoint_every=3,
              on_batch=lambda b: steps.append(b.step_count))
    assert steps == [PARAMS.equilibration_steps + 2 * PARAMS.sample_every]


def test_a_run_killed_in_its_equilibration_resumes_from_there_to_the_same_dataset(
        tmp_path, monkeypatch):
    """Equilibration is checkpointed too (every checkpoint_every x sample_every steps): a run
    killed after the first such checkpoint (step 20 of 45) resumes at step 20, not 0, and
    ends with the dataset of an uninterrupted run."""
    params = SceneParameters(n_particles=150, aspect_ratio=1.2, equilibration_steps=45,
                             steps=40, sample_every=10)
    straight = run_scene("slab", params, n_replicas=2, device="cpu")
    stem = tmp_path / "slab"
    restore = die_after_checkpoint(monkeypatch, Killed, at=1)
    with pytest.raises(Killed):
        run_scene("slab", params, n_replicas=2, device="cpu", checkpoint=stem, checkpoint_every=2)
    restore()
    steps = []
    resumed = run_scene("slab", params, n_replicas=2, device="cpu", checkpoint=stem,
                        checkpoint_every=2, on_batch=lambda b: steps.append(b.step_count))
    assert steps == [2 * params.sample_every]
    _compare(straight, resumed)
    assert resumed.attrs["seconds_equilibration"] > 0


@pytest.mark.parametrize("damage", ["truncate_batch", "flip_state", "delete_sums"])
def test_damaged_checkpoint_is_set_aside_and_the_run_starts_over(tmp_path, monkeypatch, damage):
    """A truncated batch file, a changed loop state or a lost checksum file: the next run
    says which file and what it does, moves the checkpoint aside, and runs from the start to
    the same dataset as an uninterrupted run (no BadZipFile on every rerun)."""
    straight = run_scene("slab", PARAMS, n_replicas=1, device="cpu")
    stem = tmp_path / "slab"
    restore = die_after_checkpoint(monkeypatch, Killed)
    with pytest.raises(Killed):
        run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=stem, checkpoint_every=3)
    restore()
    ck = runner.RunCheckpoint(stem)
    if damage == "truncate_batch":
        data = ck.batch_path.read_bytes()
        ck.batch_path.write_bytes(data[: len(data) // 2])
    elif damage == "flip_state":
        data = bytearray(ck.state_path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        ck.state_path.write_bytes(bytes(data))
    else:
        ck.sum_path.unlink()
    steps = []
    with pytest.warns(RuntimeWarning, match="set aside in .*starts again from its beginning"):
        again = run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=stem,
                          checkpoint_every=3, on_batch=lambda b: steps.append(b.step_count))
    assert steps == [0]                       # from the start, not from the damaged state
    _compare(straight, again)
    aside = list(tmp_path.glob("slab.damaged-*"))
    assert len(aside) == 1 and any(aside[0].iterdir()) and not ck.exists()


SWEEP = """
scene:
  name: quench
  n_particles: 120
  aspect_ratio: 1.0
temperatures: [0.8]
M: [1.0]
replicas: 2
equilibration_steps: 5
steps: 40
sample_every: 10
checkpoint_every: 2
"""


def test_sweep_batch_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    from warpvdw.sweep.open import open_sweep
    from warpvdw.sweep.run import run_sweep

    path = tmp_path / "s.yaml"
    path.write_text(SWEEP)
    run_sweep(path, tmp_path / "straight", device="cpu", progress=False)

    restore = die_after_checkpoint(monkeypatch, Killed)
    first = run_sweep(path, tmp_path / "killed", device="cpu", progress=False)
    assert not first.ok  # the batch died after its first checkpoint
    assert list((tmp_path / "killed" / "checkpoints").glob("*.run.pkl"))
    restore()
    steps = []
    real_load = runner.RunCheckpoint.load

    def load_and_note(self, device):
        batch, state = real_load(self, device)
        steps.append(batch.step_count)
        return batch, state

    monkeypatch.setattr(runner.RunCheckpoint, "load", load_and_note)
    second = run_sweep(path, tmp_path / "killed", device="cpu", progress=False)
    assert second.ok and steps == [5 + 10]  # resumed at sample 2, not from scratch
    a = open_sweep(tmp_path / "straight").load()
    b = open_sweep(tmp_path / "killed").load()
    for name in ("density_histogram", "mean_temperature", "total_energy", "domain_size"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert not list((tmp_path / "killed" / "checkpoints").glob("*"))


def test_wall_time_is_charged_to_the_phase_that_spent_it(tmp_path, monkeypatch):
    """A slowed histogram shows up in seconds_sampling, a slowed checkpoint write in
    seconds_checkpoints, and a resumed run keeps the seconds of its first segment."""
    import time

    real_hist, real_save = runner.device_density_histogram, runner.RunCheckpoint.save

    def slow_hist(*a, **kw):
        time.sleep(0.05)
        return real_hist(*a, **kw)

    def slow_save(self, *a, **kw):
        time.sleep(0.2)
        return real_save(self, *a, **kw)

    monkeypatch.setattr(runner, "device_density_histogram", slow_hist)
    monkeypatch.setattr(runner.RunCheckpoint, "save", slow_save)
    ds = run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=tmp_path / "s",
                   checkpoint_every=2)
    assert ds.attrs["seconds_sampling"] >= 0.05 * 3           # >= 3 of 7 samples in the window
    assert ds.attrs["seconds_checkpoints"] >= 0.2 * 3          # after samples 2, 4, 6 of 7
    assert ds.attrs["seconds_equilibration"] > 0 and ds.attrs["seconds_production_steps"] > 0
    assert ds.attrs["seconds_production_steps"] < ds.attrs["seconds_sampling"]

    restore = die_after_checkpoint(monkeypatch, Killed, at=2)
    with pytest.raises(Killed):
        run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=tmp_path / "k",
                  checkpoint_every=2)
    restore()
    resumed = run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=tmp_path / "k",
                        checkpoint_every=2)
    assert resumed.attrs["seconds_equilibration"] > 0           # from the first segment
    # the first save (recorded in the second checkpoint) and the resumed run's one save
    assert resumed.attrs["seconds_checkpoints"] >= 0.2 * 2


def test_a_resume_without_a_device_runs_on_the_device_it_was_saved_on(tmp_path, monkeypatch):
    """device=None resumes on the checkpoint's own device where it exists here, whatever the
    default device would be (here made "cuda:7"), as `load_checkpoint` would; without a
    checkpoint, or with an unreadable one, the default; a given device is kept."""
    stem = tmp_path / "slab"
    restore = die_after_checkpoint(monkeypatch, Killed, at=1)
    with pytest.raises(Killed):
        run_scene("slab", PARAMS, n_replicas=1, device="cpu", checkpoint=stem, checkpoint_every=2)
    restore()
    real = runner.resolve_device
    monkeypatch.setattr(runner, "resolve_device", lambda d=None: "cuda:7" if d is None else real(d))
    ckpt = runner.RunCheckpoint(stem)
    assert ckpt.exists()
    assert runner._run_device(ckpt, None) == "cpu"
    assert runner._run_device(ckpt, "cpu") == "cpu"
    assert runner._run_device(runner.RunCheckpoint(tmp_path / "none"), None) == "cuda:7"
    ckpt.batch_path.write_bytes(b"not a checkpoint")
    assert runner._run_device(ckpt, None) == "cuda:7"


def test_the_field_analyses_start_before_the_batch_is_built(monkeypatch):
    """run_scene enters its `FieldAnalyses` (which starts the workers) before the batch is
    built, so that the workers' start overlaps the build and the equilibration."""
    order = []

    class Recording(runner.FieldAnalyses):
        def __enter__(self):
            order.append("analyses")
            return super().__enter__()

    fresh = runner._fresh_start
    monkeypatch.setattr(runner, "FieldAnalyses", Recording)
    monkeypatch.setattr(runner, "_fresh_start",
                        lambda *a, **k: (order.append("batch"), fresh(*a, **k))[1])
    run_scene("slab", PARAMS, n_replicas=1, device="cpu")
    assert order == ["analyses", "batch"]
