"""Run one batch of a scene, a block of (temperature x M x replica) points, into an xarray
Dataset of the output schema (`warpvdw.schema`).

Measurements beyond the standard ones are *observers*: objects with

    sample(batch, index, time) -> None       called at every time-series sample
    finish(batch) -> dict                     name -> Measurement, added to the dataset

or *field observers*, whose per-sample work is a function of each replica's density field
(`warpvdw.scenes.field_analysis`: the coexistence verdicts, the quench's domain size), run in
worker processes while a GPU steps on (``analysis_workers``).

Scenes get their own observers from `warpvdw.scenes.measurements.observers_for` (slab profile and
surface tension, droplet pressure jump, quench domain size); callers add more (e.g. the frame
recorder of `warpvdw.scenes.render`).
"""

import dataclasses
import hashlib
import json
import os
import pickle
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp
import xarray as xr

from warpvdw.engine.batch import Batch
from warpvdw.engine.checkpoint import load_checkpoint, save_checkpoint, saved_device
from warpvdw.engine.device import resolve_device
from warpvdw.engine.timestep import apply_time_step
from warpvdw.io import atomic_path
from warpvdw.progress import progress_bar
from warpvdw.scenes.coexistence import CoexistenceObserver, window_problems
from warpvdw.scenes.field_analysis import (
    FieldAnalyses,
    analysis_workers,
    is_field_observer,
)
from warpvdw.scenes.geometry import bulk_geometry_problems, resolve_geometry
from warpvdw.scenes.histograms import (
    coexistence_from_histogram,
    device_density_histogram,
    histogram_edges,
)
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.measurement import Measurement
from warpvdw.scenes.measurements import observers_for
from warpvdw.scenes.parameters import SceneParameters, needed_effects
from warpvdw.scenes.time_step import time_step_for_scene
from warpvdw.schema import ATTRS, history_line, now, provenance
from warpvdw.timeseries import averaging_window_start

__all__ = ["DamagedCheckpoint", "Measurement", "RunCheckpoint", "run_scene"]


class DamagedCheckpoint(RuntimeError):
    """A checkpoint that cannot be read back (truncated, changed, or from another version)."""


class RunCheckpoint:
    """Checkpoint of a `run_scene` in progress, at a sample boundary or a step of its
    equilibration: ``PATH.npz`` holds the batch (`warpvdw.engine.checkpoint`), ``PATH.run.pkl``
    the runner's loop state (equilibration steps left, next sample, time series, histogram
    sums, the observers), ``PATH.sha256`` the SHA-256 of both. All are
    written atomically, the checksums last, so a readable loop state always belongs to a
    complete batch file of the same sample, and a damaged file is found before it is used."""

    def __init__(self, path):
        self.path = Path(path)
        self.batch_path = self.path.with_name(self.path.name + ".npz")
        self.state_path = self.path.with_name(self.path.name + ".run.pkl")
        self.sum_path = self.path.with_name(self.path.name + ".sha256")

    def _files(self) -> tuple[Path, ...]:
        return (self.batch_path, self.state_path, self.sum_path)

    def exists(self) -> bool:
        return self.state_path.exists() and self.batch_path.exists()

    def save(self, batch, state: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)  # fails before writing
        save_checkpoint(batch, self.batch_path)
        with atomic_path(self.state_path) as tmp:
            tmp.write_bytes(payload)
        sums = {p.name: _sha256(p) for p in (self.batch_path, self.state_path)}
        with atomic_path(self.sum_path) as tmp:
            tmp.write_text(json.dumps(sums, sort_keys=True))

    def load(self, device):
        """(batch, loop state); DamagedCheckpoint when a file is missing, does not match its
        checksum or cannot be read."""
        try:
            sums = json.loads(self.sum_path.read_text())
            for p in (self.batch_path, self.state_path):
                if _sha256(p) != sums.get(p.name):
                    raise DamagedCheckpoint(f"{p}: its SHA-256 does not match {self.sum_path.name}")
            with open(self.state_path, "rb") as f:
                state = pickle.load(f)
            batch = load_checkpoint(self.batch_path, device=device)
        except DamagedCheckpoint:
            raise
        except Exception as exc:  # truncated zip or pickle, bad JSON, missing file, ...
            raise DamagedCheckpoint(f"{self.path}: {type(exc).__name__}: {exc}") from None
        if batch.step_count != state["step_count"]:
            raise DamagedCheckpoint(f"{self.path}: batch checkpoint (step {batch.step_count}) and "
                                    f"run state (step {state['step_count']}) disagree")
        return batch, state

    def set_aside(self) -> Path:
        """Move the checkpoint's files into ``PATH.damaged-<UTC time>/`` (kept for a look,
        never read again); returns that folder."""
        stamp = now().strftime("%Y%m%dT%H%M%SZ")
        folder = self.path.with_name(f"{self.path.name}.damaged-{stamp}")
        folder.mkdir(parents=True, exist_ok=True)
        for p in self._files():
            if p.exists():
                os.replace(p, folder / p.name)
        return folder

    def remove(self) -> None:
        for p in self._files():
            if p.exists():
                p.unlink()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def run_scene(scene: str, params: SceneParameters, temperatures=None, gradient_coefficients=None,
              n_replicas: int = 1, device: str | None = None, progress: bool = False,
              config: dict | None = None, on_batch=None, observers=(), checkpoint=None,
              checkpoint_every: int = 0) -> xr.Dataset:
    """Simulate every (T, M, replica) of the block in one batch and return its dataset.

    Args:
        scene: a name from `warpvdw.scenes.SCENES`.
        params: the scene's parameters; ``params.temperature`` and ``params.M`` are used when
            ``temperatures`` / ``gradient_coefficients`` are not given. ``n_particles: auto``
            is sized for this block (`warpvdw.scenes.resolve_geometry`); a box too small for
            bulk plateaus, or an averaging window too short to judge, warns.
        temperatures: (nT,) target temperatures.
        gradient_coefficients: (nM,) values of M.
        n_replicas: replicas per (T, M) point; replica k has seed ``params.seed + k``.
        device: Warp device (None: CUDA when present, else CPU).
        progress: show a step progress bar.
        config: what to record as the run's configuration (provenance); default the params.
        on_batch: optional ``callback(batch)`` once the batch is built, before equilibration
            (or once it is restored from a checkpoint).
        observers: extra observers (see the module docstring), after the scene's own.
        checkpoint: path stem of a `RunCheckpoint`. If one exists there, the run resumes from
            it (same trajectory as an uninterrupted run on the same device); it is written every
            ``checkpoint_every`` samples and removed when the run is done. Observers must be
            picklable (the frame recorder is not).
        checkpoint_every: samples between checkpoints, and checkpoint_every x sample_every
            steps between those of the equilibration (0: none written).
    Returns:
        Dataset over (temperature, M, replica[, density_bin | time]).
    """
    started = now()
    block = _Block.of(scene, params, temperatures, gradient_coefficients, n_replicas)
    params = block.params
    # the coexistence verdicts after the scene's own observers (in one process they share
    # each sample's fields: `warpvdw.scenes.field_analysis`)
    observers = [*observers_for(scene, params), CoexistenceObserver(scene, params), *observers]
    ckpt = RunCheckpoint(checkpoint) if checkpoint is not None else None
    bar = _progress(progress, params.equilibration_steps + params.steps, f"{scene} x{block.size}")
    tick = (lambda b: bar.update(1)) if bar is not None else None
    device = _run_device(ckpt, device)
    field_observers = [obs for obs in observers if is_field_observer(obs)]
    # the analyses' workers start first, so that they are ready by the first sample
    with FieldAnalyses(field_observers, analysis_workers(params.analysis_workers, device)) \
            as analyses:
        resumed = _resume(ckpt, device, observers)
        if resumed is not None:
            batch, loop = resumed
            if bar is not None:
                bar.update(batch.step_count)
            if on_batch is not None:
                on_batch(batch)
        else:
            batch, loop = _fresh_start(block, device, on_batch, started)
        _equilibrate(block, batch, loop, observers, ckpt, checkpoint_every, tick)
        _sample(block, batch, loop, observers, analyses, ckpt, checkpoint_every, tick)
    if bar is not None:
        bar.close()
    ds, unstable = _dataset(block, batch, loop, observers)
    cfg = config if config is not None else {"scene": scene, **dataclasses.asdict(params)}
    ds.attrs.update(provenance(batch.device, cfg, loop["started"]))
    ds.attrs.update(dt_rule=("auto: " if params.dt == "auto" else "fixed; recommended ")
                    + loop["time_step"].describe(), dt_limiting_effect=loop["time_step"].limiting)
    ds.attrs.update(scene=scene, effects=block.effects.label(), integrator=params.integrator,
                    precision=params.precision, n_particles=params.n_particles,
                    box=" ".join(f"{L:.6g}" for L in batch.box))
    nT, nM, nR = block.shape
    ds.attrs.update(title=f"warpvdw {scene}: {nT} temperatures x {nM} M x {nR} replicas",
                    history=history_line(f"run_scene {scene}, {block.size} replicas on "
                                         f"{batch.device}"))
    # wall seconds by phase, summed over resumed segments (start-up and writing not included)
    ds.attrs.update({f"seconds_{k}": round(v, 3) for k, v in loop["seconds"].items()})
    if ckpt is not None:
        ckpt.remove()
    if params.retry_unstable > 0 and unstable.any():
        ds = _retry_unstable(ds, scene, params, block.effects, batch.dt,
                             unstable.reshape(block.shape), device=device, config=config)
    return ds


SERIES = ("mean_temperature", "kinetic_energy", "internal_energy", "total_energy",
          "thermostat_work")
#: The `Batch.energies` key of each time series.
_ENERGY_KEY = {"mean_temperature": "mean_temperature", "kinetic_energy": "kinetic",
               "internal_energy": "internal", "total_energy": "total",
               "thermostat_work": "thermostat_work"}


@dataclass(frozen=True)
class _Block:
    """The (T x M x replica) points of one run, flattened in batch order (T slowest), and
    what every stage of the run reads: the resolved parameters, effects and histogram bins."""

    scene: str
    params: SceneParameters
    temps: np.ndarray
    Ms: np.ndarray
    n_replicas: int
    T_rep: np.ndarray
    M_rep: np.ndarray
    seeds: np.ndarray
    effects: object
    edges: np.ndarray

    @classmethod
    def of(cls, scene, params, temperatures, gradient_coefficients, n_replicas) -> "_Block":
        temps = np.atleast_1d(np.asarray(params.temperature if temperatures is None
                                         else temperatures, float))
        Ms = np.atleast_1d(np.asarray(params.M if gradient_coefficients is None
                                      else gradient_coefficients, float))
        nT, nM, nR = len(temps), len(Ms), int(n_replicas)
        params = resolve_geometry(scene, params, temps, Ms)
        for problem in bulk_geometry_problems(scene, params, temps, Ms):
            warnings.warn(f"{scene}: {problem}: its replicas will read no_plateau",
                          RuntimeWarning, stacklevel=3)
        for problem in window_problems(params):
            warnings.warn(f"{scene}: {problem}", RuntimeWarning, stacklevel=3)
        M_rep = np.tile(np.repeat(Ms, nR), nT)
        return cls(scene=scene, params=params, temps=temps, Ms=Ms, n_replicas=nR,
                   T_rep=np.repeat(temps, nM * nR), M_rep=M_rep,
                   seeds=np.tile(params.seed + np.arange(nR), nT * nM),
                   effects=needed_effects(scene, params, M_rep),
                   edges=histogram_edges(params.histogram_bins, 1.0 / params.physics().b))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.temps), len(self.Ms), self.n_replicas)

    @property
    def size(self) -> int:
        return len(self.T_rep)

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def n_samples(self) -> int:
        return self.params.steps // self.params.sample_every + 1


def _run_device(ckpt, device):
    """The device the run steps on: ``device`` resolved, or, for None with a checkpoint to
    resume, the one it was saved on when that exists here (as `load_checkpoint` chooses; an
    unreadable checkpoint leaves the default, and `_resume` sets it aside)."""
    if device is None and ckpt is not None and ckpt.exists():
        try:
            return saved_device(ckpt.batch_path)
        except Exception:  # damaged: set aside by _resume, the run starts afresh
            pass
    return resolve_device(device)


def _resume(ckpt, device, observers):
    """(batch, loop state) from the run's checkpoint, or None: none there, or one that is
    damaged (set aside with a warning; the run starts from its beginning)."""
    if ckpt is None or not ckpt.exists():
        return None
    try:
        batch, loop = ckpt.load(device)
    except DamagedCheckpoint as exc:
        folder = ckpt.set_aside()
        warnings.warn(f"{exc}; set aside in {folder}; the run starts again from its beginning",
                      RuntimeWarning, stacklevel=3)
        return None
    for obs, saved in zip(observers, loop.pop("observers")):
        obs.__dict__.update(saved.__dict__)  # keep the caller's observer objects
    return batch, loop


def _fresh_start(block: _Block, device, on_batch, started):
    """The batch built from the initial condition, and a new loop state with the whole
    equilibration still to run."""
    params = block.params
    if params.dt == "auto":
        # from this block's configuration alone (a sweep resolves it once for its whole grid)
        time_step = time_step_for_scene(block.scene, params, block.temps, block.Ms)
        dt = time_step.dt
    else:
        time_step, dt = None, params.dt
    ic = initial_condition(block.scene, params, block.T_rep, block.seeds)
    batch = Batch(ic.positions, ic.velocities, temperature=ic.start_temperature,
                  masses=ic.masses, box=ic.box, target_temperature=ic.start_temperature,
                  gradient_coefficient=block.M_rep, physics=params.physics(),
                  effects=block.effects, integrator=params.integrator, dt=dt, device=device,
                  precision=params.precision, cell_order_every=params.cell_order_every,
                  neighbour_mode=params.neighbour_mode)
    if time_step is None:  # a fixed step: warn at start-up when it exceeds a stability limit
        time_step = apply_time_step(batch, dt, targets=block.T_rep)
    if batch.split_conduction:
        # the RKL2 stage count: given, or from dt and the bound of the configuration alone (the
        # probe), as dt, so that it does not depend on what else is in the batch
        if params.conduction_stages != "auto":
            batch.conduction_stages_fixed = int(params.conduction_stages)
        else:
            probe = time_step if params.dt == "auto" else time_step_for_scene(
                block.scene, params, block.temps, block.Ms)
            batch.conduction_rate_bound = probe.state["conduction_rate"]
    if on_batch is not None:
        on_batch(batch)
    n = block.n_samples
    loop = dict(next_sample=0, equilibration_left=params.equilibration_steps, started=started,
                time_step=time_step, n_hist=0, times=np.zeros(n),
                hist_sum=np.zeros((block.size, len(block.centres))),
                series={k: np.full((block.size, n), np.nan) for k in SERIES},
                seconds=dict.fromkeys(PHASES, 0.0))
    return batch, loop


def _checkpoint_state(batch, loop: dict, observers) -> dict:
    """What a `RunCheckpoint` keeps besides the batch: the loop state, the observers (put back
    into the caller's by `_resume`) and the batch's step count (checked against the batch's)."""
    return {**loop, "observers": observers, "step_count": batch.step_count}


def _equilibrate(block: _Block, batch, loop: dict, observers, ckpt, checkpoint_every: int, tick):
    """Run the equilibration steps still left (``loop["equilibration_left"]``: None once
    equilibrated, and absent in checkpoints from before it, which were all written in
    production) at the start temperature, with a checkpoint every ``checkpoint_every`` x
    sample_every steps as in production; then set the production targets and t = 0."""
    left = loop.get("equilibration_left")
    if left is None:
        return
    every = checkpoint_every * block.params.sample_every if ckpt is not None else 0
    while left > 0:
        n = min(left, every) if every else left
        with _timed(batch, loop["seconds"], "equilibration"):
            batch.step(n, callback=tick)
        left -= n
        loop["equilibration_left"] = left
        if left > 0:
            with _timed(batch, loop["seconds"], "checkpoints"):
                ckpt.save(batch, _checkpoint_state(batch, loop, observers))
    batch.set_target_temperature(block.T_rep)
    batch.time = 0.0
    loop["equilibration_left"] = None


#: The parts of a run whose wall time is recorded (dataset attribute ``seconds_<phase>``).
PHASES = ("equilibration", "production_steps", "sampling", "checkpoints")


class _timed:
    """Adds the wall time of a block to ``seconds[phase]``, the device synchronised at both
    ends so asynchronous kernels are charged to the phase that launched them."""

    def __init__(self, batch, seconds: dict, phase: str):
        self.batch, self.seconds, self.phase = batch, seconds, phase

    def __enter__(self):
        wp.synchronize_device(self.batch.device)
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        wp.synchronize_device(self.batch.device)
        self.seconds[self.phase] += time.perf_counter() - self.t0


def _sample(block: _Block, batch, loop: dict, observers, analyses: FieldAnalyses, ckpt,
            checkpoint_every: int, tick):
    """Run the production steps sample by sample: energies, observers (the field observers'
    through ``analyses``), the histogram over the averaging window, and a checkpoint every
    ``checkpoint_every`` samples."""
    params = block.params
    n_samples = block.n_samples
    window_start = averaging_window_start(n_samples)
    series, times, hist_sum = loop["series"], loop["times"], loop["hist_sum"]
    seconds = loop.setdefault("seconds", dict.fromkeys(PHASES, 0.0))
    others = [obs for obs in observers if not is_field_observer(obs)]
    for s in range(loop["next_sample"], n_samples):
        if s > 0:
            with _timed(batch, seconds, "production_steps"):
                batch.step(params.sample_every, callback=tick)
        with _timed(batch, seconds, "sampling"):
            e = batch.energies()
            times[s] = batch.time
            for name in SERIES:
                series[name][:, s] = e[_ENERGY_KEY[name]]
            for obs in others:
                obs.sample(batch, s, batch.time)
            analyses.submit(batch, s)
            if s >= window_start:
                hist_sum += device_density_histogram(batch.rho, batch.replica,
                                                     batch.n_replicas, block.edges)
                loop["n_hist"] += 1
        if ckpt is not None and checkpoint_every and (s + 1) % checkpoint_every == 0 \
                and s + 1 < n_samples:
            loop["next_sample"] = s + 1
            with _timed(batch, seconds, "checkpoints"):
                analyses.drain()
                ckpt.save(batch, _checkpoint_state(batch, loop, observers))
    with _timed(batch, seconds, "sampling"):
        analyses.drain()


def _dataset(block: _Block, batch, loop: dict, observers):
    """The run's Dataset (the schema's variables and every observer's) and the (R,) mask of
    unstable replicas, whose numbers are NaN."""
    hist = loop["hist_sum"] / loop["n_hist"]
    # the histogram peaks stay as a diagnostic: the vapour peak cannot fall below m W(0, h)
    rho_gas_peak, rho_liquid_peak, _ = coexistence_from_histogram(hist, block.centres)
    info = batch.replica_status()
    unstable = np.array([r["code"] != 0 for r in info])
    for values in (hist, rho_gas_peak, rho_liquid_peak, *loop["series"].values()):
        values[unstable] = np.nan      # an unstable replica's numbers are not results
    shape, dims, edges = block.shape, ("temperature", "M", "replica"), block.edges
    data = {
        "density_histogram": (dims + ("density_bin",), hist.reshape(shape + (-1,))),
        "rho_liquid_peak": (dims, rho_liquid_peak.reshape(shape)),
        "rho_gas_peak": (dims, rho_gas_peak.reshape(shape)),
        "failure_step": (dims, np.array([-1 if r["step"] is None else r["step"]
                                         for r in info]).reshape(shape)),
        "failure_reason": (dims, np.array([r["reason"] if r["code"] else "" for r in info],
                                          dtype=object).reshape(shape)),
        "seed": (dims, block.seeds.reshape(shape)),
        "density_bin_bounds": (("density_bin", "nv"), np.stack([edges[:-1], edges[1:]], axis=1)),
        "density_floor": ((), block.params.physics().density_floor(block.params.mass)),
        "dt": ((), batch.dt),
        "replica_dt": (dims, np.full(shape, batch.dt)),
        "retries": (dims, np.zeros(shape, dtype=np.int32)),
    }
    for k, v in loop["series"].items():
        data[k] = (dims + ("time",), v.reshape(shape + (-1,)))
    coords = {"temperature": block.temps, "M": block.Ms, "replica": np.arange(block.n_replicas),
              "density_bin": block.centres, "time": loop["times"]}
    extra_attrs = {}
    for obs in observers:
        for name, m in obs.finish(batch).items():
            values = np.asarray(m.values)
            if values.dtype.kind == "f":
                values = values.copy()
                values[unstable] = np.nan
            data[name] = (dims + tuple(m.extra_dims), values.reshape(shape + values.shape[1:]))
            coords.update(m.coords)
            extra_attrs[name] = m.attrs
    _mark_unstable(data, unstable, shape)
    ds = xr.Dataset(data, coords=coords)
    for name, attrs in extra_attrs.items():
        ds[name].attrs.update(attrs)
    for name, attrs in ATTRS.items():
        if name in ds.variables:
            ds[name].attrs.update(attrs)
    return ds, unstable


def _retry_unstable(ds: xr.Dataset, scene: str, params: SceneParameters, effects, dt: float,
                    unstable: np.ndarray, **run) -> xr.Dataset:
    """Run every frozen replica of ``ds`` again, alone and from its start, at half the step
    (twice the steps: the same sample times), and put its results in its place: replica k of
    a block has seed params.seed + k, so alone it starts exactly as it did in the batch. Each
    retry may retry again, ``params.retry_unstable`` times in all."""
    half = params.replace(dt=0.5 * dt, steps=2 * params.steps,
                          sample_every=2 * params.sample_every,
                          equilibration_steps=2 * params.equilibration_steps,
                          retry_unstable=params.retry_unstable - 1,
                          # the same compiled terms as the batch (the thermostat is always on)
                          effects={k: v for k, v in effects.as_dict().items() if k != "thermostat"})
    ds = ds.load()
    for i, j, k in zip(*np.nonzero(unstable)):
        first = (int(ds.failure_step.values[i, j, k]), str(ds.failure_reason.values[i, j, k]))
        alone = run_scene(scene, half.replace(seed=int(ds.seed.values[i, j, k])),
                          temperatures=[float(ds.temperature[i])],
                          gradient_coefficients=[float(ds.M[j])], n_replicas=1, **run)
        for name, var in alone.data_vars.items():
            if name in ds and var.dims[:3] == ("temperature", "M", "replica"):
                ds[name].values[i, j, k] = var.values[0, 0, 0]
        ds["retries"].values[i, j, k] += 1
        ds["status_reason"].values[i, j, k] = (
            f"retried alone at dt = {0.5 * dt:.4g} after freezing at step {first[0]} "
            f"({first[1]}); " + str(ds["status_reason"].values[i, j, k])).rstrip("; ")
    return ds


def _mark_unstable(data: dict, unstable: np.ndarray, shape: tuple) -> None:
    """Replicas frozen by the health check: status and vapour_status "unstable", the reason
    from the health check, the vapour flag 0."""
    dims = data["status"][0]
    for name in ("status", "vapour_status"):
        v = data[name][1].reshape(-1).copy()
        v[unstable] = "unstable"
        data[name] = (dims, v.reshape(shape))
    reason = data["status_reason"][1].reshape(-1).copy()
    failure = data["failure_reason"][1].reshape(-1)
    reason[unstable] = failure[unstable]
    data["status_reason"] = (dims, reason.reshape(shape))
    flag = data["vapour_resolved"][1].reshape(-1).copy()
    flag[unstable] = 0
    data["vapour_resolved"] = (dims, flag.reshape(shape))


def _progress(enabled: bool, total: int, desc: str):
    return progress_bar(total, desc, "step", leave=False) if enabled else None
