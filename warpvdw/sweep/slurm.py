"""``cluster: {kind: slurm}``: the sweep's batches on SLURM GPU jobs, through dask-jobqueue.

The run starts a `dask_jobqueue.SLURMCluster` (its scheduler in the ``warpvdw run`` process,
on the login node), keeps ``cluster.jobs`` jobs running while the sweep runs and cancels them
at the end. Each job books ``gpus_per_job`` GPUs (``--gres=gpu:N``) and starts one worker
process per GPU (``dask worker --nworkers N --nthreads 1``), each offering the resource
``GPU=1``, so the scheduler runs one batch per GPU at a time.

GPU pinning. The N workers of a job come from one command, so they inherit one environment:
SLURM's ``CUDA_VISIBLE_DEVICES`` lists all N GPUs and every worker would take the first.
Each worker's nanny loads this module (``--preload-nanny warpvdw.sweep.slurm``) and sets the
``CUDA_VISIBLE_DEVICES`` of the worker process it is about to spawn to entry i of that list, i
being the worker's index in its job (its name ``warpvdw-<job>-<i>``). The worker then sees one
GPU, as ``cuda:0``, before Warp or CUDA start in it: no device argument to get wrong, no
CUDA context of every process on GPU 0, and a worker its nanny restarts keeps its GPU. (dask-cuda's
``dask-cuda-worker`` does the same per worker, but is another dependency and does not take
dask-jobqueue's ``--nworkers`` command line.)

Lost workers and walltime. Workers retire a little before the job's walltime (``--lifetime``);
a job whose workers are all gone (walltime, a lost node) is replaced by a new one
(`_KeepJobs`); the batches it ran are tried again (``cluster.retries``) and resume from
their checkpoints.

``dask_jobqueue`` is imported here only, when a slurm cluster is used (extra
``warpvdw[slurm]``).
"""

from __future__ import annotations

import asyncio
import logging
import os
import shutil
import time
import warnings

from warpvdw.sweep.config import Cluster, walltime_seconds
from warpvdw.sweep.directory import SweepError

log = logging.getLogger(__name__)

#: SLURM job name (``squeue``) and the cluster's name: workers are ``warpvdw-<job>[-<i>]``.
JOB_NAME = "warpvdw"
#: A job none of whose workers has been connected for this long [s] has ended.
JOB_LOST_AFTER_S = 60.0
#: The scheduler address of a job script shown before any scheduler runs (``--dry-run``).
PLACEHOLDER_ADDRESS = "tcp://<scheduler-address>:8786"
INSTALL_HINT = 'pip install "warpvdw[slurm]" (in a clone: pip install -e ".[slurm]")'


def _jobqueue():
    try:
        import dask_jobqueue
    except ImportError:
        raise SweepError([f"cluster.kind: slurm needs dask-jobqueue, which is not installed; "
                          f"install it with: {INSTALL_HINT}"]) from None
    return dask_jobqueue


def check_can_submit() -> None:
    """Raise `SweepError` (one line) when this machine cannot submit SLURM jobs: no
    dask-jobqueue, or no ``sbatch`` on PATH."""
    _jobqueue()
    if shutil.which("sbatch") is None:
        raise SweepError(["cluster.kind: slurm, but sbatch is not on PATH: run `warpvdw run` on "
                          "a SLURM login node (`warpvdw run --dry-run` shows the job script "
                          "anywhere)"])


def lifetime_args(walltime: str | None) -> list[str]:
    """``dask worker`` options that retire a worker before its job's ``walltime`` (a SLURM time
    limit; None: dask-jobqueue's configured one): ``--lifetime`` walltime - margin with a
    ``--lifetime-stagger`` of margin / 4, margin 10 % of the walltime within [2, 10] min;
    none for a walltime under 8 min."""
    if walltime is None:
        import dask

        walltime = dask.config.get("jobqueue.slurm.walltime", None)
    seconds = walltime_seconds(str(walltime)) if walltime is not None else None
    if seconds is None or seconds < 480:
        return []
    margin = min(600, max(120, seconds // 10))
    return ["--lifetime", f"{seconds - margin}s", "--lifetime-stagger", f"{margin // 4}s"]


def slurm_options(cl: Cluster) -> dict:
    """`dask_jobqueue.SLURMCluster` / `SLURMJob` keywords of the ``cluster:`` section: one
    worker process per GPU with one thread (``cores_per_job`` books the CPUs), the GPU
    resource, the pinning preload, the lifetime, the GPU directive. The lists of
    dask-jobqueue's configuration (``jobqueue.slurm``: worker-extra-args,
    job-extra-directives) are kept, ours appended."""
    import dask

    extra = list(dask.config.get("jobqueue.slurm.worker-extra-args", None) or [])
    extra += ["--resources", f"{cl.gpu_resource}=1", "--preload-nanny", __name__]
    extra += lifetime_args(cl.walltime)
    opts = dict(cores=cl.gpus_per_job, processes=cl.gpus_per_job, memory=cl.memory,
                nanny=True, job_name=JOB_NAME, worker_extra_args=extra)
    if cl.local_directory:
        opts["local_directory"] = cl.local_directory
    if cl.python:
        opts["python"] = cl.python
    directives = list(dask.config.get("jobqueue.slurm.job-extra-directives", None) or [])
    directives += list(cl.job_extra_directives)
    if not any(d.strip().startswith(("--gres", "--gpus", "-G")) for d in directives):
        directives.append(f"--gres=gpu:{cl.gpus_per_job}")
    opts["job_extra_directives"] = directives
    for key in ("queue", "account", "walltime"):
        if getattr(cl, key) is not None:
            opts[key] = getattr(cl, key)
    if cl.cores_per_job is not None:
        opts["job_cpu"] = cl.cores_per_job
    return opts


def job_script(cl: Cluster, address: str = PLACEHOLDER_ADDRESS) -> str:
    """The script each of the section's SLURM jobs runs (the first job's; the others differ in
    the worker name only). Needs dask-jobqueue, not SLURM."""
    jq = _jobqueue()
    return jq.slurm.SLURMJob(address, name=f"{JOB_NAME}-0", **slurm_options(cl)).job_script()


def describe(cl: Cluster) -> str:
    """One line: the jobs, GPUs and workers of the section."""
    n = cl.jobs * cl.gpus_per_job
    return (f"cluster: slurm, {cl.jobs} job{'s' if cl.jobs != 1 else ''} x {cl.gpus_per_job} "
            f"GPU{'s' if cl.gpus_per_job != 1 else ''} = {n} worker{'s' if n != 1 else ''}, "
            f"one batch per GPU at a time, {cl.retries} retries a batch")


def start_cluster(cl: Cluster):
    """A started `SLURMCluster` keeping ``cl.jobs`` jobs (submitted now) that tries a batch
    whose worker was lost ``cl.retries`` more times. Close it to cancel the jobs."""
    import dask

    jq = _jobqueue()
    # the scheduler (here, in this process) reads it when it starts
    # the dashboard takes 8787 if free, else another port (the run logs its link), without
    # distributed's three-line warning on stderr
    with dask.config.set({"distributed.scheduler.allowed-failures": cl.retries}), \
            warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        cluster = jq.SLURMCluster(name=JOB_NAME, **slurm_options(cl))
    try:
        # submit now, here (what scale() would do in the background), so that sbatch
        # refusing the job is an error, not a log line while the run waits for workers
        while len(cluster.worker_spec) < cl.jobs:
            cluster.worker_spec.update(cluster.new_worker_spec())
        try:
            cluster.sync(cluster._correct_state)
        except RuntimeError as exc:
            from distributed.core import Status

            for job in cluster.workers.values():   # (closing asserts that every job ended)
                if job.job_id is None:
                    job.status = Status.failed
            raise SweepError([f"cluster: sbatch refused the job: {_sbatch_error(exc)} (see "
                              "`warpvdw run --dry-run` for the job script)"]) from None
        cluster.adapt(minimum_jobs=cl.jobs, maximum_jobs=cl.jobs, Adaptive=_KeepJobs)
    except BaseException:
        cluster.close()      # cancels the jobs submitted
        raise
    return cluster


def _sbatch_error(exc: Exception) -> str:
    """What sbatch said on stderr, in one line, from dask-jobqueue's RuntimeError."""
    text = str(exc)
    said = text.split("stderr:", 1)[1] if "stderr:" in text else text
    return " ".join(said.split()) or text.splitlines()[0]


def _adaptive_class():
    from distributed.deploy.adaptive import Adaptive

    return Adaptive


class _KeepJobs(_adaptive_class()):
    """Adaptive scaling held at ``cl.jobs`` jobs that also replaces a job that ended.

    dask-jobqueue keeps an ended job (walltime, a lost node) in its plan, and never notices
    one of several workers ending (its workers' names are not the job's), so the cluster
    would stay short of it and a sweep could wait for workers that never come. A job whose
    workers were all connected once and are all gone for `JOB_LOST_AFTER_S` is dropped from
    the plan; the adaptive loop then submits a new one to make up the number."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._seen: set = set()
        self._gone_since: dict = {}
        self._closing: set = set()

    async def recommendations(self, target: int) -> dict:
        cluster = self.cluster
        job_of = {}
        for name, spec in cluster.worker_spec.items():
            for suffix in spec.get("group", [""]):
                job_of[f"{name}{suffix}"] = name
        alive = {job_of[w] for w in map(str, self.observed) if w in job_of}
        self._seen |= alive
        now = time.monotonic()
        for name in list(cluster.worker_spec):
            if name in self._seen and name not in alive:
                since = self._gone_since.setdefault(name, now)
                if now - since >= JOB_LOST_AFTER_S:
                    # out of the plan and of the started jobs (its name may come back, for
                    # the job that replaces it); scancel whatever is left of it
                    del cluster.worker_spec[name]
                    job = cluster.workers.pop(name, None)
                    if job is not None:
                        closing = asyncio.ensure_future(job.close())
                        self._closing.add(closing)
                        closing.add_done_callback(self._closing.discard)
                    self._seen.discard(name)
                    self._gone_since.pop(name)
                    log.warning("SLURM job %s ended (walltime or a lost node): submitting "
                                "another", getattr(job, "job_id", None) or name)
            else:
                self._gone_since.pop(name, None)
        return await super().recommendations(target)


def worker_gpu(name, visible: str | None) -> str:
    """The ``CUDA_VISIBLE_DEVICES`` of the worker named ``name``: entry i of ``visible``
    (the job's ``CUDA_VISIBLE_DEVICES``, which SLURM sets to the job's GPUs) for the i-th
    worker of a job of several (``warpvdw-<job>-<i>``), the first for a job's only worker
    (``warpvdw-<job>``); the index itself when ``visible`` is empty."""
    parts = str(name).split("-")
    several = len(parts) == 3 and parts[0] == JOB_NAME and parts[2].isdigit()
    index = int(parts[2]) if several else 0
    devices = [d.strip() for d in (visible or "").split(",") if d.strip()]
    if not devices:
        return str(index)
    if index >= len(devices):
        log.warning("worker %s: its job sees %d GPUs (CUDA_VISIBLE_DEVICES=%s), fewer than its "
                    "workers; it shares GPU %s", name, len(devices), visible,
                    devices[index % len(devices)])
    return devices[index % len(devices)]


def dask_setup(nanny) -> None:
    """Nanny preload: the worker process this nanny spawns sees only its own GPU."""
    env = getattr(nanny, "env", None)
    if env is None:      # loaded as a worker preload: too late to pin, say so
        log.warning("%s is a nanny preload (--preload-nanny); as a worker preload it does "
                    "nothing", __name__)
        return
    gpu = worker_gpu(nanny.name, os.environ.get("CUDA_VISIBLE_DEVICES"))
    env["CUDA_VISIBLE_DEVICES"] = gpu
    log.info("worker %s: CUDA_VISIBLE_DEVICES=%s", nanny.name, gpu)
