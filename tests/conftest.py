"""Shared helpers for the test suite (Warp's CPU device, small systems)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import warpvdw  # sets Warp quiet; assert_index_matches uses warpvdw.open_sweep

REPO = Path(__file__).resolve().parents[1]


def load_script(relative_path: str):
    """The module of a script outside the package (benchmarks/...), loaded from its path under
    the repository root, e.g. ``load_script("benchmarks/whole_run.py")``."""
    path = REPO / relative_path
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

#: The smallest useful sweep file (2 T x 2 M x 3 replicas of 64 particles, 30 steps, 4 batches);
#: test_config and test_sweep derive their variants from it with ``str.replace``.
TINY_SWEEP = """\
# tiny sweep for the tests
scene:
  name: quench
  n_particles: 64
  mean_density: 0.6
  aspect_ratio: 1.0
temperatures: [0.7, 0.9]
M: [0.0, 1.0]
replicas: 3
equilibration_steps: 10
steps: 20
sample_every: 10
device: cpu
batch_size: 4
"""


@pytest.fixture
def dashboard_port_taken():
    """Port 8787, distributed's default dashboard port, held by another listener during the
    test, as another sweep or a notebook on the machine would hold it (left as it is when
    something holds it already)."""
    import socket

    sock = socket.socket()
    try:
        sock.bind(("", 8787))
        sock.listen(1)
    except OSError:
        pass
    yield 8787
    sock.close()


@pytest.fixture(scope="session")
def device():
    return "cpu"


def hashgrid_mode(dim: int) -> str:
    """The neighbour mode of Warp's HashGrid in ``dim`` dimensions (``"auto"`` is the cell list,
    tested on its own)."""
    return "zplanes" if dim == 2 else "groups"


def random_configuration(rng, n_replicas, n, box, speed=0.3, u_range=(0.2, 1.0)):
    """Random positions (R, N, d) uniformly in the box, Gaussian velocities and random u."""
    box = np.asarray(box, dtype=float)
    x = rng.random((n_replicas, n, box.size)) * box
    v = rng.normal(0.0, speed, (n_replicas, n, box.size))
    u = rng.uniform(*u_range, (n_replicas, n))
    return x, v, u


def lattice_configuration(rng, n_replicas, n_side, box, jitter=0.2):
    """Jittered square (or cubic) lattice of n_side^d particles per replica; (R, N, d)."""
    box = np.asarray(box, dtype=float)
    d = box.size
    axes = [(np.arange(n_side) + 0.5) / n_side * box[a] for a in range(d)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    spacing = box / n_side
    x = grid[None] + rng.uniform(-jitter, jitter, (n_replicas, grid.shape[0], d)) * spacing
    return x


def die_after_checkpoint(monkeypatch, error, at: int | None = None):
    """Make `RunCheckpoint.save` save, then raise ``error``: after its ``at``-th save, or after
    every save (None): a run killed right after a checkpoint. Returns a function that puts the
    real save back."""
    from warpvdw.scenes import runner

    real = runner.RunCheckpoint.save
    calls = [0]

    def save_then_die(self, batch, state):
        real(self, batch, state)
        calls[0] += 1
        if at is None or calls[0] == at:
            raise error

    monkeypatch.setattr(runner.RunCheckpoint, "save", save_then_die)
    return lambda: monkeypatch.setattr(runner.RunCheckpoint, "save", real)


def cf_check(path, tmp_dir):
    """The IOOS compliance-checker's CF-1.8 verdict on a netCDF file, as its command line
    ``compliance-checker --test=cf:1.8 FILE`` gives it (exit 0 when it passes, with the
    default criteria "normal": every high and medium priority check).

    Returns:
        (passed, problems): whether it passes and raised no error, and one line per failed
        high or medium priority check.
    """
    import json
    from pathlib import Path

    from compliance_checker.runner import CheckSuite, ComplianceChecker

    CheckSuite().load_all_available_checkers()
    report = Path(tmp_dir) / f"{Path(path).name}.cf.json"
    passed, errors = ComplianceChecker.run_checker(str(path), ["cf:1.8"], 0, "normal",
                                                   output_filename=str(report),
                                                   output_format="json")
    result = json.loads(report.read_text())["cf:1.8"]
    problems = [f"{item['name']}: {msg}"
                for key in ("high_priorities", "medium_priorities")
                for item in result.get(key, []) if item["value"][0] != item["value"][1]
                for msg in item["msgs"]]
    return bool(passed) and not errors, problems


def assert_index_matches(out):
    """DIR/index.csv has one row per point of the grid, and its batch, status and reason are
    those `warpvdw.open_sweep` gives for that point (pending points: status "pending")."""
    import pandas as pd

    df = pd.read_csv(out / "index.csv", dtype={"batch_id": str}, keep_default_na=False)
    ds = warpvdw.open_sweep(out).load()
    assert len(df) == ds.sizes["temperature"] * ds.sizes["M"] * ds.sizes["replica"]
    assert not df.duplicated(["temperature", "M", "replica"]).any()
    for row in df.itertuples():
        point = ds.sel(temperature=row.temperature, M=row.M, replica=row.replica)
        assert row.batch_id == str(point.batch_id.values)
        assert row.batch_file == f"batches/{row.batch_id}.nc"
        assert row.status == str(point.status.values)
        if row.batch_state == "finished":
            assert (out / row.batch_file).is_file()
            assert row.reason == str(point.status_reason.values)
            assert row.vapour_status == str(point.vapour_status.values)
        else:
            assert row.status == "pending"
        if row.batch_state == "failed":
            assert row.reason == str(point.failure_reason.values)
            assert row.reason.startswith("batch failed: ")
    return df


def fail_batch_at(monkeypatch, temperature: float, M: float):
    """Make the batch holding (temperature, M) raise RuntimeError("simulated device failure")
    in `run_scene` (in this process: run with --workers 1); the other batches run. Returns a
    function that puts the real run_scene back."""
    from warpvdw.scenes import runner

    real = runner.run_scene

    def broken(scene, params, temperatures=None, gradient_coefficients=None, **kw):
        if temperature in temperatures and M in gradient_coefficients:
            raise RuntimeError("simulated device failure")
        return real(scene, params, temperatures=temperatures,
                    gradient_coefficients=gradient_coefficients, **kw)

    monkeypatch.setattr(runner, "run_scene", broken)
    return lambda: monkeypatch.setattr(runner, "run_scene", real)


#: The smallest text a figure may hold (points): 8 pt is 17 pixels at 150 dpi.
READABLE_POINTS = 8
#: Symbols the package's unit system does not define (the reduced units are a, b, k_B, m).
UNDEFINED_UNITS = ("epsilon", "ε", "sigma", "σ")


def assert_readable_figure(fig):
    """Every visible axes of ``fig`` has an x and a y label that names a quantity, and none
    uses an undefined unit symbol; every visible text (labels, ticks, legends, notes) is at
    least READABLE_POINTS. Returns the visible axes (colour bars included)."""
    from matplotlib.text import Text

    fig.canvas.draw()       # tick labels exist once drawn
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert axes
    for ax in axes:
        if ax.get_label() == "<colorbar>":
            labels = [ax.get_ylabel() or ax.get_xlabel()]
        else:
            labels = [ax.get_xlabel(), ax.get_ylabel()]
        for label in labels:
            assert label.strip(), (ax.get_title(), labels)
            assert not any(u in label.lower() for u in UNDEFINED_UNITS), label
    for t in fig.findobj(Text):
        if t.get_visible() and t.get_text().strip() and t.get_figure() is not None:
            assert t.get_fontsize() >= READABLE_POINTS, (t.get_text(), t.get_fontsize())
    return axes


def legend_texts(legend) -> list[str]:
    """The entries of a matplotlib legend, in its order."""
    return [t.get_text() for t in legend.get_texts()]


def faulty_workers(folder, raise_at=None, die_at=None) -> str:
    """A Dask worker preload (a file, for ``distributed.worker.preload``) that breaks batches
    in the worker processes, once each: the batch holding (temperature, M) ``raise_at`` raises
    RuntimeError("simulated device failure") on its first try, the one holding ``die_at``
    kills its worker process (``os._exit``: a lost worker). ``folder/<what>`` marks each fault
    as it happens (workers are processes: the marks are files). Returns the preload's path."""
    from pathlib import Path

    path = Path(folder) / "faulty_workers.py"
    path.write_text(f'''
import os
from pathlib import Path

FAULTS = {{"raise": {raise_at!r}, "die": {die_at!r}}}
MARKS = Path({str(folder)!r})


def dask_setup(worker):
    from warpvdw.scenes import runner

    real = runner.run_scene

    def faulty(scene, params, temperatures=None, gradient_coefficients=None, **kw):
        for what, at in FAULTS.items():
            if at and at[0] in temperatures and at[1] in gradient_coefficients \\
                    and not (MARKS / what).exists():
                (MARKS / what).touch()
                if what == "raise":
                    raise RuntimeError("simulated device failure")
                os._exit(1)
        return real(scene, params, temperatures=temperatures,
                    gradient_coefficients=gradient_coefficients, **kw)

    runner.run_scene = faulty
''')
    return str(path)
