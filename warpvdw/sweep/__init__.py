"""Sweeps: a grid of temperatures x M x replicas from a YAML file, tiled into batches, run
(locally or on Dask), resumable, opened as one Dataset.

    config     the sweep file: schema, ranges, every problem at once
    plan       the tiling into batches and their ids; the step resolved once for the grid
    directory  the sweep directory: manifest, lock, batch files, status
    batch      one batch into its file (or its failure)
    run        run_sweep: refuse, plan, run what is missing, summarise
    slurm      cluster: {kind: slurm}: SLURM jobs through dask-jobqueue, one GPU a worker
    open       open_sweep: the directory as one lazy Dataset
    index      DIR/index.csv: one row per point, its batch, status and reason
    consolidate  consolidate_sweep: the directory as one netCDF file
    resources  memory and step checks before anything runs
"""

from warpvdw.sweep.config import load_sweep, parse_sweep
from warpvdw.sweep.consolidate import consolidate_sweep
from warpvdw.sweep.directory import SweepError, batch_path, is_complete, sweep_status
from warpvdw.sweep.open import open_sweep
from warpvdw.sweep.plan import (
                                CPU_BATCH_REPLICAS,
                                GPU_TARGET_PARTICLES,
                                default_batch_size,
                                plan_batches,
                                resolve_time_step,
)
from warpvdw.sweep.run import Summary, run_sweep

__all__ = ["CPU_BATCH_REPLICAS", "GPU_TARGET_PARTICLES", "Summary", "SweepError", "batch_path",
           "consolidate_sweep", "default_batch_size", "is_complete", "load_sweep",
           "open_sweep", "parse_sweep", "plan_batches", "resolve_time_step", "run_sweep",
           "sweep_status"]
