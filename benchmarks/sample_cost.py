#!/usr/bin/env python
"""What one sample of a sweep's batch costs, observer by observer (issue 16, "the whole run,
not only the step"): the host time between two stretches of steps.

    python benchmarks/sample_cost.py benchmarks/coexistence/vapour_long.yaml --device cpu

Builds one batch of the sweep's scene as the runner builds a fresh one (every temperature x
``replicas`` at the largest M, the runner's seeds, the sweep's geometry and dt; not
equilibrated, so the fits run on the initial state; the sweep's batch_size is not applied),
evaluates the rates once, and times: the state copy (also inside each observer's row), the
energies, the device histogram, each of the scene's observers that reads particles
(``sample``), and the field observers (`warpvdw.scenes.field_analysis`: the fields and the
coexistence verdicts, the quench's domain size) in the runner's process and on
``--analysis-workers`` processes (the runner's share, submitting: the state copy and shipping
the positions; and until the rows are in, the latency the stepping hides). The median of
``--repeats`` after one warm-up (kernel loading, the workers' start). Then the totals a sample
costs the runner outside and inside the averaging window (where the scene's observer and the
histogram sample too), with the field analyses in the runner or on the workers, and for the
slab the profiles alone, the device kernel (`warpvdw.scenes.profiles`) against the NumPy
reference it replaced (`warpvdw.scenes.measurements.density_profile`). Prints the command, the
device, the size and one line each.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

try:  # allow running from a checkout without installing the package
    import warpvdw  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import warp as wp  # noqa: E402

from warpvdw.engine.batch import Batch  # noqa: E402
from warpvdw.engine.device import device_description, resolve_device  # noqa: E402
from warpvdw.scenes.coexistence import CoexistenceObserver  # noqa: E402
from warpvdw.scenes.field_analysis import (  # noqa: E402
    FieldAnalyses,
    analysis_workers,
    is_field_observer,
)
from warpvdw.scenes.histograms import device_density_histogram, histogram_edges  # noqa: E402
from warpvdw.scenes.initial import initial_condition  # noqa: E402
from warpvdw.scenes.measurements import (  # noqa: E402
    density_profile,
    observers_for,
    projected_kernel_table,
)
from warpvdw.scenes.parameters import needed_effects  # noqa: E402
from warpvdw.scenes.profiles import DensityProfiles  # noqa: E402
from warpvdw.sweep.config import load_sweep  # noqa: E402
from warpvdw.sweep.plan import resolve_time_step  # noqa: E402


def median_seconds(fn, repeats: int, device) -> float:
    fn()
    times = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep")
    parser.add_argument("--device", default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--analysis-workers", type=int, default=None,
                        help="worker processes for the field analyses' rows (default: the "
                             "run's, analysis_workers: auto, on a GPU; 1 on a CPU; 0: none)")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    device = resolve_device(args.device)
    if args.analysis_workers is None:
        args.analysis_workers = analysis_workers("auto", device) or 1
    cfg = resolve_time_step(load_sweep(args.sweep))
    p = cfg.params
    M = max(cfg.Ms)
    T = np.repeat(np.asarray(cfg.temperatures, float), cfg.replicas)
    seeds = np.tile(p.seed + np.arange(cfg.replicas), len(cfg.temperatures))  # as the runner's
    ic = initial_condition(cfg.scene, p, T, seeds)
    batch = Batch(ic.positions, ic.velocities, temperature=ic.start_temperature,
                  masses=ic.masses, box=ic.box, target_temperature=T, gradient_coefficient=M,
                  physics=p.physics(), effects=needed_effects(cfg.scene, p, [M]),
                  integrator=p.integrator, dt=p.dt, device=device, precision=p.precision,
                  cell_order_every=p.cell_order_every)
    batch.evaluate_rates()
    print("command: python benchmarks/sample_cost.py "
          + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])))
    print(f"device:  {device_description(device)}")
    print(f"batch:   {batch.n_replicas} replicas x {batch.n_per_replica} particles "
          f"({cfg.scene}, M = {M:g}); ms per sample, median of {args.repeats}")
    edges = histogram_edges(p.histogram_bins, 1.0 / p.physics().b)
    rows = {"state()": batch.state, "energies()": batch.energies,
            "device histogram": lambda: device_density_histogram(
                batch.rho, batch.replica, batch.n_replicas, edges)}
    windowed = ["device histogram"]   # the parts that sample only in the averaging window
    observers = [*observers_for(cfg.scene, p), CoexistenceObserver(cfg.scene, p)]
    for obs in observers:
        if is_field_observer(obs):
            continue
        name = f"{type(obs).__name__}.sample"
        if hasattr(obs, "start"):
            obs.start = 0   # sample now, not only in the averaging window
            windowed.append(name)
        rows[name] = lambda obs=obs: obs.sample(batch, 0, 0.0)
    fields = [obs for obs in observers if is_field_observer(obs)]
    on = f"on {args.analysis_workers} worker{'s' if args.analysis_workers != 1 else ''}"
    names = " + ".join(type(obs).__name__ for obs in fields)

    def in_process():
        batch._field_cache = None       # the fields are part of the cost
        with FieldAnalyses(fields, 0) as analyses:
            analyses.submit(batch, 0)

    rows[f"fields, {names}"] = in_process
    pool = (FieldAnalyses(fields, args.analysis_workers).__enter__() if args.analysis_workers
            else None)
    if pool is not None:
        # the submitted samples are let go, not waited for (the next row's warm-up waits for
        # what they left in the workers' queue)
        rows[f"  {on}: the runner's share"] = \
            lambda: (pool.submit(batch, 0), pool._pending.clear())
        rows[f"  {on}: until the rows are in"] = \
            lambda: (pool.submit(batch, 0), pool.drain())
    if cfg.scene == "slab":
        table = projected_kernel_table(float(p.h), batch.dim)[1]
        profiles = DensityProfiles(batch, 128, table)
        centres = np.zeros(batch.n_replicas)
        st = batch.state()
        rows["  slab profiles, device kernel"] = lambda: profiles(batch, centres)
        rows["  slab profiles, NumPy (before)"] = lambda: [
            density_profile(st["positions"][r], st["masses"][r], batch.box, p.h, 128, centre=0.0)
            for r in range(batch.n_replicas)]
    ms = {}
    for name, fn in rows.items():
        ms[name] = 1e3 * median_seconds(fn, args.repeats, device)
        print(f"  {name:<50} {ms[name]:9.1f} ms", flush=True)
    if pool is not None:
        pool.__exit__(None, None, None)
    field_rows = [f"fields, {names}"] + ([f"  {on}: the runner's share"] if pool is not None else [])
    parts = [n for n in ms if n.endswith(".sample") or n in ("energies()", "device histogram")]
    outside = sum(ms[n] for n in parts if n not in windowed)
    inside = outside + sum(ms[n] for n in windowed)
    for row in field_rows:
        how = "in the runner" if row == field_rows[0] else on
        print(f"  {'a sample outside the window, ' + how:<50} {outside + ms[row]:9.1f} ms")
        print(f"  {'a sample inside the window, ' + how:<50} {inside + ms[row]:9.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
