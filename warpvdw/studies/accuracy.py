"""Accuracy against cost: what each choice of resolution, integrator, time step and precision
buys, on reference problems with known answers.

    warpvdw accuracy --out out/accuracy [--device cpu|cuda|cuda:N] [--quick]

Problems (2D van der Waals fluid, a = 2, b = 0.5, k_b = 1; h = 2.5 unless a setting says so):

1. ``energy``: total-energy conservation with the thermostat off and no dissipation (cohesion
   and the capillary tensor, M = 1). A homogeneous fluid at T = 1.5 > T_c and mean density 0.6
   (jittered lattice at rest, stable) runs for a fixed simulated time; the error of a replica
   is max_t |E(t) - E(0)| / (k_b T_0 sum m) over equally spaced samples (the energy error per
   unit mass in units of the initial k_b T). The exact answer is 0; a time-step error shows
   as the integrator's order (2 for Verlet, 4 for RK4) until precision takes over.
2. ``slab``: the bulk densities of a planar liquid slab at T = 0.8 (the full scene physics of
   `warpvdw.scenes`: cohesion, capillary M = 1, viscosity 0.1, conduction 2, thermostat),
   against the exact binodal `warpvdw.eos.coexistence(0.8)` (rho_l = 1.4573, rho_g = 0.0717).
   The liquid comes from the eq. (4) tanh fit of the slab's density profile
   (``rho_liquid_profile``) when the dataset has it, else from the liquid peak of the particle
   density histogram (``rho_liquid``). The vapour is reported against the density floor
   m W(0, h) = 5 m / (pi h^2) below which no particle's summation density can go: where the
   floor is above the exact vapour density the vapour is *not resolved* and its numbers are
   shown but never ranked.
3. ``width``: the convergence of the slab's interface width with particle resolution: the mass
   m is lowered at fixed box (proportionally more particles) at fixed h and H; the error of a
   run is its width relative to the finest-resolution run of the grid with the same h and H
   (which is the reference and has no error of its own). Changing H changes the width
   physically (longer cohesion), so runs with another H/h are not compared.

Each setting (integrator, dt, precision, mass, h, H/h) is one batch of several replicas with
seeds 0, 1, ... (the same seeds, hence the same initial conditions, for every setting of the
same resolution), so every number has an error bar: the standard error over replicas. Wall
time is the time of the batch's steps only, with the device synchronised around them
(`warpvdw.studies.bench.time_batch`), after one untimed warm-up step (kernel compilation) whose
state change is undone. The steps run in chunks (between samples); ``wall_seconds`` is the
number of steps times the median seconds per step of the chunks, which a burst of other work
on a shared machine does not move (``wall_seconds_measured`` is the plain sum; on a dedicated
GPU they agree). It is reported in total and per replica per simulated time unit (the cost
axis of the Pareto plot). Setting up, sampling and measuring are not counted.

Output in ``out_dir``: ``accuracy.csv`` (one row per setting and metric), ``accuracy.md``
(the same as Markdown tables, plus the slab details and the observed orders), ``pareto.png``
(error against wall seconds, log-log, Pareto front highlighted) and ``accuracy.json``
(everything, per-replica values included).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from warpvdw import __version__
from warpvdw.analysis import figures as F
from warpvdw.analysis.report import format_estimate
from warpvdw.engine.batch import Batch
from warpvdw.engine.device import device_description, resolve_device
from warpvdw.engine.physics import Effects, Physics
from warpvdw.eos import coexistence
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.runner import run_scene
from warpvdw.studies.bench import time_batch

SLAB_TEMPERATURE = 0.8
ENERGY_TEMPERATURE = 1.5
ENERGY_DENSITY = 0.6
BASE_H = 2.5

METRICS = {
    # name: (problem, short title, what the error is)
    "energy_error": ("energy", "total-energy error",
                     "max_t |E(t) - E(0)| / (k_b T_0 sum m), thermostat off, no dissipation"),
    "rho_liquid_error": ("slab", "liquid density error",
                         "|<rho_l> - rho_l(binodal)| / rho_l(binodal), T = 0.8"),
    "rho_gas_error": ("slab", "vapour density error",
                      "|<rho_g> - rho_g(binodal)| / rho_g(binodal), T = 0.8, resolved vapour only"),
    "interface_width_error": ("slab", "interface-width error",
                              "|<w> - w(finest m)| / w(finest m), same h and H"),
}


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Setting:
    """One point of the grid: the choices a user makes."""

    integrator: str = "verlet"
    dt: float = 0.05
    precision: str = "float32"
    mass: float = 1.0
    h: float = BASE_H
    H_over_h: float = 2.0

    @property
    def H(self) -> float:
        return self.H_over_h * self.h

    @property
    def label(self) -> str:
        return (f"{self.integrator} dt={self.dt:g} {self.precision.replace('float', 'f')} "
                f"m={self.mass:g} h={self.h:g} H/h={self.H_over_h:g}")

    def as_dict(self) -> dict:
        return dict(dataclasses.asdict(self), H=self.H)


def _grid(integrator_dts: dict, precisions, masses=(), ratios=(), resolution_at=(),
          scale_dt_with_mass: bool = False, base: Setting = Setting()) -> tuple[Setting, ...]:
    """Full factorial of (integrator, dt) x precision at the base resolution, then each extra
    mass and each extra H/h at every (integrator, dt, precision) of ``resolution_at``; with
    ``scale_dt_with_mass`` a mass m runs at dt x m / base mass (the slab, where conduction in
    the thin vapour limits dt about in proportion to m: docs/accuracy.md)."""
    out = []
    for integ, dts in integrator_dts.items():
        for dt in dts:
            for prec in precisions:
                out.append(dataclasses.replace(base, integrator=integ, dt=dt, precision=prec))
    for integ, dt, prec in resolution_at:
        at = dataclasses.replace(base, integrator=integ, dt=dt, precision=prec)
        out += [dataclasses.replace(at, mass=m, dt=dt * m / base.mass if scale_dt_with_mass else dt)
                for m in masses]
        out += [dataclasses.replace(at, H_over_h=r) for r in ratios]
    seen, unique = set(), []
    for s in out:
        if s not in seen:
            seen.add(s)
            unique.append(s)
    return tuple(unique)


@dataclass(frozen=True)
class StudyConfig:
    """Sizes and grids of a study.

    Attributes:
        name: "quick" or "full" (or anything, for tests).
        energy_replicas, energy_particles: replicas per batch, particles per replica at m = 1
            (a mass m uses round(energy_particles / m) in the same box).
        energy_time, energy_samples: simulated time and number of equally spaced energy
            samples of the energy problem.
        energy_grid: settings of the energy problem.
        slab_replicas, slab_box: replicas per batch and the (L_x, L_y) box of the slab (both
            lengths >= 2 H).
        slab_equilibration_time, slab_production_time, slab_samples: simulated times before
            and during sampling, and the number of samples in production (the profile and
            surface tension are averaged over the second half of them, the histogram over the
            last quarter; see `warpvdw.scenes.runner`).
        slab_grid: settings of the slab problem (the width problem uses the same runs).
    """

    name: str
    energy_replicas: int
    energy_particles: int
    energy_time: float
    energy_samples: int
    energy_grid: tuple
    slab_replicas: int
    slab_box: tuple
    slab_equilibration_time: float
    slab_production_time: float
    slab_samples: int
    slab_grid: tuple

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["energy_grid"] = [s.as_dict() for s in self.energy_grid]
        d["slab_grid"] = [s.as_dict() for s in self.slab_grid]
        return d


def quick_config() -> StudyConfig:
    """The CPU-sized study (about 1-2 minutes on one core of Warp's CPU device)."""
    return StudyConfig(
        name="quick",
        energy_replicas=3, energy_particles=100, energy_time=5.0, energy_samples=10,
        energy_grid=_grid({"verlet": (0.1, 0.05, 0.025, 0.0125), "rk4": (0.2, 0.1, 0.05)},
                          ("float32", "float64"), masses=(0.5,), ratios=(1.5,),
                          resolution_at=(("verlet", 0.05, "float32"), ("rk4", 0.1, "float32"))),
        slab_replicas=3, slab_box=(40.0, 10.0), slab_equilibration_time=4.0,
        slab_production_time=12.0, slab_samples=6,
        slab_grid=_grid({"verlet": (0.1, 0.05), "rk4": (0.1,)}, ("float32",), masses=(0.5,),
                        ratios=(1.5,), resolution_at=(("verlet", 0.05, "float32"),),
                        scale_dt_with_mass=True)
        + (Setting("verlet", 0.05, "float64"),),
    )


def full_config() -> StudyConfig:
    """The GPU-sized study (a few minutes on one H100: 8 replicas of up to ~4000 particles,
    5000 steps of the slab at dt = 0.05)."""
    return StudyConfig(
        name="full",
        energy_replicas=8, energy_particles=1024, energy_time=20.0, energy_samples=20,
        energy_grid=_grid({"verlet": (0.1, 0.05, 0.025, 0.0125, 0.00625),
                           "rk4": (0.2, 0.1, 0.05, 0.025)},
                          ("float32", "float64"), masses=(0.5, 0.25), ratios=(1.5, 2.5),
                          resolution_at=(("verlet", 0.05, "float32"), ("rk4", 0.1, "float32"))),
        slab_replicas=8, slab_box=(80.0, 20.0), slab_equilibration_time=50.0,
        slab_production_time=150.0, slab_samples=10,
        slab_grid=_grid({"verlet": (0.1, 0.05, 0.025), "rk4": (0.1, 0.05)}, ("float32",),
                        masses=(0.5, 0.25), ratios=(1.5, 2.5),
                        resolution_at=(("verlet", 0.05, "float32"),), scale_dt_with_mass=True)
        + (Setting("verlet", 0.05, "float64"), Setting("rk4", 0.1, "float64"),
           # RK4 stays stable at twice Verlet's conduction-limited dt (m = 0.5, CPU check)
           Setting("rk4", 0.05, "float32", mass=0.5)),
    )


# ----------------------------------------------------------------------------- timing
def _warm_up(batch) -> None:
    """One untimed step (compiles the step's kernels), then the state is put back, so the
    timed trajectory is the one a fresh batch would take."""
    import warp as wp

    st = batch.state()
    batch.step(1)
    wp.synchronize_device(batch.device)
    batch.set_state(st["positions"], st["velocities"], st["internal_energy"])
    batch.step_count = 0
    batch.time = 0.0
    batch.thermostat_work.zero_()


class _StepTimer:
    """Replaces ``batch.step`` so that every call of it (from `warpvdw.scenes.runner.run_scene`) is
    timed with `warpvdw.studies.bench.time_batch` (device synchronised before and after)."""

    def __init__(self, batch):
        self.batch = batch
        self._step = batch.step
        self.chunks = []  # (steps, seconds per step) of each call
        batch.step = self

    def __call__(self, n_steps: int = 1, callback=None) -> None:
        n = int(n_steps)
        if n <= 0:
            return
        proxy = SimpleNamespace(device=self.batch.device,
                                step=lambda k: self._step(k, callback=callback))
        self.chunks.append((n, time_batch(proxy, n, 0)))


def step_seconds(chunks) -> tuple[int, float, float]:
    """(steps, seconds, measured seconds) of timed chunks [(steps, seconds per step), ...]:
    ``measured`` is their sum; ``seconds`` = steps x the median seconds per step of the
    chunks, which a burst of other work on a shared machine does not move (on a dedicated
    GPU the two agree)."""
    if not chunks:
        return 0, 0.0, 0.0
    steps = sum(n for n, _ in chunks)
    measured = sum(n * sec for n, sec in chunks)
    return steps, steps * float(np.median([sec for _, sec in chunks])), measured


def _steps(t: float, dt: float) -> int:
    return max(1, int(round(t / dt)))


# ----------------------------------------------------------------------------- problem 1
def energy_box(config: StudyConfig) -> np.ndarray:
    return SceneParameters(n_particles=config.energy_particles, mean_density=ENERGY_DENSITY,
                           aspect_ratio=1.0).box_lengths()


def run_energy_setting(setting: Setting, config: StudyConfig, device: str) -> dict:
    """Problem 1 for one setting: per-replica energy errors and the timed cost."""
    R = config.energy_replicas
    box = energy_box(config)
    n = int(round(config.energy_particles / setting.mass))
    params = SceneParameters(n_particles=n, box=tuple(box), mass=setting.mass, h=setting.h,
                             H=setting.H, initial_temperature=ENERGY_TEMPERATURE)
    ic = initial_condition("quench", params, np.full(R, ENERGY_TEMPERATURE), np.arange(R))
    physics = Physics(h=setting.h, H=setting.H)
    effects = Effects(cohesion=True, capillary=True, thermostat=False)
    batch = Batch(ic.positions, None, temperature=ENERGY_TEMPERATURE, masses=ic.masses, box=ic.box,
                  target_temperature=ENERGY_TEMPERATURE, gradient_coefficient=1.0, physics=physics,
                  effects=effects, integrator=setting.integrator, dt=setting.dt, device=device,
                  precision=setting.precision)
    _warm_up(batch)
    scale = physics.kb * ENERGY_TEMPERATURE * ic.masses.sum(axis=1)
    e0 = batch.energies()["total"]
    n_steps = _steps(config.energy_time, setting.dt)
    bounds = np.round(np.linspace(0, n_steps, config.energy_samples + 1)).astype(int)
    chunks = []
    worst = np.zeros(R)
    with np.errstate(invalid="ignore"):
        for chunk in np.diff(bounds):
            if chunk == 0:
                continue
            chunks.append((int(chunk), time_batch(batch, int(chunk), 0)))
            err = np.abs(batch.energies()["total"] - e0) / scale
            worst = np.where(np.isfinite(err), np.maximum(worst, err), np.nan)
    final = (batch.energies()["total"] - e0) / scale
    ok = np.asarray(batch.running, bool) & np.isfinite(worst)
    worst[~ok] = np.nan
    final[~ok] = np.nan
    steps, seconds, measured = step_seconds(chunks)
    return dict(problem="energy", setting=setting, n_particles=n, replicas=R, n_ok=int(ok.sum()),
                steps=steps, simulated_time=steps * setting.dt, wall_seconds=seconds,
                wall_seconds_measured=measured, energy_error=worst, energy_drift=final,
                box=box.tolist())


# ----------------------------------------------------------------------------- problem 2, 3
def slab_particles(config: StudyConfig, setting: Setting, vapour_floor_factor: float = 1.1) -> int:
    """Particles per replica of the slab: the exact liquid in 40 % of the box, the vapour at
    max(rho_g, vapour_floor_factor x floor) elsewhere (what `warpvdw.scenes` starts from)."""
    coex = coexistence(SLAB_TEMPERATURE)
    floor = Physics(h=setting.h, H=setting.H).density_floor(setting.mass)
    rho_g = max(coex.rho_gas, vapour_floor_factor * floor)
    area = float(np.prod(config.slab_box))
    return int(round((0.4 * coex.rho_liquid + 0.6 * rho_g) * area / setting.mass))


def run_slab_setting(setting: Setting, config: StudyConfig, device: str) -> dict:
    """Problems 2 and 3 for one setting: one `run_scene("slab")` batch."""
    dt = setting.dt
    every = _steps(config.slab_production_time / config.slab_samples, dt)
    params = SceneParameters(
        temperature=SLAB_TEMPERATURE, M=1.0, n_particles=slab_particles(config, setting),
        box=tuple(config.slab_box), mass=setting.mass, h=setting.h, H=setting.H,
        integrator=setting.integrator, dt=dt, precision=setting.precision,
        equilibration_steps=_steps(config.slab_equilibration_time, dt),
        steps=every * config.slab_samples, sample_every=every, slab_fraction=0.4, seed=0)
    timer = {}

    def on_batch(batch):
        _warm_up(batch)
        timer["t"] = _StepTimer(batch)

    ds = run_scene("slab", params, n_replicas=config.slab_replicas, device=device,
                   on_batch=on_batch)

    def values(name):
        return (np.asarray(ds[name].values, float).reshape(-1) if name in ds.variables
                else np.full(config.slab_replicas, np.nan))

    status = np.asarray(ds["status"].values).reshape(-1).astype(str)
    has_profile = "rho_liquid_profile" in ds.variables and "interface_width" in ds.variables
    steps, seconds, measured = step_seconds(timer["t"].chunks)
    return dict(problem="slab", setting=setting, n_particles=params.n_particles,
                replicas=config.slab_replicas, n_ok=int(np.sum(status != "unstable")),
                steps=steps, simulated_time=steps * dt, wall_seconds=seconds,
                wall_seconds_measured=measured,
                status=status.tolist(), liquid_source="profile fit" if has_profile else "histogram",
                rho_liquid_profile=values("rho_liquid_profile"),
                rho_gas_profile=values("rho_gas_profile"),
                rho_liquid_histogram=values("rho_liquid"), rho_gas_histogram=values("rho_gas"),
                interface_width=values("interface_width"),
                surface_tension=values("surface_tension"),
                density_floor=float(Physics(h=setting.h, H=setting.H).density_floor(setting.mass)),
                box=list(config.slab_box))


# ----------------------------------------------------------------------------- analysis
def pareto_front(cost, error) -> np.ndarray:
    """Boolean mask of the non-dominated points when both ``cost`` and ``error`` are to be
    minimised: a point is on the front unless another point is no worse in both and strictly
    better in one. Points with a non-finite coordinate are never on the front (and dominate
    nothing)."""
    c = np.asarray(cost, float).reshape(-1)
    e = np.asarray(error, float).reshape(-1)
    if c.shape != e.shape:
        raise ValueError(f"cost and error: shapes differ, {c.shape} and {e.shape}")
    good = np.isfinite(c) & np.isfinite(e)
    front = good.copy()
    for i in np.nonzero(good)[0]:
        others = good.copy()
        others[i] = False
        dominated = others & (c <= c[i]) & (e <= e[i]) & ((c < c[i]) | (e < e[i]))
        if dominated.any():
            front[i] = False
    return front


def _mean_sem(x) -> tuple[float, float, int]:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, 0
    sem = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan
    return float(np.mean(x)), sem, len(x)


def _cost_columns(res: dict) -> dict:
    s = res["setting"]
    R, t, sec = res["replicas"], res["simulated_time"], res["wall_seconds"]
    return dict(problem=res["problem"], label=s.label, **s.as_dict(), n_particles=res["n_particles"],
                replicas=R, n_ok=res["n_ok"], steps=res["steps"], simulated_time=t,
                wall_seconds=sec, wall_seconds_measured=res["wall_seconds_measured"],
                wall_per_replica=sec / R,
                wall_per_replica_per_time=sec / (R * t) if t > 0 else math.nan,
                particle_steps_per_second=(R * res["n_particles"] * res["steps"] / sec
                                           if sec > 0 else math.nan))


def metric_rows(energy: list[dict], slab: list[dict]) -> list[dict]:
    """The long table: one row per (setting, metric) with value, reference, error, its
    standard error, the cost columns and whether the row is on its metric's Pareto front."""
    coex = coexistence(SLAB_TEMPERATURE)
    rows = []
    for res in energy:
        mean, sem, n = _mean_sem(res["energy_error"])
        drift, drift_sem, _ = _mean_sem(res["energy_drift"])
        rows.append(dict(_cost_columns(res), metric="energy_error", value=mean, value_sem=sem,
                         reference=0.0, error=mean, error_sem=sem, n_values=n, note=(
                             f"drift E(t_end)-E(0) = {drift:.3g} +- {drift_sem:.2g}")))
    refs, counts = {}, {}
    for res in slab:  # width reference: finest mass at each (h, H), all replicas stable
        s = res["setting"]
        key = (s.h, s.H_over_h)
        counts[key] = counts.get(key, 0) + 1
        if np.isfinite(_mean_sem(res["interface_width"])[0]):
            if key not in refs or _ref_rank(res) < _ref_rank(refs[key]):
                refs[key] = res
    for res in slab:
        s = res["setting"]
        cost = _cost_columns(res)
        liquid = (res["rho_liquid_profile"] if res["liquid_source"] == "profile fit"
                  else res["rho_liquid_histogram"])
        mean, sem, n = _mean_sem(liquid)
        rows.append(dict(cost, metric="rho_liquid_error", value=mean, value_sem=sem,
                         reference=coex.rho_liquid, error=abs(mean - coex.rho_liquid) / coex.rho_liquid,
                         error_sem=sem / coex.rho_liquid, n_values=n,
                         note=f"{res['liquid_source']}; bias {mean - coex.rho_liquid:+.4f}"))
        floor = res["density_floor"]
        resolved = floor < coex.rho_gas
        gas = res["rho_gas_profile"] if res["liquid_source"] == "profile fit" else res["rho_gas_histogram"]
        gmean, gsem, gn = _mean_sem(gas)
        hmean, _, _ = _mean_sem(res["rho_gas_histogram"])
        note = (f"floor m W(0,h) = {floor:.4f} {'<' if resolved else '>='} rho_g = {coex.rho_gas:.4f}"
                f" ({'resolved' if resolved else 'NOT resolved: not ranked'}); histogram peak "
                f"{hmean:.4f}")
        err = abs(gmean - coex.rho_gas) / coex.rho_gas
        rows.append(dict(cost, metric="rho_gas_error", value=gmean, value_sem=gsem,
                         reference=coex.rho_gas, error=err if resolved else math.nan,
                         error_sem=gsem / coex.rho_gas if resolved else math.nan, n_values=gn,
                         unranked_error=err, note=note))
        wmean, wsem, wn = _mean_sem(res["interface_width"])
        ref = refs.get((s.h, s.H_over_h))
        if counts[(s.h, s.H_over_h)] == 1:
            err = err_sem = math.nan
            note = "only run at this (h, H): nothing to compare with"
        elif ref is None:
            err = err_sem = math.nan
            note = "no finite width at this (h, H)"
        elif ref is res:
            err = err_sem = math.nan
            note = "reference (finest mass at this h, H)"
        else:
            rmean, rsem, _ = _mean_sem(ref["interface_width"])
            err = abs(wmean - rmean) / rmean
            err_sem = math.sqrt(np.nan_to_num(wsem) ** 2 + np.nan_to_num(rsem) ** 2) / rmean
            note = f"reference {ref['setting'].label}: w = {rmean:.4f} +- {rsem:.2g}"
        rows.append(dict(cost, metric="interface_width_error", value=wmean, value_sem=wsem,
                         reference=math.nan if ref is None else _mean_sem(ref["interface_width"])[0],
                         error=err, error_sem=err_sem, n_values=wn, note=note))
    for r in rows:  # a setting that lost replicas is reported, never recommended
        if r["n_ok"] < r["replicas"]:
            if np.isfinite(r["error"]):
                r["unranked_error"] = r["error"]
            r["error"] = r["error_sem"] = math.nan
            r["note"] += (f"; {r['replicas'] - r['n_ok']} of {r['replicas']} replicas unstable: "
                          "not ranked")
    for metric in METRICS:
        sel = [r for r in rows if r["metric"] == metric]
        front = pareto_front([r["wall_per_replica_per_time"] for r in sel], [r["error"] for r in sel])
        for r, f in zip(sel, front):
            r["pareto"] = bool(f)
    return rows


def _ref_rank(res: dict) -> tuple:
    """Order of preference for the width reference: every replica stable, then the finest
    mass, then the most accurate integration."""
    s = res["setting"]
    return (res["n_ok"] < res["replicas"], s.mass, s.integrator != "rk4", s.precision != "float64",
            s.dt)


def observed_orders(rows: list[dict], metric: str = "energy_error") -> list[dict]:
    """Local orders of convergence in dt, p = log(e1 / e2) / log(dt1 / dt2), between
    successive time steps of each (integrator, precision, mass, h, H/h) group of ``metric``."""
    groups = {}
    for r in rows:
        if r["metric"] == metric and np.isfinite(r["error"]) and r["error"] > 0:
            key = (r["integrator"], r["precision"], r["mass"], r["h"], r["H_over_h"])
            groups.setdefault(key, []).append(r)
    out = []
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: -r["dt"])
        for a, b in zip(rs[:-1], rs[1:]):
            out.append(dict(integrator=key[0], precision=key[1], mass=key[2], h=key[3],
                            H_over_h=key[4], dt_large=a["dt"], dt_small=b["dt"],
                            error_large=a["error"], error_small=b["error"],
                            order=math.log(a["error"] / b["error"]) / math.log(a["dt"] / b["dt"])))
    return out


# ----------------------------------------------------------------------------- output
CSV_COLUMNS = ["problem", "metric", "label", "integrator", "dt", "precision", "mass", "h", "H",
               "H_over_h", "n_particles", "replicas", "n_ok", "steps", "simulated_time",
               "wall_seconds", "wall_seconds_measured", "wall_per_replica",
               "wall_per_replica_per_time",
               "particle_steps_per_second", "value", "value_sem", "reference", "error",
               "error_sem", "unranked_error", "n_values", "pareto", "note"]


def write_csv(rows: list[dict], path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


#: The text columns of the CSV; ``pareto`` is a bool, every other column a number.
_TEXT_COLUMNS = ("problem", "metric", "label", "integrator", "precision", "note")


def read_csv(path) -> list[dict]:
    """The rows `write_csv` wrote (numbers to 6 digits; empty: NaN), e.g. to draw
    `plot_pareto` again from a committed CSV without rerunning the study."""
    def value(k, v):
        if k in _TEXT_COLUMNS:
            return v
        if k == "pareto":
            return v == "True"
        return float(v) if v.strip() else math.nan

    with open(path, newline="") as f:
        return [{k: value(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def _fmt(x, sem=None, digits=3) -> str:
    return format_estimate(x, sem, digits, missing="—")


def metric_table(rows: list[dict], metric: str) -> str:
    """Markdown table of one metric, cheapest first; Pareto-optimal rows marked with ★."""
    sel = sorted((r for r in rows if r["metric"] == metric),
                 key=lambda r: (r["wall_per_replica_per_time"], r["label"]))
    lines = ["| setting | N | ok/R | steps | wall s | s / (replica · t) | value | error | Pareto |",
             "|---|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    for r in sel:
        err = r["error"]
        if not np.isfinite(err) and "unranked_error" in r:
            err_s = f"({_fmt(r['unranked_error'], digits=2)}, not ranked)"
        else:
            err_s = _fmt(err, r["error_sem"], 2)
        lines.append(f"| {r['label']} | {r['n_particles']} | {r['n_ok']}/{r['replicas']} | "
                     f"{r['steps']} | {r['wall_seconds']:.3g} | {r['wall_per_replica_per_time']:.3g} | "
                     f"{_fmt(r['value'], r['value_sem'], 4)} | {err_s} | "
                     f"{'★' if r.get('pareto') else ''} |")
    return "\n".join(lines)


def slab_table(slab: list[dict]) -> str:
    coex = coexistence(SLAB_TEMPERATURE)
    lines = [f"Exact binodal at T = {SLAB_TEMPERATURE}: rho_l = {coex.rho_liquid:.4f}, "
             f"rho_g = {coex.rho_gas:.4f}. Mean ± standard error over replicas.", "",
             "| setting | N | status | rho_l (profile) | rho_l (histogram) | rho_g (profile) | "
             "rho_g (histogram) | floor m W(0,h) | width w | surface tension |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for res in slab:
        st = res["status"]
        counts = ", ".join(f"{k} {st.count(k)}" for k in sorted(set(st)))
        cells = [_fmt(*_mean_sem(res[k])[:2], digits=4) for k in
                 ("rho_liquid_profile", "rho_liquid_histogram", "rho_gas_profile",
                  "rho_gas_histogram")]
        lines.append(f"| {res['setting'].label} | {res['n_particles']} | {counts} | "
                     + " | ".join(cells) + f" | {res['density_floor']:.4f} | "
                     f"{_fmt(*_mean_sem(res['interface_width'])[:2], digits=4)} | "
                     f"{_fmt(*_mean_sem(res['surface_tension'])[:2], digits=3)} |")
    return "\n".join(lines)


def width_convergence_table(slab: list[dict]) -> str:
    """Interface width against mass at the base integrator settings, each (h, H) separately."""
    groups = {}
    for res in slab:  # same integrator, precision, h, H and dt / m (dt may scale with m)
        s = res["setting"]
        key = (s.integrator, s.precision, s.h, s.H_over_h, round(s.dt / s.mass, 12))
        groups.setdefault(key, []).append(res)
    lines = ["| integrator, precision, h, H/h | m | dt | N | floor m W(0,h) | w | "
             "w(m) - w(next finer m) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for key, rs in groups.items():
        if len(rs) < 2:
            continue
        rs = sorted(rs, key=lambda r: -r["setting"].mass)
        ws = [_mean_sem(r["interface_width"]) for r in rs]
        for k, (r, w) in enumerate(zip(rs, ws)):
            diff = ws[k][0] - ws[k + 1][0] if k + 1 < len(rs) else math.nan
            dsem = (math.sqrt(np.nan_to_num(ws[k][1]) ** 2 + np.nan_to_num(ws[k + 1][1]) ** 2)
                    if k + 1 < len(rs) else None)
            lines.append(f"| {key[0]} {key[1]} h={key[2]:g} H/h={key[3]:g} | "
                         f"{r['setting'].mass:g} | {r['setting'].dt:g} | {r['n_particles']} | "
                         f"{r['density_floor']:.4f} | {_fmt(w[0], w[1], 4)} | {_fmt(diff, dsem, 2)} |")
    return "\n".join(lines)


def orders_table(orders: list[dict]) -> str:
    lines = ["| integrator | precision | m | H/h | dt pair | errors | observed order |",
             "|---|---|---:|---:|---|---|---:|"]
    for o in orders:
        lines.append(f"| {o['integrator']} | {o['precision']} | {o['mass']:g} | {o['H_over_h']:g} | "
                     f"{o['dt_large']:g} → {o['dt_small']:g} | {o['error_large']:.2e} → "
                     f"{o['error_small']:.2e} | {o['order']:.2f} |")
    return "\n".join(lines)


def markdown_report(result: dict) -> str:
    rows, cfg = result["rows"], result["config"]
    parts = [f"# Accuracy-cost study ({cfg['name']})", "",
             f"    {result['command']}", "",
             f"- device: {result['device']}",
             f"- warp {result['warp_version']}, warpvdw {result['warpvdw_version']}",
             f"- total wall time of the study: {result['seconds']:.1f} s "
             f"(set-up, compilation and measurements included; the tables' wall times are "
             f"the batches' steps only)",
             f"- energy problem: {cfg['energy_replicas']} replicas x {cfg['energy_particles']} "
             f"particles (at m = 1) at T = {ENERGY_TEMPERATURE}, mean density {ENERGY_DENSITY}, "
             f"for t = {cfg['energy_time']:g}",
             f"- slab problem: {cfg['slab_replicas']} replicas, box {cfg['slab_box'][0]:g} x "
             f"{cfg['slab_box'][1]:g}, T = {SLAB_TEMPERATURE}, equilibration t = "
             f"{cfg['slab_equilibration_time']:g} then production t = "
             f"{cfg['slab_production_time']:g} ({cfg['slab_samples']} samples)",
             "", "Cost is the batch's step time per replica per simulated time unit; "
             "★ marks the Pareto front (no other setting is both cheaper and more accurate).", ""]
    for metric, (_, title, what) in METRICS.items():
        parts += [f"## {title}", "", what, "", metric_table(rows, metric), ""]
    parts += ["## Observed orders of the energy error in dt", "",
              orders_table(result["orders"]), "",
              "## Slab details", "", slab_table(result["slab"]), "",
              "## Interface width against particle mass", "",
              width_convergence_table(result["slab"]), ""]
    return "\n".join(parts)


#: The integrators' colours in the Pareto figure (`warpvdw.analysis.figures.OKABE_ITO`).
INTEGRATOR_COLOURS = {"verlet": F.OKABE_ITO[0], "rk4": F.OKABE_ITO[1]}
#: The precisions' marker shapes in the Pareto figure.
PRECISION_MARKERS = {"float32": "o", "float64": "s"}


def _base_resolution(r: dict) -> bool:
    """Whether a row is at the paper's resolution, m = 1 and H/h = 2 (a filled marker)."""
    return r["mass"] == 1.0 and r["H_over_h"] == 2.0


def plot_pareto(rows: list[dict], path=None):
    """Error against cost (log-log), one panel per metric (`METRICS`), the Pareto front
    highlighted; returns the Figure and saves it at ``path`` if given.

    x: wall seconds of the batch's steps per replica per unit of simulated (reduced) time;
    y: the metric's relative error (dimensionless). Colour: integrator; shape: precision;
    filled: m = 1 and H/h = 2 (the paper's resolution), open: a finer mass or a longer H;
    grey x: not ranked (the legend says why); ringed and joined: the Pareto front."""
    from matplotlib.lines import Line2D

    fig = F.new_figure(figsize=(12, 9.5))
    axes = fig.subplots(2, 2).ravel()
    for ax, (metric, (_, title, what)) in zip(axes, METRICS.items()):
        sel = [r for r in rows if r["metric"] == metric and np.isfinite(r["error"]) and r["error"] > 0
               and np.isfinite(r["wall_per_replica_per_time"])]
        ax.set_title(title, fontsize=F.FONT_SIZE)
        ax.set_xlabel("wall time per replica per unit of simulated time (s)", fontsize=F.FONT_SIZE)
        ax.set_ylabel(f"{title.replace(' error', '')} relative error", fontsize=F.FONT_SIZE)
        unranked = [r for r in rows if r["metric"] == metric and not np.isfinite(r["error"])
                    and np.isfinite(r.get("unranked_error", math.nan)) and r["unranked_error"] > 0]
        for r in unranked:
            ax.plot(r["wall_per_replica_per_time"], r["unranked_error"], "x", color=F.NOT_A_RESULT,
                    ms=7, zorder=2)
        if not sel:
            if not unranked:
                ax.text(0.5, 0.5, "no ranked points\n(see accuracy.md)", ha="center",
                        va="center", transform=ax.transAxes, fontsize=F.FONT_SIZE)
            else:
                F.log_axes(ax)
            continue
        for r in sel:
            c = INTEGRATOR_COLOURS.get(r["integrator"], "k")
            ax.errorbar(r["wall_per_replica_per_time"], r["error"],
                        yerr=(r["error_sem"] if np.isfinite(r["error_sem"]) and r["error_sem"] < r["error"]
                              else None),
                        fmt=PRECISION_MARKERS.get(r["precision"], "o"), color=c,
                        mfc=c if _base_resolution(r) else "white", ms=6, capsize=2, lw=0.8, zorder=3)
        front = sorted((r for r in sel if r.get("pareto")), key=lambda r: r["wall_per_replica_per_time"])
        if front:
            xs = [r["wall_per_replica_per_time"] for r in front]
            ys = [r["error"] for r in front]
            ax.step(xs, ys, where="post", color="k", lw=1.2, alpha=0.7, zorder=2)
            ax.scatter(xs, ys, s=150, facecolors="none", edgecolors=F.OKABE_ITO[4], linewidths=2,
                       zorder=4)
            for k, r in enumerate(front):
                short = (f"{r['integrator']} {r['dt']:g} {r['precision'].replace('float', 'f')}"
                         + ("" if r["mass"] == 1.0 else f" m={r['mass']:g}")
                         + ("" if r["H_over_h"] == 2.0 else f" H/h={r['H_over_h']:g}"))
                ax.annotate(short, (r["wall_per_replica_per_time"], r["error"]),
                            fontsize=F.SMALL_FONT_SIZE, xytext=(5, 5 if k % 2 == 0 else -12),
                            textcoords="offset points")
        F.log_axes(ax)
    handles = [Line2D([], [], color=c, marker="o", ls="", label=k)
               for k, c in INTEGRATOR_COLOURS.items()]
    handles += [Line2D([], [], color="0.4", marker=m, ls="", label=k)
                for k, m in PRECISION_MARKERS.items()]
    handles += [Line2D([], [], color="0.4", marker="o", ls="", label="filled: m = 1, H/h = 2"),
                Line2D([], [], color="0.4", marker="o", mfc="white", ls="",
                       label="open: m ≠ 1 or H/h ≠ 2"),
                Line2D([], [], color=F.OKABE_ITO[4], marker="o", mfc="none", ls="", ms=11, mew=2,
                       label="Pareto front"),
                Line2D([], [], color=F.NOT_A_RESULT, marker="x", ls="",
                       label="not ranked: vapour not resolved (floor m W(0, h) > rho_g) "
                             "or replicas unstable")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=F.SMALL_FONT_SIZE + 1)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return F.save(fig, path)


def print_table(rows: list[dict], file=None) -> None:
    file = file or sys.stdout
    head = (f"{'metric':<22} {'setting':<44} {'N':>5} {'ok/R':>5} {'wall s':>8} "
            f"{'s/(rep*t)':>10} {'value':>11} {'error':>9} {'+-':>8} P")
    print(head, file=file)
    order = list(METRICS)
    for r in sorted(rows, key=lambda r: (order.index(r["metric"]), r["wall_per_replica_per_time"])):
        print(f"{r['metric']:<22} {r['label']:<44} {r['n_particles']:>5} "
              f"{str(r['n_ok']) + '/' + str(r['replicas']):>5} {r['wall_seconds']:>8.3g} "
              f"{r['wall_per_replica_per_time']:>10.3g} {r['value']:>11.5g} {r['error']:>9.2e} "
              f"{r['error_sem']:>8.1e} {'*' if r.get('pareto') else ''}", file=file)


# ----------------------------------------------------------------------------- driver
def run_accuracy_study(out_dir, device: str | None = None, quick: bool = False,
                       config: StudyConfig | None = None, command: str | None = None,
                       log=None) -> dict:
    """Run the study and write accuracy.csv, accuracy.md, pareto.png and accuracy.json into
    ``out_dir``.

    Args:
        out_dir: output folder (created).
        device: Warp device (None: CUDA when present, else the CPU).
        quick: the CPU-sized grid (`quick_config`) instead of the GPU-sized one (`full_config`).
        config: an explicit `StudyConfig` (overrides ``quick``; tests use a tiny one).
        command: the command line to record (default: the Python call).
        log: ``log(text)`` for progress lines (default: print to stdout).
    Returns:
        dict with rows (the long table), energy and slab (per-setting raw results), orders
        (observed orders in dt), files (name -> path), device, command, seconds, config.
    """
    import warp as wp


    log = log or (lambda text: print(text, flush=True))
    cfg = config or (quick_config() if quick else full_config())
    dev = resolve_device(device)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    command = command or (f"run_accuracy_study({str(out_dir)!r}, device={device!r}, quick={quick})")
    started = time.perf_counter()
    log(f"accuracy study '{cfg.name}' on {device_description(dev)}: "
        f"{len(cfg.energy_grid)} energy settings, {len(cfg.slab_grid)} slab settings")
    energy, slab = [], []
    for k, s in enumerate(cfg.energy_grid):
        res = run_energy_setting(s, cfg, dev)
        energy.append(res)
        m, sem, _ = _mean_sem(res["energy_error"])
        log(f"  energy {k + 1}/{len(cfg.energy_grid)} {s.label}: error {m:.3e} +- {sem:.1e}, "
            f"steps {res['wall_seconds']:.2f} s  [{time.perf_counter() - started:.0f} s]")
    for k, s in enumerate(cfg.slab_grid):
        res = run_slab_setting(s, cfg, dev)
        slab.append(res)
        liq = res["rho_liquid_profile"] if res["liquid_source"] == "profile fit" else res["rho_liquid_histogram"]
        m, sem, _ = _mean_sem(liq)
        w, wsem, _ = _mean_sem(res["interface_width"])
        log(f"  slab {k + 1}/{len(cfg.slab_grid)} {s.label}: rho_l {m:.4f} +- {sem:.1g}, "
            f"w {w:.3f} +- {wsem:.1g}, ok {res['n_ok']}/{res['replicas']}, steps "
            f"{res['wall_seconds']:.2f} s  [{time.perf_counter() - started:.0f} s]")
    rows = metric_rows(energy, slab)
    orders = observed_orders(rows)
    result = dict(rows=rows, energy=energy, slab=slab, orders=orders, config=cfg.as_dict(),
                  device=device_description(dev), command=command, warp_version=wp.config.version,
                  warpvdw_version=__version__, seconds=time.perf_counter() - started)
    files = dict(csv=out / "accuracy.csv", markdown=out / "accuracy.md", plot=out / "pareto.png",
                 json=out / "accuracy.json")
    write_csv(rows, files["csv"])
    plot_pareto(rows, files["plot"])
    result["seconds"] = time.perf_counter() - started
    files["markdown"].write_text(markdown_report(result))
    with open(files["json"], "w") as f:
        json.dump(_jsonable({k: v for k, v in result.items()}), f, indent=1)
    result["files"] = {k: str(v) for k, v in files.items()}
    return result


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Setting):
        return obj.as_dict()
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="warpvdw accuracy", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: CUDA if present)")
    parser.add_argument("--quick", action="store_true",
                        help="the CPU-sized grid (about 1-2 minutes) instead of the GPU-sized one")
    args = parser.parse_args(argv)

    words = argv if argv is not None else sys.argv[1:]
    cmd = "warpvdw accuracy " + " ".join(shlex.quote(a) for a in words)
    print(f"command: {cmd}")
    print(f"device:  {device_description(resolve_device(args.device))}", flush=True)
    result = run_accuracy_study(args.out, device=args.device, quick=args.quick, command=cmd)
    print()
    print_table(result["rows"])
    print()
    print("observed orders of the energy error in dt:")
    for o in result["orders"]:
        print(f"  {o['integrator']:>6} {o['precision']} m={o['mass']:g} H/h={o['H_over_h']:g} "
              f"dt {o['dt_large']:g} -> {o['dt_small']:g}: {o['order']:.2f}")
    print(f"\nwrote {', '.join(result['files'].values())}  ({result['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
