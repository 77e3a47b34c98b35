"""The stable step of a scene's block or sweep grid, from its configuration alone."""

from __future__ import annotations

import numpy as np

from warpvdw.engine.batch import Batch
from warpvdw.engine.timestep import SAFETY, TimeStep, time_step_for_batch
from warpvdw.scenes.initial import initial_condition
from warpvdw.scenes.parameters import needed_effects


def time_step_for_scene(scene: str, params, temperatures=None, gradient_coefficients=None, *,
                        safety: float = SAFETY, device: str | None = "cpu",
                        n_steps: int | None = None) -> TimeStep:
    """Recommended step for a whole sweep or block of ``scene``, from its configuration alone.

    One probe replica (seed ``params.seed``) per distinct temperature, at the largest M, is
    built exactly as the runner builds it and measured with `time_step_for_batch`
    (anticipating every target's liquid). The result depends only on the configuration, never
    on how the replicas are split into batches, so resolving ``dt: auto`` with it keeps a
    replica's trajectory independent of its batch.

    Args:
        scene, params: as for `warpvdw.scenes.runner.run_scene` (``params.dt`` is ignored).
        temperatures, gradient_coefficients: the grid (default params.temperature, params.M).
        safety: fraction of the smallest bound.
        device: where to evaluate the probe (CPU by default: a few hundred particles, one rate
            evaluation; CPU and GPU floats differ in the last bits, so a fixed device keeps the
            resolved step reproducible).
        n_steps: planned run length (see `stable_time_step`); default
            params.equilibration_steps + params.steps.
    """
    temps = np.unique(np.atleast_1d(np.asarray(params.temperature if temperatures is None
                                               else temperatures, dtype=float)))
    Ms = np.atleast_1d(np.asarray(params.M if gradient_coefficients is None
                                  else gradient_coefficients, dtype=float))
    M_max = float(Ms.max())
    ic = initial_condition(scene, params, temps, np.full(len(temps), params.seed))
    effects = needed_effects(scene, params, Ms)
    probe = Batch(ic.positions, ic.velocities, temperature=ic.start_temperature, masses=ic.masses,
                  box=ic.box, target_temperature=ic.start_temperature,
                  gradient_coefficient=np.full(len(temps), M_max), physics=params.physics(),
                  effects=effects, integrator=params.integrator, dt=1.0, device=device,
                  precision=params.precision)
    if n_steps is None:
        n_steps = int(params.equilibration_steps) + int(params.steps)
    return time_step_for_batch(probe, safety=safety, targets=temps, n_steps=n_steps)
