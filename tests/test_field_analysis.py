"""The field observers' analyses in worker processes give the run's numbers bit for bit, in
sample order, also across a checkpoint; the setting is validated and not part of a sweep."""

import dataclasses

import numpy as np
import pytest
from conftest import die_after_checkpoint

from warpvdw.engine.batch import Batch
from warpvdw.problems import ConfigError
from warpvdw.scenes import field_analysis
from warpvdw.scenes.coexistence import CoexistenceObserver, sample_phases
from warpvdw.scenes.field_analysis import (
    MAX_PENDING_SAMPLES,
    FieldAnalyses,
    analysis_workers,
    is_field_observer,
)
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.measurements import (
    QuenchObserver,
    SlabObserver,
    domain_size,
    replica_fields,
)
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.runner import run_scene
from warpvdw.sweep.config import validate_scene_parameters

SLAB = SceneParameters(n_particles=150, aspect_ratio=1.2, equilibration_steps=5, steps=60,
                       sample_every=10)
QUENCH = SceneParameters(n_particles=200, equilibration_steps=5, steps=40, sample_every=10,
                         temperature=0.6)
FIELD_VARS = ("phase_samples", "rho_liquid", "rho_liquid_err", "rho_gas", "rho_gas_err",
              "status", "vapour_status")


class Killed(Exception):
    pass


def _same(a, b, names):
    for name in names:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def _batch(scene, params, temperatures, seeds):
    ic = initial_condition(scene, params, np.asarray(temperatures, float), np.asarray(seeds))
    return Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
                 box=ic.box, physics=params.physics(), dt=0.02, device="cpu")


def test_the_coexistence_and_quench_observers_are_field_observers():
    assert is_field_observer(CoexistenceObserver("slab", SLAB))
    assert is_field_observer(QuenchObserver(QUENCH))
    assert not is_field_observer(SlabObserver(SLAB))  # it reads particles: in the process


def test_rows_are_the_functions_of_each_replicas_field_in_sample_order():
    """In the process and on a pool: each observer gets, per sample in turn, its function of
    each replica's field (checked against `sample_phases` and `domain_size` called directly),
    and never more than MAX_PENDING_SAMPLES samples are in flight."""
    batch = _batch("slab", SLAB, [0.6, 0.8, 1.0], [0, 1, 2])   # two phases from the start
    for workers in (0, 2):
        coex, quench = CoexistenceObserver("slab", SLAB), QuenchObserver(SLAB)
        fields = []
        with FieldAnalyses([coex, quench], workers) as pool:
            for s in range(4):
                batch.step(3)
                fields.append(replica_fields(batch, spectrum=True))
                pool.submit(batch, s)
                assert pool.in_flight <= (MAX_PENDING_SAMPLES if workers else 0)
            pool.drain()
            assert pool.in_flight == 0
        assert sorted(coex.rows) == [0, 1, 2, 3] and len(quench.values) == 4
        for s, sample_fields in enumerate(fields):
            for r, (field, cell, shot) in enumerate(sample_fields):
                p = sample_phases(field, cell, SLAB.h)
                assert p.separated and coex.rows[s][r, 0] == 1.0
                np.testing.assert_array_equal(coex.rows[s][r, [1, 3]], [p.rho_liquid, p.width])
                np.testing.assert_array_equal(
                    [quench.values[s][r], quench.raw[s][r]],
                    [domain_size(field, batch.box, None, shot), domain_size(field, batch.box)])
        assert np.isfinite(np.concatenate(quench.raw)).all()


def test_the_workers_start_on_entry_and_a_submit_outside_the_block_is_refused():
    """Entering starts every worker (before any sample: their start overlaps the batch's
    build); a pool that was left cannot take samples."""
    import multiprocessing

    batch = _batch("slab", SLAB, [0.8], [0])
    before = set(multiprocessing.active_children())
    pool = FieldAnalyses([CoexistenceObserver("slab", SLAB)], 2)
    with pool:
        assert len(set(multiprocessing.active_children()) - before) == 2
    with pytest.raises(RuntimeError, match="outside its `with` block"):
        pool.submit(batch, 0)


def test_a_pool_run_equals_the_in_process_run_bit_for_bit():
    alone = run_scene("slab", SLAB, n_replicas=2, device="cpu")
    pooled = run_scene("slab", dataclasses.replace(SLAB, analysis_workers=2), n_replicas=2,
                       device="cpu")
    assert np.isfinite(alone.phase_samples.values).any()
    _same(alone, pooled, FIELD_VARS)
    q_alone = run_scene("quench", QUENCH, temperatures=[0.6, 0.8], device="cpu")
    q_pooled = run_scene("quench", dataclasses.replace(QUENCH, analysis_workers=1),
                         temperatures=[0.6, 0.8], device="cpu")
    assert np.isfinite(q_alone.domain_size_raw.values).any()
    _same(q_alone, q_pooled, FIELD_VARS + ("domain_size", "domain_size_raw"))


def test_a_pool_run_killed_after_a_checkpoint_resumes_to_the_same_numbers(tmp_path, monkeypatch):
    """The checkpoint waits for the samples in flight: the resumed run has every sample."""
    pooled = dataclasses.replace(SLAB, analysis_workers=1)
    straight = run_scene("slab", SLAB, n_replicas=1, device="cpu")
    stem = tmp_path / "slab"
    restore = die_after_checkpoint(monkeypatch, Killed, at=2)
    with pytest.raises(Killed):
        run_scene("slab", pooled, n_replicas=1, device="cpu", checkpoint=stem, checkpoint_every=2)
    restore()
    resumed = run_scene("slab", pooled, n_replicas=1, device="cpu", checkpoint=stem,
                        checkpoint_every=2)
    _same(straight, resumed, FIELD_VARS)


def test_auto_is_no_pool_on_a_cpu_and_a_gpus_share_of_the_cores_but_one(monkeypatch):
    monkeypatch.setattr(field_analysis, "usable_cores", lambda: 16)
    monkeypatch.setattr(field_analysis.wp, "get_cuda_device_count", lambda: 1)
    assert analysis_workers("auto", "cpu") == 0
    assert analysis_workers("auto", "cuda:0") == 15
    assert analysis_workers(3, "cpu") == 3
    monkeypatch.setattr(field_analysis.wp, "get_cuda_device_count", lambda: 4)
    assert analysis_workers("auto", "cuda:1") == 3     # 4 cores a GPU, one launches
    monkeypatch.setattr(field_analysis, "usable_cores", lambda: 1)
    assert analysis_workers("auto", "cuda") == 1


@pytest.mark.parametrize("value, allowed", [(-1, "an integer >= 0 or 'auto'"),
                                            (1.5, "a valid integer or 'auto'"),
                                            ("many", "a valid integer or 'auto'")])
def test_analysis_workers_out_of_range_is_refused_in_one_line(value, allowed):
    with pytest.raises(ConfigError) as info:
        validate_scene_parameters({"analysis_workers": value})
    assert str(info.value) == (f"scene parameters: invalid: analysis_workers: got {value!r}; "
                               f"allowed: {allowed}")


def test_a_daemonic_process_analyses_in_the_run_and_says_so_when_asked(monkeypatch):
    """A Dask worker of a cluster the run did not start is daemonic: it cannot have children."""
    class Daemon:
        daemon = True

    monkeypatch.setattr(field_analysis.multiprocessing, "current_process", lambda: Daemon())
    assert analysis_workers("auto", "cuda") == 0
    with pytest.warns(RuntimeWarning, match="analysis_workers: 4 asked for, .* daemonic"):
        assert analysis_workers(4, "cuda") == 0
