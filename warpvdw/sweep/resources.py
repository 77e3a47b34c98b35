"""What a run will need before it starts: memory per replica, samples, a step inside the
stability edge. `run_problems` is asked by `warpvdw validate` and by `warpvdw run` before
anything is created, so a sweep that cannot run is refused with its reason, not found out
by a MemoryError or a batch of frozen replicas."""

from __future__ import annotations

import os

from warpvdw.scenes.time_step import time_step_for_scene

#: Conservative device memory per particle (bytes): every array of a batch, the hash grid and
#: the RK4 stages.
BYTES_PER_PARTICLE = {"float32": 1024, "float64": 2048}
#: Host memory per replica and sample (bytes): the energy series, the phase samples of the
#: verdicts and, for a slab, three profiles of 128 bins.
SERIES_BYTES_PER_SAMPLE = 4096
#: Share of the host's physical memory one batch may take (the rest is the system's, the
#: analysis's and Dask's).
HOST_MEMORY_SHARE = 0.5


def host_memory() -> int:
    """Physical memory of this machine (bytes), 0 when it cannot be read."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 0


def replica_bytes(params) -> tuple[int, int]:
    """(device bytes, host bytes) of one replica of ``params`` (resolved n_particles)."""
    n_samples = params.steps // params.sample_every + 1
    device = BYTES_PER_PARTICLE.get(params.precision, 2048) * int(params.n_particles)
    return device, SERIES_BYTES_PER_SAMPLE * n_samples


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def memory_problems(params, replicas_per_batch: int, memory: int | None = None) -> list[str]:
    """Why a batch of ``replicas_per_batch`` replicas of ``params`` does not fit in
    HOST_MEMORY_SHARE of ``memory`` (default: this machine's), if it does not."""
    memory = host_memory() if memory is None else memory
    if not memory:
        return []
    dev, host = replica_bytes(params)
    limit = HOST_MEMORY_SHARE * memory
    out = []
    if host > limit:
        n_samples = params.steps // params.sample_every + 1
        out.append(f"steps / sample_every: {n_samples} samples keep {_gib(host)} of time series "
                   f"per replica, more than {HOST_MEMORY_SHARE:g} x this machine's "
                   f"{_gib(memory)}; allowed: steps / sample_every <= "
                   f"{int(limit // SERIES_BYTES_PER_SAMPLE)}")
    if dev > limit:
        out.append(f"n_particles: got {params.n_particles}; one replica needs about {_gib(dev)} "
                   f"(~{BYTES_PER_PARTICLE.get(params.precision, 2048)} bytes a particle), more "
                   f"than {HOST_MEMORY_SHARE:g} x this machine's {_gib(memory)}; allowed: "
                   f"n_particles <= {int(limit // BYTES_PER_PARTICLE.get(params.precision, 2048))}")
    elif replicas_per_batch * (dev + host) > limit and not out:
        fit = max(1, int(limit // (dev + host)))
        out.append(f"batch_size: {replicas_per_batch} replicas a batch need "
                   f"{_gib(replicas_per_batch * (dev + host))}, more than {HOST_MEMORY_SHARE:g} x "
                   f"this machine's {_gib(memory)}; allowed: batch_size <= {fit}")
    return out


def time_step_problems(scene: str, params, temperatures, gradient_coefficients) -> list[str]:
    """Why a fixed ``params.dt`` cannot run (at or beyond the calibrated stability edge of an
    active effect for this grid: every replica would blow up and be frozen), if it cannot."""
    if params.dt == "auto":
        return []

    ts = time_step_for_scene(scene, params, temperatures, gradient_coefficients)
    effect, edge = min(ts.bounds.items(), key=lambda kv: kv[1])
    if params.dt < edge * (1.0 - 1e-9):
        return []
    return [f"dt: got {params.dt:g}; allowed: dt < {edge:.4g}, the calibrated stability edge of "
            f"{effect} for this grid (dt: auto would take {ts.dt:.4g})"]
