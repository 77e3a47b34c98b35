"""``cluster: {kind: slurm}`` (warpvdw.sweep.slurm): the generated job script, the section's
checks, one GPU per worker, retries of a cluster the run starts, and a SLURMCluster driven
end to end by a stand-in ``sbatch`` that runs the job script here.

No SLURM and no GPU needed: the stand-in ``sbatch`` runs each job as a local process group,
and the GPU pinning is checked on ``CUDA_VISIBLE_DEVICES``, which is all a worker's Warp sees.
"""

import json
import logging
import os
import signal
import sys
import time
import types
from pathlib import Path

import pytest
from conftest import TINY_SWEEP, faulty_workers

from warpvdw import sweep as sw
from warpvdw.cli import main
from warpvdw.problems import ConfigError
from warpvdw.sweep.config import load_sweep, parse_sweep

pytest.importorskip("dask_jobqueue")
from warpvdw.sweep import slurm  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

# not run: a window of enough samples (no warning), checkpoints (no warning for slurm)
BASE = TINY_SWEEP.replace("device: cpu\n", "checkpoint_every: 1\n").replace(
    "sample_every: 10", "sample_every: 1")
SLURM = BASE + """cluster:
  kind: slurm
  queue: gpu
  account: proj42
  walltime: 12:00:00
  jobs: 2
  gpus_per_job: 4
  memory: 64GiB
  job_extra_directives: [--constraint=a100]
"""


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def directives(script: str) -> set[str]:
    return {line[len("#SBATCH "):] for line in script.splitlines() if line.startswith("#SBATCH ")}


def worker_command(script: str) -> list[str]:
    (line,) = [x for x in script.splitlines() if "distributed.cli.dask_worker" in x]
    return line.split()


def option(words: list[str], name: str) -> str:
    return words[words.index(name) + 1]


# --------------------------------------------------------------------------- the job script

def test_job_script_books_the_gpus_with_one_worker_each():
    cfg = parse_sweep(SLURM)
    script = slurm.job_script(cfg.cluster)
    assert directives(script) >= {"-J warpvdw", "-p gpu", "-A proj42", "-t 12:00:00",
                                  "--mem=64G", "--gres=gpu:4", "--constraint=a100", "-n 1",
                                  "--cpus-per-task=4"}
    words = worker_command(script)
    assert option(words, "--nworkers") == "4"             # one worker process per GPU ...
    assert option(words, "--nthreads") == "1"             # ... with one thread
    assert option(words, "--resources") == "GPU=1"        # one batch per GPU at a time
    assert option(words, "--memory-limit") == "16.00GiB"  # 64 GiB shared by 4 workers
    assert option(words, "--preload-nanny") == "warpvdw.sweep.slurm"   # the GPU pinning
    assert "--nanny" in words
    # workers retire before the walltime, so their batches move before SLURM kills them
    lifetime = int(option(words, "--lifetime").rstrip("s"))
    stagger = int(option(words, "--lifetime-stagger").rstrip("s"))
    assert 0 < lifetime + stagger < 12 * 3600


def test_job_script_options_of_the_section():
    cfg = parse_sweep(SLURM.replace("  job_extra_directives: [--constraint=a100]\n",
                                    "  job_extra_directives: ['--gpus-per-node=2']\n"
                                    "  cores_per_job: 16\n  gpu_resource: A100\n"
                                    "  local_directory: $TMPDIR\n  python: /opt/venv/bin/python\n")
                      .replace("gpus_per_job: 4", "gpus_per_job: 2"))
    script = slurm.job_script(cfg.cluster)
    d = directives(script)
    assert "--gpus-per-node=2" in d and not any(x.startswith("--gres") for x in d)
    assert "--cpus-per-task=16" in d
    words = worker_command(script)
    assert words[0] == "/opt/venv/bin/python"
    assert option(words, "--nthreads") == "1"              # 16 cores booked, one thread a worker
    assert option(words, "--nworkers") == "2" and option(words, "--resources") == "A100=1"
    assert option(words, "--local-directory") == "$TMPDIR"


def test_dry_run_prints_the_plan_and_the_job_script(tmp_path, capsys):
    """No SLURM here (no sbatch): --dry-run still shows the script; a run says what is missing."""
    path = write(tmp_path / "s.yaml", SLURM)
    assert main(["run", str(path), "--dry-run", "--set", "cluster.jobs=3",
                 "--set", "cluster.walltime=1-00:00:00"]) == 0
    out = capsys.readouterr().out
    assert "device: cuda" in out and "4 batches" in out
    assert "cluster: slurm, 3 jobs x 4 GPUs = 12 workers" in out
    assert "#SBATCH -t 1-00:00:00" in out and "#SBATCH --gres=gpu:4" in out
    assert "--nworkers 4" in out and "--resources GPU=1" in out
    if not any(Path(p, "sbatch").exists() for p in os.environ.get("PATH", "").split(os.pathsep)):
        assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "sbatch is not on PATH" in err and "Traceback" not in err
        assert not (tmp_path / "o").exists()


def test_missing_dask_jobqueue_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)    # import fails
    path = write(tmp_path / "s.yaml", SLURM)
    assert main(["run", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert 'pip install "warpvdw[slurm]"' in err
    assert main(["validate", str(path)]) == 0      # checking the file needs no dask-jobqueue


def test_warpvdw_import_does_not_import_dask_jobqueue():
    import subprocess

    code = ("import sys, warpvdw, warpvdw.sweep, warpvdw.cli, warpvdw.sweep.run; "
            "assert 'dask_jobqueue' not in sys.modules, 'imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


# --------------------------------------------------------------------------- the section's checks

@pytest.mark.parametrize("edit,line", [
    (("walltime: 12:00:00", "walltime: 90 minutes"),
     "cluster.walltime: got '90 minutes'; allowed: a SLURM time limit: 'HH:MM:SS'"),
    (("walltime: 12:00:00", "walltime: 12:61:00"), "cluster.walltime: got '12:61:00'"),
    (("jobs: 2", "jobs: 0"), "cluster.jobs: got 0; allowed: an integer >= 1"),
    (("gpus_per_job: 4", "gpus_per_job: 0"), "cluster.gpus_per_job: got 0; allowed: an integer >= 1"),
    (("kind: slurm", "kind: pbs"), "cluster.kind: got 'pbs'; allowed: 'dask' or 'slurm'"),
    (("memory: 64GiB", "memory: lots"), "cluster.memory: got 'lots'; allowed: a size such as"),
    (("  memory: 64GiB\n", ""), "cluster.memory: missing; allowed: the host memory of one job"),
    (("jobs: 2", "jobs: 2\n  cores_per_job: 2"),
     "cluster.cores_per_job: got 2; allowed: an integer >= gpus_per_job = 4"),
    (("jobs: 2", "jobs: 2\n  retries: -1"), "cluster.retries: got -1; allowed: an integer >= 0"),
    (("jobs: 2", "jobs: 2\n  n_workers: 4"),
     "cluster.n_workers: got 4; allowed: only with cluster.kind: dask"),
    (("kind: slurm", "kind: dask"), "cluster.queue: got 'gpu'; allowed: only with cluster.kind: slurm"),
    (("[--constraint=a100]", "['#SBATCH -C a100']"),
     "cluster.job_extra_directives[0]: got '#SBATCH -C a100'; allowed: a SLURM option"),
    (("checkpoint_every: 1", "checkpoint_every: 1\ndevice: cpu"),
     "device: got 'cpu'; allowed: auto or cuda with cluster.kind: slurm"),
])
def test_bad_cluster_values_are_one_line_naming_the_field(edit, line, tmp_path, capsys):
    path = write(tmp_path / "s.yaml", SLURM.replace(*edit))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert line in err, err
    assert "Traceback" not in err
    if edit[0] != "kind: slurm" or edit[1] == "kind: pbs":   # kind: dask also flags the other keys
        assert "invalid: " in err and len(err.strip().splitlines()) == 1, err


def test_set_overrides_the_cluster_keys(tmp_path, capsys):
    path = write(tmp_path / "s.yaml", SLURM)
    cfg = load_sweep(path, {"cluster.jobs": 5, "cluster.walltime": "2-00:00:00"})
    assert cfg.cluster.jobs == 5 and cfg.cluster.walltime == "2-00:00:00"
    # on the command line 12:00:00 is a time (YAML 1.1 would read 43200), as in the file
    assert main(["validate", str(path), "--set", "cluster.walltime=16:00:00",
                 "--set", "cluster.gpus_per_job=8"]) == 0
    assert parse_sweep(SLURM).cluster.walltime == "12:00:00"
    assert main(["validate", str(path), "--set", "cluster.jobs=0"]) == 2
    assert "cluster.jobs: got 0; allowed: an integer >= 1" in capsys.readouterr().err
    assert main(["validate", str(path), "--set", "cluster.colour=red"]) == 2
    assert "cluster.colour: unknown key" in capsys.readouterr().err
    # a file without a cluster section gets one
    plain = write(tmp_path / "p.yaml", BASE)
    cfg = load_sweep(plain, {"cluster.kind": "slurm", "cluster.memory": "8GiB"})
    assert cfg.cluster.kind == "slurm" and cfg.cluster.jobs == 1
    with pytest.raises(ConfigError, match=r"cluster.memory: missing"):
        load_sweep(plain, {"cluster.kind": "slurm"})


# --------------------------------------------------------------------------- one GPU per worker

def test_each_worker_of_a_job_gets_its_own_gpu():
    """The workers of a 4-GPU job (warpvdw-<job>-<i>) take four different GPUs: the ones
    SLURM gave the job, in order (not the first, and not 0..3 of the node)."""
    names = [f"warpvdw-7-{i}" for i in range(4)]
    assert [slurm.worker_gpu(n, "0,1,2,3") for n in names] == ["0", "1", "2", "3"]
    assert [slurm.worker_gpu(n, "4,5,6,7") for n in names] == ["4", "5", "6", "7"]
    uuids = "GPU-a1,GPU-b2,GPU-c3,GPU-d4"
    assert [slurm.worker_gpu(n, uuids) for n in names] == uuids.split(",")
    assert [slurm.worker_gpu(n, None) for n in names] == ["0", "1", "2", "3"]
    # a job's only worker (warpvdw-<job>): the job's GPU, whatever the job's number
    assert slurm.worker_gpu("warpvdw-12", "3") == "3"
    assert slurm.worker_gpu("warpvdw-12", None) == "0"


def test_the_nanny_preload_pins_the_worker_it_spawns(monkeypatch):
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "2,3,6,7")
    nannies = [types.SimpleNamespace(name=f"warpvdw-0-{i}", env={}) for i in range(4)]
    for nanny in nannies:
        slurm.dask_setup(nanny)
    assert [n.env["CUDA_VISIBLE_DEVICES"] for n in nannies] == ["2", "3", "6", "7"]


# --------------------------------------------------------------------------- retries

def test_retries_of_a_local_cluster_the_run_starts(tmp_path, monkeypatch):
    """cluster.retries: 0 on a LocalCluster the run starts: the batch that raises once fails,
    and so does the one whose worker dies once, with every other batch waiting on that
    worker (KilledWorker; the defaults would have retried them all); a rerun finishes."""
    import dask

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    text = TINY_SWEEP + "cluster: {n_workers: 2, retries: 0}\n"
    path = write(tmp_path / "s.yaml", text)
    preload = faulty_workers(tmp_path, raise_at=(0.9, 1.0), die_at=(0.7, 0.0))
    with dask.config.set({"distributed.worker.preload": [preload]}):
        summary = sw.run_sweep(path, tmp_path / "out", progress=False)
    assert (tmp_path / "raise").exists() and (tmp_path / "die").exists()
    reasons = sorted(r.split(":")[0] for r in summary.failed.values())
    assert reasons.count("RuntimeError") == 1 and "KilledWorker" in reasons, summary.failed
    assert set(reasons) == {"KilledWorker", "RuntimeError"}
    assert len(summary.ran) + len(summary.failed) == 4
    failures = list((tmp_path / "out" / "failures").glob("*.json"))
    assert len(failures) == len(summary.failed)
    assert any("simulated device failure" in json.loads(f.read_text())["traceback"]
               for f in failures)
    # the faults struck once each: the rerun (in turn, here) finishes the failed batches
    n_failed = len(summary.failed)
    summary = sw.run_sweep(path, tmp_path / "out", progress=False, workers=1)
    assert summary.ok and len(summary.ran) == n_failed and len(summary.skipped) == 4 - n_failed


# --------------------------------------------------------------------------- end to end

FAKE_SBATCH = """#!/bin/bash
# stand-in sbatch: run the job script here, in its own process group (its id is the job id)
n=$(ls "{dir}" | grep -c '^job-.*\\.sh$')
cp "$1" "{dir}/job-$n.sh"
setsid bash "{dir}/job-$n.sh" > "{dir}/job-$n.log" 2>&1 < /dev/null &
echo "Submitted batch job $!"
"""
FAKE_SCANCEL = """#!/bin/bash
kill -TERM -- -"$1" 2>/dev/null
exit 0
"""


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """sbatch / scancel on PATH that run each job as a local process group; yields the folder
    of the jobs' scripts and logs. Every job left is killed at the end."""
    bin_dir, jobs = tmp_path / "bin", tmp_path / "jobs"
    bin_dir.mkdir()
    jobs.mkdir()
    for name, text in (("sbatch", FAKE_SBATCH.format(dir=jobs)), ("scancel", FAKE_SCANCEL)):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    started = []
    yield jobs, started
    for pgid in started:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def _wait(what, timeout=90.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        got = what()
        if got:
            return got
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout:g} s")


def test_slurm_cluster_end_to_end(tmp_path, fake_slurm, monkeypatch):
    """The run's SLURMCluster submits the job script (here run by a stand-in sbatch): its two
    workers each see their own one of the job's GPUs and offer GPU=1; the dashboard link is
    printed; a job killed under its workers (a lost node, the walltime) is replaced."""
    from distributed import Client

    jobs, started = fake_slurm
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,5")     # what SLURM sets for the job's GPUs
    monkeypatch.setattr(slurm, "JOB_LOST_AFTER_S", 1.0)
    cfg = parse_sweep(SLURM.replace("jobs: 2", "jobs: 1").replace("gpus_per_job: 4", "gpus_per_job: 2")
                      .replace("memory: 64GiB", "memory: 4GiB"))
    records = _Records()
    # only ours: an earlier CLI call in this process left a handler on a closed stream
    monkeypatch.setattr(logging.getLogger("warpvdw"), "handlers", [records])
    try:
        from warpvdw.sweep.run import _dask_client, _Where

        where = _Where.of(cfg, None, None, None)
        assert where.slurm and where.remote
        with _dask_client(where, None) as client:
            assert isinstance(client, Client)
            client.wait_for_workers(2, timeout=90)
            info = client.scheduler_info(n_workers=-1)["workers"]
            assert sorted(w["name"] for w in info.values()) == ["warpvdw-0-0", "warpvdw-0-1"]
            assert all(w["resources"] == {"GPU": 1} for w in info.values())
            visible = client.run(lambda: os.environ.get("CUDA_VISIBLE_DEVICES"))
            by_name = {info[a]["name"]: v for a, v in visible.items()}
            assert by_name == {"warpvdw-0-0": "3", "warpvdw-0-1": "5"}
            # the job ends under its workers (once the keeper saw them): a new one is
            # submitted and its workers come
            _wait(lambda: "warpvdw-0" in client.cluster._adaptive._seen)
            (old_id,) = [int(j.job_id) for j in client.cluster.workers.values()]
            started.append(old_id)
            os.killpg(old_id, signal.SIGKILL)
            _wait(lambda: (jobs / "job-1.sh").exists())
            client.wait_for_workers(2, timeout=90)
            (new_id,) = [int(j.job_id) for j in client.cluster.workers.values()]
            assert new_id != old_id
            started.append(new_id)
            info = client.scheduler_info(n_workers=-1)["workers"]
            assert sorted(w["name"] for w in info.values()) == ["warpvdw-0-0", "warpvdw-0-1"]
            assert all(w["resources"] == {"GPU": 1} for w in info.values())
    finally:
        for log in sorted(jobs.glob("job-*.log")):
            print(log, log.read_text()[-3000:], sep="\n")
    assert any(line.startswith("dask dashboard: ") for line in records.lines)
    assert any("1 SLURM job submitted" in line for line in records.lines)
    assert any(line.startswith("SLURM job ") and "ended" in line for line in records.lines)
    assert len(list(jobs.glob("job-*.sh"))) == 2
    # closing the cluster cancelled the jobs
    for pgid in started:
        _wait(lambda: not _alive(pgid), timeout=30)


def _alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies do not count)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


def test_a_job_sbatch_refuses_is_one_line(tmp_path, fake_slurm, capsys, dashboard_port_taken):
    """sbatch refusing the job (a wrong account, say) ends the run at once, in one line with
    sbatch's own words, instead of a run that waits for workers that never come; also when
    the default dashboard port is taken (the scheduler then takes another, without a warning)."""
    (tmp_path / "bin" / "sbatch").write_text(
        '#!/bin/bash\necho "sbatch: error: Batch job submission failed: Invalid account or '
        'account/partition combination specified" >&2\nexit 1\n')
    path = write(tmp_path / "s.yaml", SLURM)
    t0 = time.monotonic()
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert time.monotonic() - t0 < 60
    err = capsys.readouterr().err
    assert ("cluster: sbatch refused the job: sbatch: error: Batch job submission failed: "
            "Invalid account") in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
