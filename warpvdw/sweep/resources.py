"""What a run will need before it starts: memory per replica, samples, a step inside the
stability edge. `run_problems` is asked by `warpvdw validate` and by `warpvdw run` before
anything is created, so a sweep that cannot run is refused with its reason, not found out
by a MemoryError or a batch of frozen replicas."""

from __future__ import annotations

import math
import os

from warpvdw.engine.neighbour_list import list_capacity
from warpvdw.scenes.parameters import needed_effects
from warpvdw.scenes.time_step import time_step_for_scene

#: Conservative device memory per particle (bytes): every array of a batch, the hash grid and
#: the RK4 stages; the neighbour list comes on top (`device_bytes_per_particle`).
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


def list_entries_per_particle(params) -> int:
    """Neighbour-list entries a particle of ``params`` (`SceneParameters`) gets at most
    (`warpvdw.engine.neighbour_list.list_capacity` at the largest support of any effect set:
    an upper bound)."""
    physics = params.physics()
    radius = max(physics.h, physics.H) * (physics.h_max_factor if physics.adaptive_h else 1.0)
    return list_capacity(physics, radius, params.mass, params.mean_density / params.mass,
                         physics.dim)


def device_bytes_per_particle(params) -> int:
    """Device bytes a particle of ``params`` (`SceneParameters`) takes: `BYTES_PER_PARTICLE`
    plus, as if it were on, the neighbour list (4 bytes an entry,
    `list_entries_per_particle`)."""
    list_bytes = 4 * (list_entries_per_particle(params) + 1)
    return BYTES_PER_PARTICLE.get(params.precision, 2048) + list_bytes


def replica_bytes(params) -> tuple[int, int]:
    """(device bytes, host bytes) of one replica of ``params`` (resolved n_particles)."""
    n_samples = params.steps // params.sample_every + 1
    device = device_bytes_per_particle(params) * int(params.n_particles)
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
        per = device_bytes_per_particle(params)
        out.append(f"n_particles: got {params.n_particles}; one replica needs about {_gib(dev)} "
                   f"(~{per} bytes a particle), more than {HOST_MEMORY_SHARE:g} x this "
                   f"machine's {_gib(memory)}; allowed: n_particles <= {int(limit // per)}")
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


#: Measured whole-run throughput in neighbour-pair-steps per second (particles x steps x the
#: mean number of neighbours within the largest support, `mean_neighbours`), and where it was
#: measured: `estimated_seconds` scales a sweep by it.
PAIR_STEPS_PER_SECOND = {
    "cpu": (5.6e6, "sweeps/quick.yaml, 42 s on one core of this project's CPU (2026-12-15)"),
    "cuda": (5.6e9, "the 2026-12-15 phase-diagram run, 388 s on one H200 "
                    "(docs/phase_diagram.md)"),
}


def mean_neighbours(scene: str, params, Ms) -> float:
    """Mean number of particles within the largest support radius of the active terms, at
    the scene's mean number density (from its box and n_particles, or a quench's
    mean_density / mass)."""
    if params.box is not None:
        number_density = int(params.n_particles) / math.prod(params.box)
    else:
        number_density = params.mean_density / params.mass
    radius = params.physics().max_support(needed_effects(scene, params, Ms))
    ball = math.pi * radius**2 if params.dim == 2 else 4.0 / 3.0 * math.pi * radius**3
    return number_density * ball


def estimated_seconds(cfg, device: str, n_workers: int = 1) -> tuple[float, str]:
    """(wall seconds, the measurement it is scaled from) of the whole sweep on ``device``
    (cpu: ``n_workers`` cores at once), from `PAIR_STEPS_PER_SECOND`: an estimate, good to a
    factor of about 2 (the neighbour count of a two-phase scene varies along the box)."""
    kind = "cuda" if str(device).startswith("cuda") else "cpu"
    rate, source = PAIR_STEPS_PER_SECOND[kind]
    p = cfg.params
    steps = p.equilibration_steps + p.steps
    work = cfg.n_points * int(p.n_particles) * steps * mean_neighbours(cfg.scene, p, cfg.Ms)
    return work / (rate * (max(1, n_workers) if kind == "cpu" else 1)), source
