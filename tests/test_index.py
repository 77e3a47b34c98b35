"""DIR/index.csv (warpvdw.sweep.index): one row per (temperature, M, replica) with its batch,
status and reason, readable with pandas, up to date as batches finish, after a kill, a failed
batch and a resume, and rebuilt when lost. The tiny quench sweep of conftest (4 batches of
2 x 2 x 3 points) on Warp's CPU device."""

import pandas as pd
import pytest

import warpvdw.scenes.runner
from warpvdw import sweep as sw
from conftest import fail_batch_at, TINY_SWEEP, assert_index_matches


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY_SWEEP)
    return path, tmp_path / "out"


def test_index_after_a_run(tiny):
    path, out = tiny
    assert sw.run_sweep(path, out, progress=False).ok
    df = assert_index_matches(out)
    assert list(df.columns) == ["temperature", "M", "replica", "batch_id", "batch_file",
                                "batch_state", "status", "vapour_status", "reason"]
    assert set(df.temperature) == {0.7, 0.9} and set(df.M) == {0.0, 1.0}
    assert set(df.replica) == {0, 1, 2} and (df.batch_state == "finished").all()
    assert df.batch_id.nunique() == 4
    # rows in grid order: temperature, then M, then replica
    assert list(zip(df.temperature, df.M, df.replica)) == sorted(zip(df.temperature, df.M,
                                                                     df.replica))


def test_index_follows_each_batch_and_a_resume(tiny, monkeypatch):
    """As each batch starts, the index already lists the batches finished before it; a kill
    leaves the finished ones listed and the others pending; the rerun completes it."""
    path, out = tiny
    real = warpvdw.scenes.runner.run_scene
    finished_when_started = []

    def watching(*a, **kw):
        df = pd.read_csv(out / "index.csv")
        finished_when_started.append(int((df.batch_state == "finished").sum()))
        if len(finished_when_started) == 3:
            raise KeyboardInterrupt        # Ctrl-C while the third batch runs
        return real(*a, **kw)

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", watching)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(path, out, progress=False)
    assert finished_when_started == [0, 3, 6]            # 3 points a batch
    df = assert_index_matches(out)
    assert (df.batch_state == "finished").sum() == 6 and (df.batch_state == "pending").sum() == 6
    assert set(df.status[df.batch_state == "pending"]) == {"pending"}

    monkeypatch.setattr(warpvdw.scenes.runner, "run_scene", real)
    assert sw.run_sweep(path, out, progress=False).ok
    df = assert_index_matches(out)
    assert (df.batch_state == "finished").all() and "pending" not in set(df.status)


def test_failed_batch_and_lost_index(tiny, monkeypatch):
    path, out = tiny
    restore = fail_batch_at(monkeypatch, 0.9, 1.0)   # "simulated device failure"
    assert not sw.run_sweep(path, out, progress=False).ok
    df = assert_index_matches(out)
    bad = df[(df.temperature == 0.9) & (df.M == 1.0)]
    assert len(bad) == 3 and (bad.batch_state == "failed").all()
    assert (bad.reason == "batch failed: RuntimeError: simulated device failure").all()
    assert (df.batch_state == "finished").sum() == 9

    restore()
    (out / "index.csv").unlink()                  # lost: the next run writes it again
    assert sw.run_sweep(path, out, progress=False).ok
    df = assert_index_matches(out)
    assert (df.batch_state == "finished").all()
