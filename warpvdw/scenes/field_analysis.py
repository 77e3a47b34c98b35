"""The observers' analyses of each replica's SPH density field, off the device's path.

Most of a sample's host time is spent on each replica's density field: the field itself
(`warpvdw.scenes.measurements.grid_density`), the phase split, distance transform and interface
fit of the coexistence verdicts (`warpvdw.scenes.coexistence.sample_phases`), the quench's
structure factor. On a GPU the device then waits for the host: a batch of 256 quench replicas
of 4096 particles takes ~15 ms of host time a replica a sample (this project's CPU core:
BENCHMARKS.md), ~4 s against the ~0.44 s that 100 steps take on an H100. These analyses depend only on one replica's positions, so
they are pure functions of host arrays, and can run in worker processes while the device
steps on.

An observer whose per-sample work is such a function is a *field observer*: besides
``finish`` it has

    spectrum: bool                         whether its function needs the shot-noise power
    field_function(batch) -> f             f(field, cell, shot) -> row (a tuple or array),
                                           picklable (a module-level function or a partial)
    take(index, rows) -> None              rows: R entries, f's row or None for a replica
                                           that is not running

and no ``sample`` of its own. `FieldAnalyses` computes each running replica's field once a
sample, applies every field observer's function to it and hands each observer its rows, in
sample order: in the runner's process (``workers = 0``: the field shared through
`replica_fields` with the observers that read particles too), or on a pool of ``workers``
processes, at most `MAX_PENDING_SAMPLES` samples behind the stepping. Either way the rows are
the same, bit for bit: the same functions of the same arrays.
"""

from __future__ import annotations

import multiprocessing
import warnings
from collections import deque
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import warp as wp

from warpvdw.engine.device import usable_cores
from warpvdw.scenes.measurements import replica_field, replica_fields, running_replicas

#: Samples whose analyses may be in flight at once (each holds a copy of the positions); one
#: more waits for the oldest.
MAX_PENDING_SAMPLES = 2


def is_field_observer(observer) -> bool:
    return callable(getattr(observer, "field_function", None))


def analysis_workers(setting, device: str) -> int:
    """Worker processes for the field analyses: ``setting`` (`SceneParameters.analysis_workers`)
    as an integer, or for "auto" 0 on a CPU device (every core already steps a batch of its own:
    `warpvdw.sweep.run`) and on a GPU the usable cores but one (which launches the steps),
    shared among the host's GPUs (a sweep over several runs a batch on each at once).
    0 in a daemonic process (a Dask worker of a cluster this run did not start: it may not
    start processes), with a warning where a number was asked for."""
    if multiprocessing.current_process().daemon:
        if setting not in ("auto", 0):
            warnings.warn(f"analysis_workers: {setting} asked for, but this run is in a daemonic "
                          "process (a Dask worker), which cannot start processes: the field "
                          "analyses run in the run's own process", RuntimeWarning, stacklevel=2)
        return 0
    if setting != "auto":
        return int(setting)
    if str(device).startswith("cpu"):
        return 0
    return max(1, usable_cores() // max(1, wp.get_cuda_device_count()) - 1)


def analyse_replicas(positions, masses, box, h: float, spectrum: bool, functions) -> list:
    """Every function of ``functions`` applied to the field of each replica (run in a worker).

    Args:
        positions: (k, N, d) positions of k running replicas; masses: (k, N) (float32 or
            float64; widened exactly to float64, as `Batch.state` gives them in the runner).
        box: (d,) box lengths; h: the field's kernel support radius.
        spectrum: compute the shot-noise power too (`grid_density`).
        functions: field functions f(field, cell, shot).
    Returns:
        k lists, one row per function.
    """
    return [_apply(functions, replica_field(np.asarray(x, float), np.asarray(m, float), box, h,
                                            spectrum))
            for x, m in zip(positions, masses)]


def _worker_ready() -> None:
    """A worker's initializer (and warm-up task): nothing to do, but unpickling it imports this
    module and the analyses' own imports in the worker."""


def _apply(functions, field) -> list:
    """Each field function's row for one replica's ``field``: (field, cell[, shot_noise])."""
    grid, cell, *shot = field
    shot = shot[0] if shot else None
    return [f(grid, cell, shot) for f in functions]


class FieldAnalyses:
    """Runs the field observers' functions at every sample (module docstring).

    Args:
        observers: the field observers (`is_field_observer`).
        workers: worker processes (0: in this process).

    Use as a context manager: entering starts the workers, each of which imports this module
    once, so that they are ready by the first sample when entered before the batch is built
    (their start-up, ~1-2 s, then overlaps the build and the equilibration); `drain` before
    anything reads the observers (a checkpoint, the dataset)."""

    def __init__(self, observers, workers: int):
        self.observers = list(observers)
        self.spectrum = any(obs.spectrum for obs in self.observers)
        self.workers = int(workers) if self.observers else 0
        self._pool = None
        self._pending = deque()     # (index, R, [(replicas, future), ...]) in sample order

    def __enter__(self):
        if self.workers and self._pool is None:
            # spawned, not forked: the parent holds a CUDA context and threads
            self._pool = ProcessPoolExecutor(self.workers, initializer=_worker_ready,
                                             mp_context=multiprocessing.get_context("spawn"))
            for _ in range(self.workers):   # the pool spawns a worker for each task in wait
                self._pool.submit(_worker_ready)
        return self

    def __exit__(self, exc_type, *exc):
        if self._pool is not None:
            self._pool.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)
            self._pool = None

    def submit(self, batch, index: int) -> None:
        """Analyse the fields of ``batch`` at its current step as sample ``index``."""
        if not self.observers:
            return
        functions = [obs.field_function(batch) for obs in self.observers]
        R, h = batch.n_replicas, batch.physics.h
        if self.workers == 0:
            rows = [[None] * R for _ in functions]
            for r, field in enumerate(replica_fields(batch, spectrum=self.spectrum)):
                if field is not None:
                    for k, row in enumerate(_apply(functions, field)):
                        rows[k][r] = row
            self._hand_out(index, rows)
            return
        if self._pool is None:
            raise RuntimeError("FieldAnalyses.submit outside its `with` block")
        # shipped as stored (float32 in single precision: half the bytes); analyse_replicas
        # widens them exactly, so the rows are those of the runner's own float64 copy
        x = batch.particle_array(batch.x, dtype=None)
        m = batch.particle_array(batch.mass, dtype=None)
        running = np.flatnonzero(running_replicas(batch, x))
        box = np.asarray(batch.box, float)
        tasks = []
        for part in np.array_split(running, min(self.workers, max(1, running.size))):
            if part.size:
                tasks.append((part, self._pool.submit(
                    analyse_replicas, x[part], m[part], box, h, self.spectrum, functions)))
        self._pending.append((index, R, tasks))
        while len(self._pending) > MAX_PENDING_SAMPLES:
            self._resolve_oldest()

    @property
    def in_flight(self) -> int:
        """Samples submitted whose rows the observers do not have yet."""
        return len(self._pending)

    def drain(self) -> None:
        """Wait for every sample in flight and hand its rows to the observers."""
        while self._pending:
            self._resolve_oldest()

    def _resolve_oldest(self) -> None:
        index, R, tasks = self._pending.popleft()
        rows = [[None] * R for _ in self.observers]
        for part, future in tasks:
            for r, replica_rows in zip(part, future.result()):
                for k, row in enumerate(replica_rows):
                    rows[k][r] = row
        self._hand_out(index, rows)

    def _hand_out(self, index: int, rows) -> None:
        for obs, obs_rows in zip(self.observers, rows):
            obs.take(index, obs_rows)
