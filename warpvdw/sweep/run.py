"""Sweeps: tile a temperature x M x replica grid into batches, run them (locally or one Dask
task per batch), write one netCDF file per batch, resume, report, and open the result.

A sweep directory holds::

    DIR/sweep.yaml              copy of the sweep file that created the directory
    DIR/manifest.json           the sweep's identity (hash), grid and every batch with its points
    DIR/batches/<batch_id>.nc   one finished batch (written atomically; attribute complete = 1)
    DIR/failures/<batch_id>.json  why a batch failed (traceback); removed once it succeeds
    DIR/index.csv               one row per point: its batch, status and reason (`sweep.index`),
                                rewritten as each batch finishes or fails
    DIR/.lock                   held while ``warpvdw run`` works in the directory

Tiling. Points that share an effect set (M = 0: capillary term off; M > 0: on) and the
geometry (every point of a sweep shares it) go in the same batches; each batch is a block
temperatures x Ms x replicas (a hyper-rectangle of the grid) of at most ``batch_size``
replicas, and the blocks cover the grid exactly once. Replica k of a point always has seed
``seed + k``, so results do not depend on the tiling.

Batch id: hash of the batch's canonical parameters (scene, scene parameters including steps,
dt, integrator and precision, its temperatures, Ms and replica range, package version) =
the ``config_hash`` attribute that `warpvdw.scenes.runner.run_scene` writes. A batch counts as done
when its file exists, opens, has ``complete = 1`` and its ``batch_id``, ``config_hash`` and
``sweep_hash`` match: a rerun skips it. Files are renamed into place only once fully written,
so a run killed at any moment loses at most the batches in flight.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from warpvdw.engine.device import usable_cores
from warpvdw.io import prepare_output_dir, write_json_atomic, write_text_atomic
from warpvdw.problems import ConfigError
from warpvdw.progress import progress_bar
from warpvdw.sweep.batch import _batch_task, _probe_device, record_failure
from warpvdw.sweep.config import Cluster, SweepConfig, load_sweep
from warpvdw.sweep.directory import (
    BATCHES_DIR,
    FAILURES_DIR,
    MANIFEST,
    SWEEP_COPY,
    SweepError,
    _check_directory,
    _locked,
    _manifest_specs,
    _new_manifest,
    _recover_tiling,
    _removed_if_unused,
    _replica_outcomes,
    _scan,
    format_verdict_counts,
)
from warpvdw.sweep.index import INDEX, PointIndex
from warpvdw.sweep.plan import (
    CPU_BATCH_REPLICAS,
    batch_id,
    default_batch_size,
    describe_sweep,
    plan_batches,
    plan_report,
    resolve_time_step,
    tiling_batch_size,
)
from warpvdw.sweep.resources import (
    memory_problems,
    time_step_problems,
)

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------- tiling


# --------------------------------------------------------------------------- one batch


# --------------------------------------------------------------------------- directory


# --------------------------------------------------------------------------- summary

@dataclass
class Summary:
    """Outcome of `run_sweep`.

    Attributes:
        out_dir: the sweep directory.
        description: the sweep's one-line description.
        n_batches: batches of the sweep.
        ran: ids of batches that finished in this run.
        resumed: those of them that continued from a checkpoint of an earlier run.
        skipped: ids of batches already finished before this run.
        failed: id -> reason of batches that failed (in this run or before, not yet redone).
        pending: ids of batches neither finished nor failed.
        replica_counts: status -> number of replicas over finished batches.
        unstable: unstable replicas, dicts with temperature, M, replica, failure_step,
            failure_reason, batch_id.
        elapsed_s: wall-clock seconds of the run.
        notes: anything else the user should know.
    """

    out_dir: Path
    description: str
    n_batches: int
    ran: list[str] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    pending: list[str] = field(default_factory=list)
    replica_counts: dict[str, int] = field(default_factory=dict)
    unstable: list[dict] = field(default_factory=list)
    elapsed_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when every batch finished and no replica went unstable."""
        return not self.failed and not self.pending and not self.unstable

    def report(self, max_lines: int = 20) -> str:
        """Human-readable summary (the text `warpvdw run` prints)."""
        L = [f"sweep {self.out_dir}: {self.description}",
             f"  batches: {len(self.ran)} run now, {len(self.skipped)} already done, "
             f"{len(self.failed)} failed, {len(self.pending)} pending, of {self.n_batches} "
             f"({self.elapsed_s:.1f} s)"]
        if self.resumed:
            L.append(f"  resumed from checkpoints of an earlier run: {len(self.resumed)} of the "
                     f"{len(self.ran)} batches run now")
        c = self.replica_counts
        L.append(f"  replicas in finished batches: {format_verdict_counts(c)}")
        if self.ran and not c.get("ok", 0):
            L.append("  no replica gave a liquid density that is a result: see status_reason "
                     "in the batch files, or `warpvdw analyze`")
        if self.unstable:
            L.append(f"  unstable replicas ({len(self.unstable)}):")
            for u in self.unstable[:max_lines]:
                if "temperature" in u:
                    L.append(f"    T={u['temperature']:g} M={u['M']:g} replica={u['replica']} "
                             f"step {u['failure_step']}: {u['failure_reason']} "
                             f"(batch {u['batch_id']})")
                else:
                    L.append(f"    batch {u['batch_id']}: {u['failure_reason']}")
            if len(self.unstable) > max_lines:
                L.append(f"    ... and {len(self.unstable) - max_lines} more")
        if self.failed:
            L.append(f"  failed batches ({len(self.failed)}; details in "
                     f"{Path(self.out_dir) / FAILURES_DIR}/<id>.json; rerun to retry them):")
            for bid, reason in list(self.failed.items())[:max_lines]:
                L.append(f"    {bid}: {reason.splitlines()[0] if reason else '?'}")
            if len(self.failed) > max_lines:
                L.append(f"    ... and {len(self.failed) - max_lines} more")
        if self.pending:
            L.append(f"  pending batches: {', '.join(self.pending[:max_lines])}"
                     + (" ..." if len(self.pending) > max_lines else ""))
        L += [f"  note: {n}" for n in self.notes]
        L.append("  result: " + ("ok" if self.ok else "NOT ok") +
                 f"; open with warpvdw.open_sweep({str(self.out_dir)!r})")
        if self.ran or self.skipped:
            L.append(f"  points: {Path(self.out_dir) / INDEX} (one row per temperature, M, "
                     "replica: batch, status, reason)")
            L.append(f"  next: warpvdw analyze {self.out_dir} --out {Path(self.out_dir) / 'report'}")
        return "\n".join(L)


# --------------------------------------------------------------------------- executors

def _run_local(cfg, specs, out, device, progress, on_done) -> list[dict]:
    """Run ``specs`` here, in turn; ``on_done(spec, result)`` after each."""
    results = []
    bar = progress_bar(len(specs), "batches", "batch", enabled=progress)
    try:
        for spec in specs:
            bar.set_postfix_str(f"{spec.n_points} replicas, {spec.effects.count('+') + 1} effects")
            t0 = time.monotonic()
            res = _batch_task(cfg, spec, str(out), device=device, progress=progress)
            _log_batch(spec, res, time.monotonic() - t0)
            results.append(res)
            on_done(spec, res)
            if res["state"] == "failed":
                bar.write(f"batch {spec.batch_id} failed: {res['reason']}")
            bar.update(1)
    finally:
        bar.close()
    return results


def _log_batch(spec, res: dict, seconds: float | None) -> None:
    took = f" in {seconds:.1f} s" if seconds is not None else ""
    log.info("batch %s (%d replicas, T %s, M %s) %s%s", spec.batch_id, spec.n_points,
             "/".join(f"{t:g}" for t in spec.temperatures), "/".join(f"{m:g}" for m in spec.Ms),
             res["state"], took)


@contextlib.contextmanager
def _dask_client(where: "_Where", resources: dict | None, fork: bool = False):
    """A distributed Client on an existing scheduler, or on a cluster we start (and stop): a
    LocalCluster of ``where.workers`` or, for ``cluster.kind: slurm``, SLURM jobs. ``fork``:
    the local workers are forked from this process (CPU work only, see below)."""
    import dask
    from distributed import Client, LocalCluster

    cl = where.cluster
    cluster = None
    local = where.scheduler is None and not where.slurm
    # A local CPU worker forked from this process has warpvdw and Warp loaded already: it
    # starts at once instead of after a fresh interpreter's ~2.5 s of imports (sweeps/quick.yaml
    # on 2 cores: 25.0 -> 20.4 s, BENCHMARKS.md). Never for GPU workers: a forked child cannot
    # use its parent's CUDA context. The setting stays while the cluster lives (a lost worker
    # is restarted the same way); allowed-failures: a worker lost while it runs a batch, the
    # batch is tried again this many times.
    # A GPU worker is not daemonic, so that it may start the processes that analyse its
    # samples' fields while its GPU steps on (`warpvdw.scenes.field_analysis`).
    config = {"distributed.scheduler.allowed-failures": cl.retries,
              "distributed.worker.multiprocessing-method": "fork" if fork else "spawn",
              "distributed.worker.daemon": fork}
    with dask.config.set(config) if local else contextlib.nullcontext():
        try:
            if where.scheduler is not None:
                try:
                    client = Client(where.scheduler, timeout="30s")
                except Exception as exc:
                    raise SweepError([f"scheduler: cannot connect to {where.scheduler!r} ({exc}); "
                                      "allowed: the address of a running dask scheduler, e.g. "
                                      "tcp://host:8786"]) from None
                _log_dashboard(client)
            elif where.slurm:
                from warpvdw.sweep import slurm

                cluster = slurm.start_cluster(cl)
                client = Client(cluster)
                _log_dashboard(client)
                log.warning("%s; %d SLURM job%s submitted (squeue -u $USER), waiting for the "
                            "first worker", slurm.describe(cl), cl.jobs,
                            "s" if cl.jobs != 1 else "")
                log.info("SLURM job script:\n%s", cluster.job_script())
            else:
                # no dashboard; the scheduler's HTTP server still starts, so on a free port:
                # at the default 8787, taken by another sweep or notebook, distributed warns
                cluster = LocalCluster(n_workers=where.workers,
                                       threads_per_worker=cl.threads_per_worker, processes=True,
                                       dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                                       resources=resources)
                client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()


def _log_dashboard(client) -> None:
    """The dashboard link of the scheduler ``client`` talks to, on the log: at warning level,
    so that ``warpvdw run`` shows it by default (``-q`` hides it)."""
    try:
        link = client.dashboard_link or ""
    except Exception:       # a scheduler without a dashboard service
        link = ""
    if link:
        log.warning("dask dashboard: %s", link)
    else:
        log.warning('dask dashboard: not running (the scheduler needs bokeh: pip install '
                    '"warpvdw[slurm]")')


def _workers_with(client, resource: str) -> int:
    try:
        info = client.scheduler_info(n_workers=-1)
    except TypeError:  # older distributed
        info = client.scheduler_info()
    return sum(1 for w in info.get("workers", {}).values() if w.get("resources", {}).get(resource, 0) >= 1)


def _run_dask(client, cfg, specs, out, device, progress, resources, spread_gpus,
              on_done, retries: int = Cluster.retries) -> list[dict]:
    """One Dask task per batch of ``specs``; ``on_done(spec, result)`` here (the client) as
    each task ends. A batch that raises is tried again ``retries`` times (on any worker; it
    resumes from its checkpoint) and recorded as failed here when its last try fails."""
    import uuid

    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    futures = {}
    for spec in specs:
        fut = client.submit(_batch_task, cfg, spec, str(out), device, spread_gpus, False,
                            raise_errors=True, key=f"warpvdw-batch-{spec.batch_id}-{token}",
                            pure=False, resources=resources, retries=retries)
        futures[fut.key] = (fut, spec)
    results = []
    bar = progress_bar(len(specs), "batches (dask)", "batch", enabled=progress)
    try:
        for fut in as_completed([f for f, _ in futures.values()]):
            spec = futures[fut.key][1]
            if fut.status == "finished":
                res = fut.result()
            else:  # its last try raised, or its workers died (KilledWorker), or cancelled
                exc = fut.exception()
                tb = "".join(traceback.format_exception(type(exc), exc, fut.traceback()))
                res = record_failure(out, spec, f"{type(exc).__name__}: {exc}", tb, device)
            if res["state"] == "failed":
                bar.write(f"batch {spec.batch_id} failed: {res['reason']}")
            _log_batch(spec, res, None)
            results.append(res)
            on_done(spec, res)
            bar.update(1)
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        bar.close()
    return results


# --------------------------------------------------------------------------- run / status

def run_problems(cfg: SweepConfig, device: str | None = None) -> list[str]:
    """Why the sweep cannot run on ``device`` (default: its own), checked before anything is
    created: a step at the stability edge, batches or series beyond the machine's memory."""
    on_cpu = (device or cfg.device or "cpu") == "cpu"
    replicas = cfg.batch_size or (CPU_BATCH_REPLICAS if on_cpu else 1)
    problems = memory_problems(cfg.params, min(replicas, cfg.n_points))
    if problems:   # the step check builds probe replicas: not of a size that does not fit
        return problems
    return time_step_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms)


def run_sweep(sweep_path, out_dir, device: str | None = None, scheduler: str | None = None,
              workers: int | str | None = None, progress: bool = True,
              overrides: dict | None = None) -> Summary:
    """Run (or resume) a sweep into ``out_dir``.

    Validates the file, refuses a directory holding another sweep, fixes the tiling on the
    first run (recorded in ``manifest.json``; later runs reuse it whatever the device), skips
    finished batches, runs the others and writes each file atomically. A batch that raises is
    recorded in ``failures/<id>.json`` and the rest carry on.

    Args:
        sweep_path: YAML sweep file (`warpvdw.config.load_sweep`).
        out_dir: sweep directory (created).
        device: overrides the file's ``device`` (cpu, cuda, cuda:N; None: file, else auto).
        scheduler: address of a running Dask scheduler: one task per batch there
            (overrides the ``cluster:`` section, a slurm one too). Without it or
            ``workers``, ``cluster: {kind: slurm}`` submits SLURM jobs (`warpvdw.sweep.slurm`).
            On Dask a batch that raises or loses its worker is tried again
            ``cluster.retries`` times (default 2).
        workers: start a local Dask cluster of this many worker processes (overrides
            ``cluster.n_workers``; 1: run here, in turn). ``"auto"`` (what ``warpvdw run``
            passes by default): on the CPU, one worker process per usable core, at most one
            per batch, and a new tiling cut so that every core has a batch; on a GPU, or with
            a ``cluster:`` section or a scheduler, as if not given. None, and no ``cluster:``
            section: run here, in turn.
        progress: tqdm bars for batches (and, run locally, steps).
        overrides: ``key -> value`` replacing keys of the file (``--set``; see
            `warpvdw.sweep.config.apply_overrides`); a resumed run must give the same.
    Returns:
        `Summary`; ``summary.ok`` is False when a batch failed or a replica went unstable.
    Raises:
        ConfigError: invalid sweep file; `SweepError` for a directory of another sweep, a
            locked directory, an unreachable scheduler or a device that is not there.
    """
    t0 = time.monotonic()
    cfg = load_sweep(sweep_path, overrides)
    problems = run_problems(cfg, device)
    if problems:
        raise ConfigError(problems, str(sweep_path))
    cfg = resolve_time_step(cfg)
    out = Path(out_dir)
    where = _Where.of(cfg, device, scheduler, workers)
    if where.slurm:
        from warpvdw.sweep import slurm

        slurm.check_can_submit()
    if out.exists():
        _check_directory(out, cfg)  # refuse before creating anything
    # the device a local run (or a local cluster) will use: checked before anything is created
    local_probe = None if where.remote else _probe_or_error(where.requested)
    created = not out.exists()
    prepare_output_dir(out)
    with _removed_if_unused(out, created), _locked(out):
        manifest = _check_directory(out, cfg)
        notes = []
        with contextlib.ExitStack() as stack:
            if where.remote:   # the workers' device decides the tiling
                client, probe, spread = _connect(stack, where, None)
                manifest, specs = _tiling(out, cfg, manifest, probe, notes)
            else:
                manifest, specs = _tiling(out, cfg, manifest, local_probe, notes,
                                          n_workers=where.cpu_workers(local_probe))
            description = describe_sweep(cfg, batch_size=manifest.get("batch_size"))
            states = _scan(out, manifest)
            todo = [st.spec for st in states if st.state != "finished"]
            skipped = [st.spec.batch_id for st in states if st.state == "finished"]
            _remove_stale_temporaries(out, todo)
            if not where.remote:
                where = where.for_batches(len(todo), local_probe, notes)
                client, probe, spread = _connect(stack, where, local_probe)
            index = PointIndex.scan(out, _scan(out, manifest))     # DIR/index.csv
            results = _execute(cfg, todo, out, client, where, probe, spread, progress,
                               index.update) if todo else []
        final = _scan(out, manifest)
        counts, unstable = _replica_outcomes(out, final)
        ran = [r["batch_id"] for r in results if r["state"] == "finished"]
        resumed = [r["batch_id"] for r in results if r["state"] == "finished" and r.get("resumed")]
        return Summary(out_dir=out, description=description, n_batches=len(final), ran=ran,
                       skipped=skipped, resumed=resumed,
                       failed={st.spec.batch_id: st.reason for st in final if st.state == "failed"},
                       pending=[st.spec.batch_id for st in final if st.state == "pending"],
                       replica_counts=counts, unstable=unstable,
                       elapsed_s=time.monotonic() - t0, notes=notes)


@dataclass(frozen=True)
class _Where:
    """Where a sweep runs: here, a local Dask cluster of ``workers``, or a ``scheduler``;
    ``auto_cores`` > 0: one local worker process per core when the device is the CPU."""

    requested: str | None
    scheduler: str | None
    workers: int | None
    cluster: Cluster
    gpu_resource: str
    auto_cores: int = 0
    slurm: bool = False

    @classmethod
    def of(cls, cfg: SweepConfig, device, scheduler, workers) -> "_Where":
        if workers == "auto":
            workers, auto = None, scheduler is None and cfg.cluster is None
        else:
            auto = False
        if scheduler is not None and workers is not None:
            raise SweepError(["--scheduler and --workers: give one (an existing cluster or a "
                              "local one)"])
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            raise SweepError([f"--workers: got {workers!r}; allowed: an integer >= 1 or auto"])
        cl = cfg.cluster or Cluster()
        slurm = cl.kind == "slurm" and scheduler is None and workers is None
        if scheduler is None and workers is None and cl.kind == "dask":
            scheduler, workers = cl.scheduler, cl.n_workers
        if workers == 1 and scheduler is None:
            workers = None          # one worker: run here, no cluster
        requested = device if device is not None else cfg.device
        if slurm and requested not in (None, "cuda"):
            raise SweepError([f"--device: got {requested!r}; allowed: cuda with cluster.kind: "
                              "slurm (each worker sees only its own GPU), or --workers N / "
                              "--scheduler ADDRESS to run elsewhere"])
        return cls(requested=requested, scheduler=scheduler, workers=workers, cluster=cl,
                   gpu_resource=cl.gpu_resource, auto_cores=usable_cores() if auto else 0,
                   slurm=slurm)

    def cpu_workers(self, probe: dict) -> int:
        """Worker processes a new CPU tiling is cut for (1: no split)."""
        if probe["device"].startswith("cuda"):
            return 1
        return self.auto_cores or self.workers or 1

    def for_batches(self, n_todo: int, probe: dict, notes: list) -> "_Where":
        """The automatic choice made for ``n_todo`` batches: min(cores, batches) local worker
        processes on the CPU (none, i.e. here, for one), here on a GPU."""
        if not self.auto_cores:
            return self
        n = min(self.auto_cores, n_todo) if not probe["device"].startswith("cuda") else 1
        if n > 1:
            notes.append(f"{n} batches at a time, one worker process per CPU core "
                         f"({self.auto_cores} cores; --workers 1 runs them in turn)")
        return dataclasses.replace(self, workers=n if n > 1 else None)

    @property
    def dask(self) -> bool:
        return self.remote or self.workers is not None

    @property
    def remote(self) -> bool:
        """The batches run on machines we do not see: their device decides the tiling."""
        return self.scheduler is not None or self.slurm


def _connect(stack, where: _Where, local_probe):
    """(Dask client or None, the device probe, whether batches spread over the GPUs)."""
    if where.dask and not where.remote:
        probe = local_probe
        cuda = probe["device"].startswith("cuda")
        resources = {where.gpu_resource: 1} if cuda else None
        client = stack.enter_context(_dask_client(where, resources, fork=not cuda))
        return client, probe, cuda and where.requested in (None, "cuda")
    if where.remote:
        client = stack.enter_context(_dask_client(where, None))
        try:
            probe = client.submit(_probe_device, where.requested, pure=False).result()
        except ValueError as exc:
            raise SweepError([f"device (on the cluster's workers): {exc}"]) from None
        if where.slurm and not probe["device"].startswith("cuda"):
            raise SweepError([f"cluster.kind: slurm, but the workers (on {probe['host']}) see no "
                              "GPU; check cluster.gpus_per_job, cluster.queue and the GPU "
                              "directive (--gres) in `warpvdw run --dry-run`"])
        log.info("first worker on %s: %s", probe["host"], probe["device"])
        return client, probe, False
    return None, local_probe, False


def _tiling(out: Path, cfg: SweepConfig, manifest, probe: dict, notes: list, n_workers: int = 1):
    """(manifest, batch specs): the directory's tiling, or a new one (written) on its first run
    (rebuilt to fit the batch files a lost manifest left), cut for ``n_workers`` CPU worker
    processes when the file gives no batch_size."""
    if manifest is not None:
        specs = _manifest_specs(manifest)
        expect = {batch_id(cfg, s.temperatures, s.Ms, s.replica_start, s.replica_stop)
                  for s in specs}
        if expect != {s.batch_id for s in specs}:
            raise SweepError([f"{out / MANIFEST}: batch ids do not match their points (edited by "
                              "hand, or another warpvdw version); use another --out directory"])
        if cfg.batch_size and cfg.batch_size != manifest.get("batch_size"):
            notes.append(f"batch_size {cfg.batch_size} ignored: this directory keeps the tiling "
                         f"of its first run (batch_size {manifest.get('batch_size')})")
        return manifest, specs
    size = tiling_batch_size(cfg, probe["device"], n_workers, probe.get("free_memory") or None)
    recovered = _recover_tiling(out, cfg, size)   # a manifest lost, batches kept
    if recovered is not None and recovered != size:
        notes.append(f"{MANIFEST} was missing: rebuilt from {SWEEP_COPY} and the finished batch "
                     f"files (their tiling: {recovered} replicas a batch)")
    size = recovered or size
    specs = plan_batches(cfg, size)
    manifest = _new_manifest(cfg, specs, size, probe["device"])
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / MANIFEST, manifest)
    if not (out / SWEEP_COPY).exists():
        write_text_atomic(out / SWEEP_COPY, cfg.text)
    return manifest, specs


def _remove_stale_temporaries(out: Path, todo) -> None:
    """Leftovers of batch writes that were killed."""
    for spec in todo:
        for tmp in (out / BATCHES_DIR).glob(f".{spec.batch_id}.nc.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def _execute(cfg: SweepConfig, todo, out: Path, client, where: _Where, probe: dict, spread: bool,
             progress: bool, on_done) -> list[dict]:
    """Run the batches still to do, here or on the Dask cluster; their small summaries
    (each also given to ``on_done(spec, result)`` as it comes)."""
    if client is None:
        return _run_local(cfg, todo, out, probe["device"], progress, on_done)
    resources = {where.gpu_resource: 1} if probe["device"].startswith("cuda") else None
    if resources and where.remote and _workers_with(client, where.gpu_resource) == 0:
        raise SweepError([f"cluster: no worker offers the resource {where.gpu_resource!r}; start "
                          f"workers with `dask worker ADDRESS --resources {where.gpu_resource}=1` "
                          "(one per GPU), or set cluster.gpu_resource"])
    return _run_dask(client, cfg, todo, out, where.requested, progress, resources, spread,
                     on_done, retries=where.cluster.retries)


def _probe_or_error(device):
    try:
        return _probe_device(device)
    except ValueError as exc:
        raise SweepError([str(exc)]) from None


# --------------------------------------------------------------------------- open




def dry_run(sweep_path, device: str | None = None, workers: int | str | None = None,
            overrides: dict | None = None) -> str:
    """The plan of `run_sweep` with the same arguments (`warpvdw.sweep.plan.plan_report`),
    checked as a run would check it; nothing is created."""
    cfg = load_sweep(sweep_path, overrides)
    problems = run_problems(cfg, device)
    if problems:
        raise ConfigError(problems, str(sweep_path))
    cfg = resolve_time_step(cfg)
    where = _Where.of(cfg, device, None, workers)
    if where.slurm:     # planned for a GPU of unknown free memory: nothing here is probed
        from warpvdw.sweep import slurm

        script = slurm.job_script(where.cluster)
        size = cfg.batch_size or default_batch_size(cfg.params, "cuda", free_memory=0)
        return "\n".join([
            plan_report(cfg, "cuda", batch_size=size), f"  {slurm.describe(where.cluster)}; "
            "the wall time above is for one GPU; without batch_size, the batches are sized on "
            "the workers' GPU at run time",
            f"  SLURM job script (each of the {where.cluster.jobs} jobs; the scheduler address "
            "is filled in at run time):", "", script])
    probe = _probe_or_error(where.requested)
    n = where.cpu_workers(probe) if not where.remote else 1
    return plan_report(cfg, probe["device"], n_workers=n)
