"""How a sweep is tiled into batches: blocks of temperatures x M x replicas, each with an id
that is the hash of its canonical configuration, and the step resolved once for the grid."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from warpvdw.engine.device import resolve_device
from warpvdw.engine.neighbour_list import MAX_ENTRIES
from warpvdw.engine.terms.conduction import rkl2_stages
from warpvdw.scenes.parameters import needed_effects
from warpvdw.scenes.time_step import time_step_for_scene
from warpvdw.schema import config_hash
from warpvdw.sweep.config import SweepConfig
from warpvdw.sweep.resources import (
    device_bytes_per_particle,
    estimated_seconds,
    list_entries_per_particle,
    replica_bytes,
)

#: Default replicas per batch on Warp's (single-threaded) CPU device.
CPU_BATCH_REPLICAS = 64
#: A CPU batch's cost that does not grow with its replicas (a launch's overhead every kernel
#: of every step, the start, the files), in replicas' worth: measured 3.8 s against 6.2 s a
#: replica on sweeps/quick.yaml (one core, 2026-12-16; BENCHMARKS.md).
BATCH_OVERHEAD_POINTS = 0.6


#: Particles per batch aimed at on a GPU (enough to fill an H100-class device).
GPU_TARGET_PARTICLES = 4_000_000


GRID_DIMS = ("temperature", "M", "replica")


@dataclass(frozen=True)
class BatchSpec:
    """One batch: the block temperatures x Ms x replicas [replica_start, replica_stop).

    Attributes:
        batch_id: hash of `batch_config` (16 hex digits); the file is ``batches/<id>.nc``.
        effects: label of the effect set compiled for it (e.g. ``cohesion+capillary+...``).
        temperatures: (bT,) target temperatures [reduced].
        Ms: (bM,) gradient coefficients.
        replica_start, replica_stop: replica index range; seeds seed + replica.
    """

    batch_id: str
    effects: str
    temperatures: tuple[float, ...]
    Ms: tuple[float, ...]
    replica_start: int
    replica_stop: int

    @property
    def n_replicas(self) -> int:
        return self.replica_stop - self.replica_start

    @property
    def n_points(self) -> int:
        """Replicas simulated by the batch: bT x bM x (replica_stop - replica_start)."""
        return len(self.temperatures) * len(self.Ms) * self.n_replicas

    def to_json(self) -> dict:
        return {"id": self.batch_id, "effects": self.effects, "temperature": list(self.temperatures),
                "M": list(self.Ms), "replica": [self.replica_start, self.replica_stop],
                "n_points": self.n_points}

    @classmethod
    def from_json(cls, d: dict) -> "BatchSpec":
        return cls(batch_id=d["id"], effects=d["effects"], temperatures=tuple(d["temperature"]),
                   Ms=tuple(d["M"]), replica_start=int(d["replica"][0]),
                   replica_stop=int(d["replica"][1]))


def batch_config(cfg: SweepConfig, temperatures, Ms, replica_start: int, replica_stop: int) -> dict:
    """Canonical parameters of a batch (its id is `warpvdw.schema.config_hash` of this); also
    what `run_scene` records as the file's ``config`` attribute."""
    ident = cfg.identity()
    return {"format": 1, "scene": cfg.scene, "parameters": ident["parameters"],
            "temperatures": [float(t) for t in temperatures], "M": [float(m) for m in Ms],
            "replicas": [int(replica_start), int(replica_stop)],
            "warpvdw_version": ident["warpvdw_version"]}


def batch_id(cfg: SweepConfig, temperatures, Ms, replica_start: int, replica_stop: int) -> str:
    """The id of a batch: `warpvdw.schema.config_hash` of its `batch_config` (its file name)."""
    return config_hash(batch_config(cfg, temperatures, Ms, replica_start, replica_stop))


def default_batch_size(params, device: str, free_memory: int | None = None) -> int:
    """Most replicas per batch when the sweep file gives no ``batch_size``.

    CPU: `CPU_BATCH_REPLICAS` (for several worker processes see `cpu_batch_size`). CUDA:
    about `GPU_TARGET_PARTICLES` particles per batch, capped so the batch uses at most half
    the free device memory (`device_bytes_per_particle` each) and its neighbour list fits its
    32-bit index (`warpvdw.engine.neighbour_list.MAX_ENTRIES`).

    Args:
        params: `SceneParameters` (n_particles, precision).
        device: resolved Warp device name.
        free_memory: free device memory [bytes]; queried from Warp when None.
    """
    if not str(device).startswith("cuda"):
        return CPU_BATCH_REPLICAS
    n = max(1, int(params.n_particles))
    size = max(1, GPU_TARGET_PARTICLES // n)
    if free_memory is None:
        try:
            import warp as wp

            free_memory = int(wp.get_device(device).free_memory)
        except Exception:  # pragma: no cover - depends on the driver
            free_memory = 0
    if free_memory:
        per = device_bytes_per_particle(params) * n
        size = min(size, max(1, int(0.5 * free_memory // per)))
    # the whole neighbour list within its 32-bit index (neighbour_list.MAX_ENTRIES)
    return min(size, max(1, MAX_ENTRIES // (list_entries_per_particle(params) * n)))


def cpu_batch_size(cfg: SweepConfig, n_workers: int) -> int:
    """The batch size (<= `CPU_BATCH_REPLICAS`) whose tiling finishes soonest on ``n_workers``
    single-threaded CPU worker processes: it minimises the rounds x the time of the largest
    batch, ceil(n_batches / n_workers) x (its points + `BATCH_OVERHEAD_POINTS`), and among
    equals takes the fewest batches."""
    best = None
    for size in range(1, CPU_BATCH_REPLICAS + 1):
        sizes = [s.n_points for s in plan_batches(cfg, size)]
        key = (math.ceil(len(sizes) / n_workers) * (max(sizes) + BATCH_OVERHEAD_POINTS),
               len(sizes))
        if best is None or key < best[0]:
            best = (key, size)
    return best[1]


def tiling_batch_size(cfg: SweepConfig, device: str, n_workers: int = 1,
                      free_memory: int | None = None) -> int:
    """The batch size a new tiling of ``cfg`` uses on ``device`` (a resolved Warp device name):
    the file's ``batch_size``, else on a CPU with ``n_workers`` > 1 worker processes
    `cpu_batch_size`, else `default_batch_size` (``free_memory`` as there)."""
    if cfg.batch_size:
        return cfg.batch_size
    if n_workers > 1 and not device.startswith("cuda"):
        return cpu_batch_size(cfg, n_workers)
    return default_batch_size(cfg.params, device, free_memory)


def _block_shape(nT: int, nM: int, nR: int, size: int) -> tuple[int, int, int]:
    """Block (bT, bM, bR) with bT bM bR <= size, chunks balanced along each axis. With more
    replicas than ``size``, blocks of replicas at one (T, M); else, of the replica chunkings,
    one that tiles every axis evenly, then the one whose block holds the most points (a batch
    nearest ``size``), then the most replicas together."""

    def balanced(n, b):
        b = max(1, min(n, b))
        return math.ceil(n / math.ceil(n / b))

    if nR >= size:
        return 1, 1, balanced(nR, size)
    best = None
    for bR in sorted({balanced(nR, k) for k in range(1, nR + 1)}):
        per = size // bR  # (T, M) points per batch
        bM = balanced(nM, per)
        bT = balanced(nT, per // bM)
        even = nT % bT == 0 and nM % bM == 0 and nR % bR == 0
        key = (even, bT * bM * bR, bR)
        if best is None or key > best[0]:
            best = (key, (bT, bM, bR))
    return best[1]


def effect_groups(cfg: SweepConfig) -> list[tuple[str, tuple[float, ...]]]:
    """[(effects label, Ms)] in ascending M: the Ms sharing one compiled effect set."""
    groups: dict[str, list[float]] = {}
    for M in cfg.Ms:
        groups.setdefault(needed_effects(cfg.scene, cfg.params, [M]).label(), []).append(M)
    return [(label, tuple(ms)) for label, ms in groups.items()]


def plan_batches(cfg: SweepConfig, batch_size: int) -> list[BatchSpec]:
    """Tile the grid into batches of at most ``batch_size`` replicas.

    Each effect group (`effect_groups`) is cut into blocks of bT temperatures x bM Ms x bR
    replicas (`_block_shape`); the blocks of all groups cover every (T, M, replica) point
    exactly once. Order: group, then temperature, M and replica blocks.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size: got {batch_size}; allowed: >= 1")
    temps = list(cfg.temperatures)
    specs = []
    for label, Ms in effect_groups(cfg):
        bT, bM, bR = _block_shape(len(temps), len(Ms), cfg.replicas, batch_size)
        for i in range(0, len(temps), bT):
            for j in range(0, len(Ms), bM):
                for r0 in range(0, cfg.replicas, bR):
                    r1 = min(cfg.replicas, r0 + bR)
                    T_blk, M_blk = tuple(temps[i:i + bT]), tuple(Ms[j:j + bM])
                    bid = batch_id(cfg, T_blk, M_blk, r0, r1)
                    specs.append(BatchSpec(bid, label, T_blk, M_blk, r0, r1))
    return specs


def batch_parameters(cfg: SweepConfig, spec: BatchSpec):
    """`SceneParameters` of a batch: the sweep's, with seed shifted to the batch's first
    replica (so replica k keeps seed ``seed + k``) and temperature / M set to the block's first."""
    return cfg.params.replace(seed=cfg.params.seed + spec.replica_start,
                              temperature=spec.temperatures[0], M=spec.Ms[0])


def resolve_time_step(cfg: SweepConfig) -> SweepConfig:
    """Replace ``dt: auto`` by the step `warpvdw.timestep.time_step_for_scene` chooses for the
    whole grid (from the configuration alone, on the CPU, so it is the same on every rerun and
    a replica's step never depends on its batch); a fixed dt is returned unchanged. With the
    super-time-stepped conduction ``conduction_stages: auto`` is resolved the same way, for
    the grid's dt and Gershgorin bound (`warpvdw.engine.terms.conduction.rkl2_stages`)."""
    p = cfg.params
    split = p.conduction_scheme == "sts" and p.conductivity > 0 and p.conduction_stages == "auto"
    if p.dt != "auto" and not split:
        return cfg

    ts = time_step_for_scene(cfg.scene, p, cfg.temperatures, cfg.Ms)
    if split:
        dt = ts.dt if p.dt == "auto" else float(p.dt)
        p = p.replace(conduction_stages=rkl2_stages(dt, ts.state["conduction_rate"]))
        if cfg.params.dt != "auto":
            return dataclasses.replace(cfg, params=p)
    return dataclasses.replace(cfg, params=p.replace(dt=float(ts.dt)),
                               dt_rule="auto, resolved once for the sweep grid: " + ts.describe(),
                               dt_limiting_effect=ts.limiting)


def describe_sweep(cfg: SweepConfig, device: str | None = None, batch_size: int | None = None,
                   n_workers: int = 1) -> str:
    """One line, e.g. ``"quench, 5 temperatures x 2 M x 4 replicas = 40 points in 3 batches
    (<= 64 replicas a batch, cpu)"``. The batch count uses ``batch_size`` (default: the
    file's, else the default for ``device`` or the file's device when that can be seen, on a
    CPU the tiling `cpu_batch_size` cuts for ``n_workers`` worker processes)."""
    nT, nM = len(cfg.temperatures), len(cfg.Ms)
    head = (f"{cfg.scene}, {nT} temperature{'s' if nT != 1 else ''} x {nM} M x "
            f"{cfg.replicas} replica{'s' if cfg.replicas != 1 else ''} = {cfg.n_points} "
            f"point{'s' if cfg.n_points != 1 else ''}")
    size = batch_size or cfg.batch_size
    where = ""
    if size is None:
        try:
            dev = resolve_device(device or cfg.device)
            size = tiling_batch_size(cfg, dev, n_workers)
            split = n_workers > 1 and not dev.startswith("cuda")
            where = f", default for {dev}" + (f" with {n_workers} worker processes" if split else "")
        except Exception:
            return f"{head}; batches sized at run time on {device or cfg.device}"
    n = len(plan_batches(cfg, size))
    return f"{head} in {n} batch{'es' if n != 1 else ''} (<= {size} replicas a batch{where})"


def plan_report(cfg: SweepConfig, device: str, n_workers: int = 1,
                batch_size: int | None = None) -> str:
    """What ``warpvdw run --dry-run`` prints: the grid, the step, the batches (replicas,
    particles, device and host memory each) and the estimated wall time on ``device`` (a
    resolved Warp device name) with ``n_workers`` CPU worker processes. ``cfg``: its dt
    resolved (`resolve_time_step`)."""
    if batch_size is None:
        batch_size = tiling_batch_size(cfg, device, n_workers)
    specs = plan_batches(cfg, batch_size)
    p = cfg.params
    dev_bytes, host_bytes = replica_bytes(p)
    lines = [describe_sweep(cfg, device, batch_size),
             f"  device: {device}" + (f", {n_workers} worker processes" if n_workers > 1 else ""),
             f"  step: dt = {p.dt:.4g} ({cfg.dt_rule or 'fixed'}); "
             f"{p.equilibration_steps} + {p.steps} steps, a sample every {p.sample_every}",
             f"  particles: {int(p.n_particles)} a replica"
             + (f", box {' x '.join(f'{L:.4g}' for L in p.box)}" if p.box is not None else ""),
             f"  {'batch':<18}{'effects':<52}{'replicas':>9}{'particles':>11}"
             f"{'device GiB':>12}{'host GiB':>10}"]
    for spec in specs:
        n = spec.n_points
        lines.append(f"  {spec.batch_id:<18}{spec.effects:<52}{n:>9}{n * int(p.n_particles):>11}"
                     f"{n * dev_bytes / 2**30:>12.3g}{n * host_bytes / 2**30:>10.3g}")
    seconds, source = estimated_seconds(cfg, device, n_workers)
    lines.append(f"  estimated wall time: {_duration(seconds)} (scaled from {source}; start-up "
                 "and compilation not included; good to a factor of about 2)")
    return "\n".join(lines)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
