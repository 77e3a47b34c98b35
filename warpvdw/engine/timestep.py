"""Stable time step of the smooth-particle van der Waals fluid, from the stability limit of
every active effect. docs/stability.md has the derivations, the calibration runs and the
numbers; this docstring is the summary.

For every active effect e the module estimates ``bound_e``, the step at which that term alone
goes unstable under the chosen integrator, as

    bound_e = CALIBRATION[integrator][e] x theory_e,

``theory_e`` from the linearised discrete term (Lucy-kernel Fourier symbols, integrator
stability region) and ``CALIBRATION`` the ratio of the measured edge to it (bisection on
small CPU runs, docs/stability.md). The recommended step is ``safety x min_e bound_e``.
`TimeStep.limits` holds ``safety x bound_e`` per effect and `TimeStep.bounds` the bounds.

Integrator stability regions (edges):

- oscillatory terms (forces that depend on positions), growth factors exp(+-i omega dt):
  leapfrog is stable for omega dt < 2 (``OSCILLATORY``), classical RK4 for omega dt < 2 sqrt 2.
- dissipative terms (rates that depend on v or u: viscosity, conduction), dy/dt = -lambda y.
  Our velocity Verlet evaluates them at the *predicted* (v, u) from the previous step's cached
  rates; with z = lambda dt a step maps (y, dt dy/dt) by [[1 - z/2, (1 - z)/2], [-z, -z]],
  characteristic polynomial mu^2 - (1 - 3z/2) mu - z/2, root mu = -1 at z = 1: stable for
  lambda dt < 1 (``DISSIPATIVE``; forward Euler has 2). RK4: lambda dt < 2.785. Measured:
  the RK4 / Verlet ratio of the conduction edge is 2.75 (docs/stability.md).
- the pressure force depends on u (through T), and u's rate on the predicted velocity: for
  that coupling the predicted-(v, u) Verlet is *weakly* unstable at every dt (a linear
  model's growth per step is ~(omega dt)^4 / 8 when half of omega^2 goes through u, as for
  the repulsive part with c_v = k_b), so the acoustic edge depends on the run length and on
  the physical damping: measured 0.28 x theory over 300 steps without viscosity, 0.18 x
  over 1500 steps (the (omega dt)^4 law predicts (300/1500)^(1/4) = 0.67: 0.19), and 0.31-0.34
  x with eta = 0.1, M = 1 (0.31 over 1500 steps). RK4 reaches 0.81 x theory.

Every limit below is declared by its term, beside the term's equations (`warpvdw.engine.terms`:
``step_limit`` and ``calibration``), and read from there; the Lucy-kernel constants live in
`warpvdw.engine.kernels`.

Lucy-kernel constants (support radius h, normalised transform W^(k); by quadrature, 2D / 3D):

- max_k k h W^(k)         = 2.00 / 2.07   (SPH gradient, at k h = 3.2)        KAPPA_GRAD
- max_k (k h W^(k))^2     = 3.99 / 4.28   (gradient of a gradient)            KAPPA_GRAD2
- L(k) h^2 -> 2 int F h^2 = 20.0 / 21.0   (Brookshaw second derivative, k -> inf) KAPPA_LAP
- max_k k W^ sqrt(L) H^2  = 6.36 / 6.82   (capillary wave, at k H = 4.1)       KAPPA_CAP

Theory per effect (c = sqrt(2 k_b T) / (1 - rho b) at rho_max, T_max; |v| the largest speed):

- acoustic: omega = KAPPA_GRAD (c + |v|) / h, from the pressure-gradient part of the SPH
  dispersion relation omega^2 = c^2 k^2 W^(k)^2 + ...:
  theory = OSC h / (KAPPA_GRAD (c + |v|))  (= h / (c + |v|) for leapfrog in 2D).
- artificial viscosity (Monaghan 1992): c + |v| -> c + |v| + 1.2 (alpha c + beta mu_max).
- viscous: dv/dt = (eta_eff / rho) lap v through the two-pass velocity gradient (symbol
  (k W^)^2 <= KAPPA_GRAD2 / h^2), eta_eff = max(eta, 2 eta (1 - 1/d) + eta_v):
  theory = DIFF rho_min h^2 / (KAPPA_GRAD2 eta_eff); diffusion is fastest where rho is
  smallest, hence rho_min.
- conduction (``conduction_scheme="explicit"``; with ``"sts"`` it caps nothing and
  ``TimeStep.state["conduction_stages"]`` is the RKL2 stage count of each half step, from dt
  and G, `warpvdw.engine.terms.conduction.rkl2_stages`):
  dT_i/dt = sum_j K_ij (T_j - T_i), K_ij = 2 lambda m_j F_ij / (k_b rho_i rho_j).
  Measured on a batch (`conduction_rate_bound`): the Gershgorin bound
  G = max_i 2 sum_j K_ij >= lambda_max, theory = DIFF / G. Without a state: G ~
  2 KAPPA_LAP lambda / (k_b rho_min h^2) (uniform-fluid value of the row sum, at rho_min),
  which overestimates G in the vapour (few neighbours) by up to 3x, so it is conservative.
- capillary: the capillary pressure -M rhobar lap rhobar gives a dispersive wave
  omega^2 = M rho k^2 W^_H(k)^2 L_H(k) (~ M rho k^4 at small k):
  theory = OSC H^2 / (KAPPA_CAP sqrt(M rho_max)). The capillary tensor is built with the
  cohesive kernel H, so the length is H (using h would be (H/h)^2 = 4x too strict).
- force: a particle accelerated from rest at a_max crosses h/2 in sqrt(h / a_max):
  theory = (OSC / 2) sqrt(h / a_max) (not calibrated: a guard, it never limited a run here).
- anti-clumping core: phi = c (1 - r^2/sigma^2)^4 is stiffest at r = 0 (phi'' = 8 c / sigma^2);
  with n = max(1, rho_max V_d sigma^d / m) neighbours inside sigma, omega^2 <= 2 n 8 c /
  (sigma^2 m) (Gershgorin): theory = OSC / omega.

With the adaptive smoothing length every h and H above is the smallest, h h_min_factor.
"""


import functools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbours import periodic_functions, search_functions
from warpvdw.engine.passes import RATE_FIELDS
from warpvdw.engine.physics import Effects, Physics
from warpvdw.engine.terms import TERMS, StepState
from warpvdw.engine.terms.conduction import rate_bound, rkl2_stages
from warpvdw.eos import VanDerWaals

#: Relative excess of a step over a limit that `check_time_step` takes for rounding.
ROUNDING = 1e-5
#: Default safety factor: the recommended step is this fraction of the smallest calibrated
#: bound (docs/stability.md: auto dt stable on the hard cases, 2 x auto dt caught).
SAFETY = 0.5

#: Run length (steps) the calibrated Verlet acoustic edge holds for without viscosity; see
#: `stable_time_step`'s ``n_steps``.
CALIBRATION_STEPS = 300

# Edges of the integrators' stability regions: oscillatory (omega dt) and dissipative (lambda dt).
OSCILLATORY = {"verlet": 2.0, "rk4": 2.0 * math.sqrt(2.0)}
DISSIPATIVE = {"verlet": 1.0, "rk4": 2.785}

#: Measured edge / theory of every limit per integrator (docs/stability.md, "Calibration"),
#: gathered from the terms' declarations (`warpvdw.engine.terms`); the force limit is a guard, not
#: calibrated (1).
CALIBRATION = {integrator: {"force": 1.0, **{name: cal[integrator] for term in TERMS
                                              for name, cal in term.calibration.items()}}
               for integrator in ("verlet", "rk4")}


@dataclass(frozen=True)
class TimeStep:
    """A recommended time step and where it comes from.

    Attributes:
        dt: the recommended step, ``safety * min(bounds)``.
        limiting: name of the effect with the smallest bound.
        limits: effect name -> recommended step of that effect alone (``safety * bound``).
        bounds: effect name -> calibrated stability edge of that effect alone.
        safety: the safety factor used.
        state: the measured or given quantities the limits were computed from.
    """

    dt: float
    limiting: str
    limits: dict
    bounds: dict = field(default_factory=dict)
    safety: float = SAFETY
    state: dict = field(default_factory=dict)

    def describe(self) -> str:
        parts = ", ".join(f"{k} {v:.4g}" for k, v in sorted(self.limits.items(), key=lambda kv: kv[1]))
        return f"dt = {self.dt:.4g} (limited by {self.limiting}; per effect: {parts})"


def sound_speed(physics: Physics, rho: float, T: float) -> float:
    """Sound speed of the repulsive part, c = sqrt(2 k_b T) / (1 - rho b) (docs/equations.md);
    infinite at or beyond close packing."""
    x = 1.0 - rho * physics.b
    if x <= 0:
        return math.inf
    return math.sqrt(2.0 * physics.kb * max(T, 0.0)) / x


def stable_time_step(physics: Physics, effects: Effects | None = None, *, rho_max: float,
                     T_max: float, M_max: float = 0.0, mass: float = 1.0,
                     accel_max: float | None = None, safety: float = SAFETY,
                     rho_min: float | None = None, v_max: float = 0.0,
                     mu_max: float | None = None, conduction_rate: float | None = None,
                     integrator: str = "verlet", n_steps: int | None = None) -> TimeStep:
    """Recommended time step for a state with densities up to ``rho_max`` and temperatures up
    to ``T_max`` (the module docstring has every limit and its constant).

    Args:
        physics, effects: coefficients and active terms (effects default
            ``Effects.from_physics(physics, [M_max])``).
        rho_max, T_max: largest density and temperature (the sound speed's worst case).
        M_max: largest gradient coefficient M (capillary limit).
        mass: particle mass (core limit; the default rho_min).
        accel_max: largest |dv/dt|; None skips the force limit.
        safety: fraction of the smallest bound to recommend.
        rho_min: smallest density (viscous and formula conduction limits); default the fixed-h
            density floor m W(0, h), the lowest density a particle can have.
        v_max: largest particle speed (added to c).
        mu_max: largest Monaghan mu_ij (artificial viscosity); default 2 v_max.
        conduction_rate: measured Gershgorin bound of the conduction operator
            (`conduction_rate_bound`); default the uniform-fluid formula at rho_min.
        integrator: ``"verlet"`` or ``"rk4"``.
        n_steps: planned run length. With Verlet and neither viscosity nor artificial
            viscosity, the acoustic bound is scaled by (CALIBRATION_STEPS / n_steps)^(1/4)
            when n_steps > CALIBRATION_STEPS (the weak instability of the predicted-u
            scheme, module docstring). Ignored otherwise.
    Returns:
        `TimeStep`.
    """
    if integrator not in OSCILLATORY:
        raise ValueError(f"integrator: got {integrator!r}; allowed: {sorted(OSCILLATORY)}")
    if not (safety > 0 and math.isfinite(safety)):
        raise ValueError(f"safety: got {safety!r}; allowed: a finite number > 0")
    if not (rho_max > 0 and math.isfinite(rho_max)):
        raise ValueError(f"rho_max: got {rho_max!r}; allowed: a finite number > 0")
    if not math.isfinite(T_max):
        raise ValueError(f"T_max: got {T_max!r}; allowed: a finite number")
    if rho_max * physics.b >= 1.0:
        raise ValueError(f"rho_max: got {rho_max!r}, rho b = {rho_max * physics.b:.4g} >= 1: at or "
                         f"beyond close packing the sound speed is infinite and no step is stable")
    if effects is None:
        effects = Effects.from_physics(physics, [M_max])
    p = physics
    osc, diff = OSCILLATORY[integrator], DISSIPATIVE[integrator]
    cal = CALIBRATION[integrator]
    scale = p.h_min_factor if effects.adaptive_h else 1.0
    h, H = p.h * scale, p.H * scale
    if rho_min is None:
        rho_min = p.density_floor(mass)
    rho_min = max(float(rho_min), 1e-12)
    c = sound_speed(p, rho_max, T_max)
    v_max = float(v_max)
    state = StepState(physics=p, effects=effects, h=h, H=H, c=c, v_max=v_max, rho_min=rho_min,
                      rho_max=float(rho_max), M_max=float(M_max), mass=float(mass),
                      mu_max=mu_max, conduction_rate=conduction_rate, osc=osc, diff=diff)
    # super-time-stepped conduction caps nothing; its stages follow dt and this bound
    split_rate = (rate_bound(state) if effects.conduction and p.conduction_scheme == "sts"
                  else None)
    theory: dict[str, float] = {}
    for term in TERMS:   # every active term's own limits (repulsion's acoustic one always)
        if term.step_limit is not None and (term.name is None or getattr(effects, term.name)):
            theory.update(term.step_limit(state))
    if accel_max is not None and accel_max > 0:
        # a particle accelerated from rest at a_max crosses h/2 in sqrt(h / a_max): a guard
        theory["force"] = 0.5 * osc * math.sqrt(h / accel_max)

    bounds = {k: float(v * cal.get(k, 1.0)) for k, v in theory.items()}
    horizon = 1.0
    if (integrator == "verlet" and n_steps is not None and n_steps > CALIBRATION_STEPS
            and not (effects.viscosity or effects.artificial_viscosity)):
        horizon = (CALIBRATION_STEPS / float(n_steps)) ** 0.25
        bounds["acoustic"] *= horizon
    limiting = min(bounds, key=bounds.get)
    limits = {k: safety * v for k, v in bounds.items()}
    state = dict(rho_max=float(rho_max), rho_min=rho_min, T_max=float(T_max), M_max=float(M_max),
                 v_max=v_max, accel_max=None if accel_max is None else float(accel_max),
                 conduction_rate=None if conduction_rate is None else float(conduction_rate),
                 sound_speed=c, integrator=integrator, horizon_factor=horizon)
    if split_rate is not None:
        state["conduction_rate"] = split_rate
        state["conduction_stages"] = rkl2_stages(limits[limiting], split_rate)
    return TimeStep(dt=limits[limiting], limiting=limiting, limits=limits, bounds=bounds,
                    safety=float(safety), state=state)


def _merge(steps: list[TimeStep]) -> TimeStep:
    """Per-effect minimum of several TimeSteps (same safety)."""
    bounds: dict[str, float] = {}
    for s in steps:
        for k, v in s.bounds.items():
            bounds[k] = min(v, bounds.get(k, math.inf))
    first = steps[0]
    limiting = min(bounds, key=bounds.get)
    limits = {k: first.safety * v for k, v in bounds.items()}
    state = dict(first.state)
    state["sound_speed"] = max(s.state["sound_speed"] for s in steps)
    state["anticipated"] = [s.state for s in steps[1:]]
    if "conduction_stages" in state:
        state["conduction_stages"] = rkl2_stages(limits[limiting], state["conduction_rate"])
    return TimeStep(dt=limits[limiting], limiting=limiting, limits=limits, bounds=bounds,
                    safety=first.safety, state=state)


@functools.lru_cache(maxsize=None)
def _conduction_bound_kernel(dim: int, scalar, mode: str, adaptive: bool):
    import warp as wp


    vec = wp.types.vector(dim, scalar)
    _, kernel_f = lucy(dim, scalar)
    half = scalar(0.5)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)

    @wp.kernel(enable_backward=False, module="unique")
    def bound(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
              x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
              status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
              h0: scalar, hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
              out: wp.array(dtype=wp.float64)):
        # Gershgorin row bound of the linearised conduction operator dT_i/dt = sum_j K_ij
        # (T_j - T_i), K_ij = 2 lambda m_j F_ij / (k_b rho_i rho_j): 2 sum_j K_ij, without the
        # factor lambda / k_b (applied on the host).
        i = wp.tid()
        r = replica[i]
        out[i] = wp.float64(0.0)
        if status[r] != 0:
            return
        xi = x[i]
        s = scalar(0.0)
        h_ij = h0
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        while search.advance(grid, query, j):
            if j == i:
                continue
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            if wp.static(adaptive):
                h_ij = half * (hs[i] + hs[j])
            if rr < h_ij * h_ij:
                s += mass[j] / rho[j] * kernel_f(wp.sqrt(rr), h_ij)
        out[i] = wp.float64(scalar(4.0) * s / rho[i])

    return bound


def conduction_rate_bound(batch, replicas=None) -> float:
    """Largest Gershgorin bound of the conduction operator over the running particles of
    ``batch``, at the densities of its latest rate evaluation (call `Batch.evaluate_rates` or
    step first): max_i 2 sum_j K_ij with K_ij = 2 lambda m_j F(r_ij, h_ij) / (k_b rho_i rho_j),
    so that every eigenvalue lambda_max of the linearised conduction term is below it.
    ``replicas``: (R,) bool mask of the replicas to include (default the running ones)."""
    import warp as wp

    p = batch.physics
    kernel = _conduction_bound_kernel(batch.dim, batch.scalar, batch.neighbour_mode,
                                      batch.effects.adaptive_h)
    out = wp.zeros(batch.n_total, dtype=wp.float64, device=batch.device)
    batch.grid.build(batch.x, batch.replica)
    qr = batch.grid.query_radius(batch.max_radius)
    wp.launch(kernel, dim=batch.n_total,
              inputs=[batch.grid.id, batch.grid.points, qr, batch.x, batch.replica, batch.status,
                      batch.mass, batch.box_vec, batch.scalar(p.h), batch.hs, batch.rho, out],
              device=batch.device)
    mask = batch.running if replicas is None else np.asarray(replicas, dtype=bool)
    values = out.numpy().reshape(batch.n_replicas, batch.n_per_replica)[mask]
    return float(values.max()) * p.conductivity / p.kb if values.size else 0.0


def measure_state(batch) -> dict:
    """rho_max, rho_min, T_max, v_max, accel_max, M_max, mass and (with conduction) the
    conduction operator's Gershgorin bound over the running replicas of ``batch``, from one
    rate evaluation at the current state. The integrator's cached rates and the fields of the
    latest evaluation are restored afterwards, so measuring does not change the trajectory.

    A running replica with a particle at or beyond close packing (rho b >= 1) is left out
    (``beyond_close_packing`` lists them): the health check freezes it at its next step. With
    no other replica left this raises ValueError."""
    import warp as wp

    integ = batch.integrator
    names = RATE_FIELDS + ("_log_pilot", "_log_mean")
    saved = {n: wp.clone(getattr(batch, n)) for n in names}
    valid = bool(getattr(integ, "rates_valid", False))
    try:
        rates = batch.evaluate_rates()
        running = batch.running
        if not np.any(running):
            raise ValueError("no running replica to measure")
        beyond = running & (rates["rho"].max(axis=1) * batch.physics.b >= 1.0)
        if np.all(beyond[running]):
            raise ValueError(
                f"every running replica has a particle at or beyond close packing (max rho b = "
                f"{rates['rho'][running].max() * batch.physics.b:.4g} >= 1): no step is stable; "
                f"the health check freezes them at their next step")
        running = running & ~beyond
        cond = conduction_rate_bound(batch, running) if batch.effects.conduction else None
    finally:
        for n, a in saved.items():
            wp.copy(getattr(batch, n), a)
        if valid:
            integ.rates_valid = True
    st = batch.state()
    rho = rates["rho"][running]
    T = rates["temperature"][running]
    v = np.linalg.norm(st["velocities"][running], axis=-1)
    a = np.linalg.norm(rates["dvdt"][running], axis=-1)
    m = st["masses"][running]
    return dict(rho_max=float(rho.max()), rho_min=float(rho.min()), T_max=float(T.max()),
                v_max=float(v.max()), accel_max=float(a.max()),
                M_max=float(np.max(batch.gradient_coefficient[running])),
                mass=float(m.min()), conduction_rate=cond, replicas=running,
                beyond_close_packing=[int(r) for r in np.flatnonzero(beyond)])


def time_step_for_batch(batch, safety: float = SAFETY, *, anticipate: bool = True,
                        targets=None, n_steps: int | None = None,
                        integrator: str | None = None) -> TimeStep:
    """Recommended step for ``batch`` at its current state (`measure_state`: rho_max, rho_min,
    T_max, |v|_max, |a|_max, M_max and the conduction Gershgorin bound of the running
    replicas). Measuring does not change the trajectory.

    Args:
        batch: a `warpvdw.Batch`.
        safety: fraction of the smallest bound.
        anticipate: also size the sound speed for what the thermostat targets will make: for
            every target T below T_c, the coexisting liquid (rho_l(T), T) of the van der Waals
            fluid, and the hottest target at the measured rho_max (a quench whose liquid is
            not there yet, or is still to be heated). The smaller bound of each effect is kept.
        targets: more temperatures to anticipate besides the current thermostat targets (a
            quench's final targets while the batch is still held at the start temperature).
        n_steps: planned run length (see `stable_time_step`).
        integrator: default the batch's.
    """
    s = measure_state(batch)
    integrator = integrator or batch.integrator_name
    common = dict(M_max=s["M_max"], mass=s["mass"], accel_max=s["accel_max"], safety=safety,
                  rho_min=s["rho_min"], v_max=s["v_max"], conduction_rate=s["conduction_rate"],
                  integrator=integrator, n_steps=n_steps)
    steps = [stable_time_step(batch.physics, batch.effects, rho_max=s["rho_max"],
                              T_max=s["T_max"], **common)]
    if anticipate:
        p = batch.physics
        fluid = VanDerWaals(a=p.a, b=p.b, kb=p.kb)
        targets = np.unique(np.concatenate([batch.target_temperature[s["replicas"]],
                                            np.ravel(np.asarray([] if targets is None else targets,
                                                                dtype=float))]))
        steps.append(stable_time_step(p, batch.effects, rho_max=s["rho_max"],
                                      T_max=float(targets.max()), **common))
        for T in targets[targets < fluid.critical_temperature]:
            rho_l = float(fluid.coexistence(float(T)).rho_liquid)
            steps.append(stable_time_step(p, batch.effects, rho_max=max(rho_l, s["rho_max"]),
                                          T_max=float(T), **common))
    return _merge(steps) if len(steps) > 1 else steps[0]


def check_time_step(dt: float, step, effects: Effects | None = None, *, safety: float = SAFETY,
                    **state) -> str | None:
    """A warning string when the fixed step ``dt`` exceeds the recommended step of any effect,
    else None.

    Args:
        dt: the step to check.
        step: a `TimeStep`; a `warpvdw.Batch` (measured with `time_step_for_batch`, ``state``
            its keyword arguments); or a `Physics` (``state`` the keyword arguments of
            `stable_time_step`: rho_max, T_max, ...).
        effects: with a `Physics`, the active terms.
        safety: with a Batch or Physics, the safety factor.
    """
    if isinstance(step, TimeStep):
        ts = step
    elif isinstance(step, Physics):
        ts = stable_time_step(step, effects, safety=safety, **state)
    else:
        ts = time_step_for_batch(step, safety=safety, **state)
    # a step "over" by float32 rounding is not (the limits come from sums over neighbours,
    # whose order depends on the neighbour search: a probe and a run may differ by ~1e-7)
    over = {k: dt / v for k, v in ts.limits.items() if dt > v * (1.0 + ROUNDING)}
    if not over:
        return None
    order = sorted(over, key=over.get, reverse=True)
    worst = order[0]
    # enough digits that dt and the worst limit print apart (a step 1e-4 over reads 1.0001x)
    digits = max(4, 2 - math.floor(math.log10(over[worst] - 1.0)))
    parts = ", ".join(f"{k} (recommended {ts.limits[k]:.{digits}g}, edge {ts.bounds[k]:.4g})"
                      for k in order)
    edge = ts.bounds[worst]
    verdict = ("beyond the calibrated stability edge: expect the replicas to blow up and be frozen"
               if dt >= edge * (1.0 - 1e-9) else "inside the calibrated edge but without the safety margin")
    return (f"dt = {dt:.{digits}g} exceeds the recommended step of {parts}: "
            f"{over[worst]:.{digits - 2}f}x the {worst} limit (safety {ts.safety:g}), {verdict}; "
            f"use dt <= {ts.dt:.{digits}g}")


def apply_time_step(batch, dt="auto", safety: float = SAFETY, *, warn: bool = True,
                    **kwargs) -> TimeStep:
    """Set or check the step of ``batch`` before a run.

    ``dt="auto"`` sets ``batch.dt`` to `time_step_for_batch`'s recommendation; a number is
    kept, and `check_time_step`'s warning, if any, is issued as a RuntimeWarning (``warn``).
    Returns the `TimeStep` the decision was based on."""
    ts = time_step_for_batch(batch, safety=safety, **kwargs)
    if getattr(batch, "split_conduction", False):
        batch.conduction_rate_bound = ts.state["conduction_rate"]   # the stages follow dt
    if isinstance(dt, str):
        if dt != "auto":
            raise ValueError(f"dt: got {dt!r}; allowed: a number > 0 or 'auto'")
        batch.dt = float(ts.dt)
        return ts
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: got {dt!r}; allowed: a number > 0 or 'auto'")
    batch.dt = dt
    message = check_time_step(dt, ts)
    if message and warn:
        warnings.warn(message, RuntimeWarning, stacklevel=2)
    return ts
