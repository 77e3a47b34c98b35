"""`Batch`: many independent replicas of a periodic smooth-particle van der Waals fluid,
advanced together by one set of Warp kernel launches.

State is structure-of-arrays over all R x N particles (replica r owns indices [rN, (r+1)N)),
with a per-particle replica index and per-replica target temperature, gradient coefficient M,
status, failure step and thermostat work. Geometry (box, N, h, H) is shared within a batch.

Typical use::

    batch = Batch(positions, velocities, internal_energy, box=(40, 10),
                  target_temperature=[0.8, 0.9], gradient_coefficient=[1.0, 1.0],
                  physics=Physics(h=2.5, H=5.0), dt=0.05, device="cpu")
    rates = batch.evaluate_rates()       # dict of NumPy arrays, (R, N, ...)
    batch.step(100)
    state = batch.state()                # positions, velocities, internal_energy, ...
"""


import functools

import numpy as np
import warp as wp

from warpvdw.engine.cell_order import in_original_order, permute
from warpvdw.engine.conduction_split import ConductionSplit
from warpvdw.engine.device import resolve_device
from warpvdw.engine.health import health_kernel
from warpvdw.engine.integrators import INTEGRATORS, make_integrator
from warpvdw.engine.neighbour_list import NeighbourList, list_capacity
from warpvdw.engine.neighbours import DEFAULT_MODE, NeighbourGrid
from warpvdw.engine.passes import RATE_FIELDS, STATUS_REASONS, make_rate_kernels
from warpvdw.engine.physics import Effects, Physics
from warpvdw.engine.reductions import ReplicaSum
from warpvdw.engine.terms.conduction import rkl2_stages
from warpvdw.engine.terms.thermostat import thermostat_kernels
from warpvdw.engine.timestep import conduction_rate_bound

PRECISIONS = {"float32": wp.float32, "float64": wp.float64}
#: the per-particle arrays a cell-order sort permutes: the state, each particle's original
#: index and the rate fields (one of length 1 is left alone)
PARTICLE_ARRAYS = ("x", "v", "u", "mass", "particle_id") + RATE_FIELDS
_INT_MAX = np.iinfo(np.int32).max


def _as_replica_array(name: str, value, n_replicas: int, lower: float | None, strict: bool) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n_replicas,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got {arr.tolist()}; allowed: finite numbers")
    if lower is not None:
        bad = arr <= lower if strict else arr < lower
        if np.any(bad):
            op = ">" if strict else ">="
            raise ValueError(f"{name}: got {arr[bad].tolist()}; allowed: {op} {lower}")
    return arr


def _check_settings(precision, integrator, dt, internal_energy, temperature) -> None:
    """ValueError naming the first bad run setting of a `Batch`."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: got {precision!r}; allowed: {list(PRECISIONS)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator: got {integrator!r}; allowed: {INTEGRATORS}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: got {dt!r}; allowed: a finite number > 0")
    if (internal_energy is None) == (temperature is None):
        raise ValueError("give exactly one of internal_energy or temperature")


class Batch:
    """R replicas of N particles each in a shared periodic box.

    Args:
        positions: (R, N, d) particle positions (wrapped into [0, L) here).
        velocities: (R, N, d); default zero.
        internal_energy: (R, N) specific internal energy u. Give either this or ``temperature``.
        temperature: (R,) or (R, N) initial temperature: u_i = k_b T_i - a rhobar_i is set from
            the densities of the initial configuration.
        masses: (R, N) particle masses; default 1.
        box: (d,) box lengths.
        target_temperature: (R,) thermostat target (> 0).
        gradient_coefficient: (R,) M of the capillary tensor (>= 0).
        physics: shared coefficients (`Physics`).
        effects: compiled effect set; default `Effects.from_physics` (a term is on when its
            coefficient is nonzero; thermostat on).
        integrator: ``"verlet"`` or ``"rk4"``.
        dt: time step.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or None for the default.
        precision: ``"float32"`` or ``"float64"``.
        neighbour_mode: ``"groups"``, ``"zplanes"`` (2D only), ``"cells"`` (a cell list of
            cells half the largest support wide, 5^d of them a query) or ``"auto"``
            (`warpvdw.engine.neighbours.DEFAULT_MODE`: cells).
            The rates are the same but for the order of their sums.
        graph_capture: record one step as a CUDA graph and replay it (fewer launches; default:
            on for CUDA devices, off on the CPU). The trajectory is the same either way.
        neighbour_list: the density pass lists each particle's neighbours for the later passes
            (`warpvdw.engine.neighbour_list`; default on). The trajectory is the same either
            way.
        cell_order_every: sort each replica's particles into cell order every this many steps
            (`warpvdw.engine.cell_order`; 0, the default: never). Only the order of the sums
            changes; `state`, `evaluate_rates` and `particle_array` give the particles in their
            original order.

    With ``physics.conduction_scheme == "sts"`` the integrator is wrapped in two
    super-time-stepped conduction half steps (`warpvdw.engine.conduction_split`);
    ``conduction_rate_bound`` (1 / time, the Gershgorin bound the stage count follows from) is
    measured at the first step unless set (`warpvdw.engine.timestep.apply_time_step` sets it).
    """

    def __init__(self, positions, velocities=None, internal_energy=None, *, temperature=None,
                 masses=None, box, target_temperature=1.0, gradient_coefficient=0.0,
                 physics: Physics | None = None, effects: Effects | None = None,
                 integrator: str = "verlet", dt: float = 0.01, device: str | None = None,
                 precision: str = "float32", neighbour_mode: str = "auto",
                 graph_capture: bool | None = None, neighbour_list: bool = True,
                 cell_order_every: int = 0):
        self.physics = physics = physics or Physics()
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 3 or pos.shape[2] != physics.dim:
            raise ValueError(f"positions: expected shape (R, N, {physics.dim}), got {pos.shape}")
        R, N, d = pos.shape
        if R < 1 or N < 1:
            raise ValueError(f"positions: need at least one replica and one particle, got {pos.shape}")
        self.n_replicas, self.n_per_replica, self.dim = R, N, d
        self.n_total = R * N
        self.box = np.asarray(box, dtype=float).reshape(-1)
        if self.box.shape != (d,) or not np.all(self.box > 0):
            raise ValueError(f"box: expected {d} lengths > 0, got {np.asarray(box).tolist()}")
        _check_settings(precision, integrator, dt, internal_energy, temperature)
        if isinstance(cell_order_every, bool) or int(cell_order_every) != cell_order_every \
                or cell_order_every < 0:
            raise ValueError(f"cell_order_every: got {cell_order_every!r}; allowed: an integer >= 0")
        self.cell_order_every = int(cell_order_every)
        self.target_temperature = _as_replica_array("target_temperature", target_temperature, R, 0.0, True)
        self.gradient_coefficient = _as_replica_array("gradient_coefficient", gradient_coefficient, R, 0.0, False)
        self.effects = effects or Effects.from_physics(physics, self.gradient_coefficient)
        if self.effects.adaptive_h != physics.adaptive_h:
            self.physics = physics = physics.replace(adaptive_h=self.effects.adaptive_h)
        if self.effects.anti_clumping and physics.core_radius <= 0:
            raise ValueError("core_radius: anti_clumping is on but core_radius is 0; allowed: 0 < core_radius <= h")

        self.precision = precision
        self.scalar = scalar = PRECISIONS[precision]
        self.device = dev = resolve_device(device)
        self.integrator_name = integrator
        self.dt = float(dt)
        self.step_count = 0
        self.time = 0.0
        if neighbour_mode == "auto":
            neighbour_mode = DEFAULT_MODE
        self.neighbour_mode = neighbour_mode

        #: conduction split off and super-time-stepped (warpvdw.engine.conduction_split)
        self.split_conduction = self.effects.conduction and physics.conduction_scheme == "sts"
        self.conduction_rate_bound: float | None = None
        #: a fixed RKL2 stage count (overrides the bound; `SceneParameters.conduction_stages`)
        self.conduction_stages_fixed: int | None = None
        listed = bool(neighbour_list)
        self.kernels = k = make_rate_kernels(self.effects, d, scalar, neighbour_mode,
                                             heat_in_forces=not self.split_conduction,
                                             listed=listed)
        self.vec = k.vec
        self.box_vec = k.vec(*self.box)
        self.max_radius = physics.max_support(self.effects)
        self.grid = NeighbourGrid(R, self.box, self.max_radius, self.n_total, d, scalar,
                                  mode=neighbour_mode, device=dev)
        self._force_query_radius = self.grid.query_radius(physics.force_pass_support(self.effects))

        def arr(value, dtype):
            return wp.array(value, dtype=dtype, device=dev)

        n = self.n_total
        pos = pos - self.box * np.floor(pos / self.box)
        vel = np.zeros_like(pos) if velocities is None else np.asarray(velocities, dtype=float)
        if vel.shape != pos.shape:
            raise ValueError(f"velocities: expected shape {pos.shape}, got {vel.shape}")
        m = np.ones((R, N)) if masses is None else np.broadcast_to(np.asarray(masses, float), (R, N))
        if not np.all(m > 0):
            raise ValueError("masses: allowed: > 0")
        self.x = arr(pos.reshape(n, d), k.vec)
        self.v = arr(vel.reshape(n, d), k.vec)
        self.u = wp.zeros(n, dtype=scalar, device=dev)
        self.mass = arr(np.ascontiguousarray(m).reshape(n), scalar)
        self.replica = arr(np.repeat(np.arange(R, dtype=np.int32), N), wp.int32)
        #: (R N,) each stored particle's original index (`warpvdw.engine.cell_order`)
        self.particle_id = arr(np.arange(n, dtype=np.int32), wp.int32)
        if self.cell_order_every:
            self.grid.prepare_cell_order()
        self._permute_scratch: dict = {}
        self.status = wp.zeros(R, dtype=wp.int32, device=dev)
        self.failed_step = arr(np.full(R, _INT_MAX, dtype=np.int32), wp.int32)
        self._pending = wp.zeros(R, dtype=wp.int32, device=dev)
        self._step_counter = wp.zeros(1, dtype=wp.int32, device=dev)
        self.graph_capture = (not wp.get_device(dev).is_cpu) if graph_capture is None else bool(graph_capture)
        self._graph = None
        self._graph_dt = None
        self._speed2 = None
        self.thermostat_work = wp.zeros(R, dtype=wp.float64, device=dev)
        self._target = arr(self.target_temperature, wp.float64)
        self._M = arr(self.gradient_coefficient, scalar)
        self._total_mass = arr(m.sum(axis=1), wp.float64)

        self._allocate_rate_fields(n, R, scalar, k)
        self.neighbour_list = self._neighbour_list(listed, m)

        self._sum = ReplicaSum(R, N, scalar, dev)
        self._sum_out = wp.zeros(R, dtype=wp.float64, device=dev)
        self._scale = wp.zeros(R, dtype=scalar, device=dev)
        self._thermo_scale, self._thermo_apply = thermostat_kernels(scalar)
        self._health, self._commit = health_kernel(d, scalar)
        self.integrator = make_integrator(integrator, self)
        if self.split_conduction:
            self.integrator = ConductionSplit(self, self.integrator)

        if temperature is not None:
            self.set_temperature(temperature)
        else:
            self._set_internal_energy(internal_energy)

    def _set_internal_energy(self, internal_energy) -> None:
        """u from an (R, N) array."""
        R, N = self.n_replicas, self.n_per_replica
        uu = np.asarray(internal_energy, dtype=float)
        if uu.shape != (R, N):
            raise ValueError(f"internal_energy: expected shape {(R, N)}, got {uu.shape}")
        self.u.assign(wp.array(self._to_storage(uu), dtype=self.scalar, device=self.device))

    def _allocate_rate_fields(self, n: int, R: int, scalar, k) -> None:
        """The fields of a rate evaluation, (n,) each; a term's own fields have length 1 while
        the term is off (they are passed to the kernels but never read)."""
        dev = self.device
        self.rho = wp.zeros(n, dtype=scalar, device=dev)
        self.rhobar = wp.zeros(n, dtype=scalar, device=dev)
        self.temperature = wp.zeros(n, dtype=scalar, device=dev)
        self.sound_speed = wp.zeros(n, dtype=scalar, device=dev)
        self.stress_h = wp.zeros(n, dtype=k.stress_t, device=dev)
        self.stress_H = wp.zeros(n if self.effects.cohesion else 1, dtype=k.stress_t, device=dev)
        e = self.effects
        self.velocity_gradient = wp.zeros(n if e.viscosity else 1, dtype=k.mat, device=dev)
        cap = e.capillary or e.capillary_energy
        self.grad_rhobar = wp.zeros(n if cap else 1, dtype=k.vec, device=dev)
        self.lap_rhobar = wp.zeros(n if e.capillary else 1, dtype=scalar, device=dev)
        #: e_i and phi_i = dE_cap / drhobar_i of the capillary energy (capillary_energy)
        self.capillary_energy = wp.zeros(n if e.capillary_energy else 1, dtype=scalar, device=dev)
        self.capillary_potential = wp.zeros(n if e.capillary_energy else 1, dtype=scalar,
                                            device=dev)
        self.core_energy = wp.zeros(n if e.anti_clumping else 1, dtype=scalar, device=dev)
        self.hs = wp.zeros(n if e.adaptive_h else 1, dtype=scalar, device=dev)
        self._log_pilot = wp.zeros(n if e.adaptive_h else 1, dtype=scalar, device=dev)
        self._log_mean = wp.zeros(R, dtype=wp.float64, device=dev)
        self.dvdt = wp.zeros(n, dtype=k.vec, device=dev)
        self.dudt = wp.zeros(n, dtype=scalar, device=dev)


    def _neighbour_list(self, listed: bool, masses: np.ndarray) -> NeighbourList:
        """The list of this batch, or a one-entry placeholder the kernels are passed but never
        read when it is off (capacity 0)."""
        if not listed:
            return NeighbourList(1, 0, 0.0, self.device)
        radius = self.physics.force_pass_support(self.effects)
        mean_density = self.n_per_replica / float(np.prod(self.box))
        capacity = list_capacity(self.physics, radius, float(masses.min()), mean_density, self.dim)
        # a hair over the support: an ADKE h_ij rounded up must not fall off the list
        return NeighbourList(self.n_total, capacity, radius * (1.0 + 1e-5), self.device)

    # ------------------------------------------------------------------ rates
    def _neighbour_inputs(self):
        return [self.grid.id, self.grid.points]

    def _list_inputs(self):
        return [self.neighbour_list.neighbours, self.neighbour_list.counts,
                self.neighbour_list.capacity]

    def density_passes(self, x: wp.array, v: wp.array) -> None:
        """Build the neighbour grid at x and evaluate the density pass (with ADKE first the
        adaptive h_i): writes rho, rhobar (and, with the fused cohesion, its part of dvdt and
        dudt) of this batch."""
        p, k, dev, s = self.physics, self.kernels, self.device, self.scalar
        n = self.n_total
        self.grid.build(x, self.replica)
        g = self._neighbour_inputs()
        common = [x, self.replica, self.status, self.mass, self.box_vec]
        h0, H0 = s(p.h), s(p.H)
        if self.effects.adaptive_h:
            wp.launch(k.pilot_density, dim=n, inputs=[*g, self.grid.query_radius(p.h), *common, h0,
                                                      self._log_pilot], device=dev)
            self._sum(self._log_pilot, self._log_mean)
            wp.launch(_scale_kernel(), dim=self.n_replicas,
                      inputs=[self._log_mean, 1.0 / self.n_per_replica], device=dev)
            wp.launch(k.adaptive_length, dim=n,
                      inputs=[self._log_pilot, self.replica, self.status, self._log_mean, h0,
                              s(p.adke_k), s(p.adke_eps), s(p.h * p.h_min_factor),
                              s(p.h * p.h_max_factor), self.hs], device=dev)
        qr = self.grid.query_radius(self.max_radius)
        wp.launch(k.density, dim=n,
                  inputs=[*g, qr, x, v, self.replica, self.status, self.mass, self.box_vec, h0, H0,
                          self.hs, s(p.a), self.rho, self.rhobar, self.dvdt, self.dudt,
                          *self._list_inputs(), s(self.neighbour_list.radius)], device=dev)

    def rates(self, x: wp.array, v: wp.array, u: wp.array, adjust_u=None) -> None:
        """Evaluate every pass at the state (x, v, u); writes rho, rhobar, temperature, the
        stresses, dvdt and dudt of this batch. ``adjust_u(u) -> u'`` (optional) runs after the
        density passes and the stress and force passes read u' (the split conduction's lead,
        `warpvdw.engine.conduction_split`)."""
        p, k, dev, s = self.physics, self.kernels, self.device, self.scalar
        n = self.n_total
        self.density_passes(x, v)
        if adjust_u is not None:
            u = adjust_u(u)
        g = self._neighbour_inputs()
        h0, H0 = s(p.h), s(p.H)
        qr = self.grid.query_radius(self.max_radius)
        wp.launch(k.stress, dim=n,
                  inputs=[*g, qr, x, v, u, self.replica, self.status, self.mass, self.box_vec, h0, H0,
                          self.hs, self.rho, self.rhobar, self._M, s(p.a), s(p.b), s(p.kb), s(p.eta),
                          s(p.eta_v), self.temperature, self.sound_speed, self.stress_h, self.stress_H,
                          self.velocity_gradient, self.grad_rhobar, self.lap_rhobar,
                          self.capillary_energy, *self._list_inputs()], device=dev)
        if k.capillary_adjoint is not None:
            wp.launch(k.capillary_adjoint, dim=n,
                      inputs=[*g, self._force_query_radius, x, self.replica, self.status,
                              self.mass, self.box_vec, h0, H0, self.hs, self.rhobar,
                              self.grad_rhobar, self._M, self.capillary_energy,
                              self.capillary_potential, *self._list_inputs()], device=dev)
        wp.launch(k.forces, dim=n,
                  inputs=[*g, self._force_query_radius, x, v, self.replica, self.status, self.mass,
                          self.box_vec, h0, H0, self.hs, self.rho, self.temperature,
                          self.sound_speed, self.stress_h, self.stress_H, s(p.alpha), s(p.beta),
                          s(p.conductivity), s(p.core_strength), s(p.core_radius), self._M,
                          self.rhobar, self.grad_rhobar, self.capillary_potential, self.dvdt,
                          self.dudt, self.core_energy, *self._list_inputs()], device=dev)

    def evaluate_rates(self) -> dict[str, np.ndarray]:
        """Evaluate the rates once at the current state and return them as NumPy arrays:
        rho, rhobar, temperature, sound_speed, h (R, N); dvdt (R, N, d); dudt (R, N); and, when
        their effects are on, velocity_gradient (R, N, d, d), grad_rhobar (R, N, d),
        lap_rhobar (R, N) (capillary), capillary_potential (R, N) (capillary_energy: phi_i);
        core_energy (R,) (the pair potential Phi of each replica) and capillary_energy (R,)
        (E_cap of each replica; zero unless capillary_energy is on)."""
        self.rates(self.x, self.v, self.u)
        self.integrator.invalidate()
        read = self.particle_array
        out = {"rho": read(self.rho), "rhobar": read(self.rhobar),
               "temperature": read(self.temperature), "sound_speed": read(self.sound_speed),
               "dvdt": read(self.dvdt), "dudt": read(self.dudt)}
        out["h"] = (read(self.hs) if self.effects.adaptive_h
                    else np.full((self.n_replicas, self.n_per_replica), self.physics.h))
        if self.effects.viscosity:
            out["velocity_gradient"] = read(self.velocity_gradient)
        if self.effects.capillary or self.effects.capillary_energy:
            out["grad_rhobar"] = read(self.grad_rhobar)
        if self.effects.capillary:
            out["lap_rhobar"] = read(self.lap_rhobar)
        if self.effects.capillary_energy:
            out["capillary_potential"] = read(self.capillary_potential)
        out["core_energy"] = self._core_energy()
        out["capillary_energy"] = self._capillary_energy()
        return out

    # ------------------------------------------------------------------ stepping
    def set_temperature(self, temperature) -> None:
        """Set u so that every particle has temperature T (scalar, (R,) or (R, N)), from the
        densities of the current configuration: u_i = k_b T_i - a rhobar_i."""
        R, N = self.n_replicas, self.n_per_replica
        T = np.broadcast_to(np.asarray(temperature, dtype=float).reshape(
            (R, 1) if np.ndim(temperature) == 1 else np.shape(temperature)), (R, N))
        if not np.all(T > 0):
            raise ValueError("temperature: allowed: > 0")
        self.rates(self.x, self.v, self.u)
        rhobar = self.particle_array(self.rhobar)
        u = self.physics.kb * T - (self.physics.a * rhobar if self.effects.cohesion else 0.0)
        self.u.assign(wp.array(self._to_storage(u), dtype=self.scalar, device=self.device))
        self.integrator.invalidate()

    def set_target_temperature(self, target_temperature) -> None:
        """Change the thermostat targets ((R,) or scalar, > 0)."""
        self.target_temperature = _as_replica_array("target_temperature", target_temperature,
                                                    self.n_replicas, 0.0, True)
        self._target.assign(wp.array(self.target_temperature, dtype=wp.float64, device=self.device))

    def conduction_stages(self, dt: float) -> int:
        """RKL2 stages of each conduction half step at step dt (split scheme), from
        ``conduction_rate_bound`` (measured here, once, when unset), or the fixed
        ``conduction_stages_fixed``."""
        if self.conduction_stages_fixed is not None:
            return int(self.conduction_stages_fixed)
        if self.conduction_rate_bound is None:
            self.conduction_rate_bound = conduction_rate_bound(self)
        return rkl2_stages(dt, self.conduction_rate_bound)

    def step(self, n_steps: int = 1, callback=None) -> None:
        """Advance ``n_steps`` steps of size ``dt``. ``callback(batch)`` runs after each step."""
        for _ in range(int(n_steps)):
            if self.cell_order_every and self.step_count % self.cell_order_every == 0:
                self.sort_by_cell()
            if self.graph_capture and self.integrator.rates_valid:
                key = (self.dt, self.conduction_stages(self.dt) if self.split_conduction else 0)
                if self._graph is None or self._graph_dt != key:
                    wp.capture_begin(device=self.device)
                    try:
                        self._one_step()
                    finally:
                        self._graph = wp.capture_end(device=self.device)
                    self._graph_dt = key
                wp.capture_launch(self._graph)
            else:
                self._one_step()
            self.step_count += 1
            self.time += self.dt
            if callback is not None:
                callback(self)

    def sort_by_cell(self) -> None:
        """Store each replica's particles in cell order now (`warpvdw.engine.cell_order`; with
        the cell list, its own order)."""
        self._permute(self.grid.cell_order(self.x, self.replica))

    def permute_particles(self, order) -> None:
        """Store the particles in the order ``order`` ((R N,) ints: the current storage index
        of the particle to store in each slot; a permutation within each replica). What the
        batch gives back (`state`, `particle_array`) does not change but for rounding."""
        order = np.asarray(order)
        n, N = self.n_total, self.n_per_replica
        if order.shape != (n,) or not np.array_equal(np.sort(order), np.arange(n)) \
                or not np.array_equal(order // N, np.arange(n) // N):
            raise ValueError(f"order: got shape {order.shape}; allowed: a permutation of "
                             f"0..{n - 1} within each replica's {N} slots")
        self._permute(wp.array(order.astype(np.int32), dtype=wp.int32, device=self.device))

    def _permute(self, order: wp.array) -> None:
        """Apply ``order`` to the state and to the fields of the latest rate evaluation, and
        rebuild the grid, so that the integrator's cached rates stay those of the state
        (Verlet's are at the predicted velocities: evaluating them afresh would change the
        trajectory)."""
        arrays = [getattr(self, name) for name in PARTICLE_ARRAYS]
        permute(order, [a for a in arrays if a.shape[0] == self.n_total], self._permute_scratch)
        self.grid.build(self.x, self.replica)

    def _one_step(self) -> None:
        """Every launch of one step; no host synchronisation, so it can be captured as a graph."""
        self.integrator.step(self.dt)
        if self.effects.thermostat:
            self._apply_thermostat()
        self._check_health()

    def _apply_thermostat(self) -> None:
        p, dev = self.physics, self.device
        relax = 1.0 if p.thermostat_tau <= self.dt else self.dt / p.thermostat_tau
        self._sum(self.temperature, self._sum_out, self.mass)
        wp.launch(self._thermo_scale, dim=self.n_replicas,
                  inputs=[self._sum_out, self._total_mass, self._target, self.status, relax, p.kb,
                          self._scale, self.thermostat_work], device=dev)
        wp.launch(self._thermo_apply, dim=self.n_total,
                  inputs=[self.u, self.temperature, self.replica, self.status, self._scale,
                          self.scalar(p.kb)], device=dev)

    def _check_health(self) -> None:
        wp.launch(self._health, dim=self.n_total,
                  inputs=[self.x, self.v, self.u, self.rho, self.temperature, self.replica,
                          self.status, self.scalar(self.physics.b), self.scalar(self.physics.speed_limit),
                          self._step_counter, self.failed_step, self._pending], device=self.device)
        wp.launch(self._commit, dim=self.n_replicas,
                  inputs=[self._pending, self.status, self._step_counter], device=self.device)

    # ------------------------------------------------------------------ read back
    def state(self) -> dict[str, np.ndarray]:
        """Current state as float64 NumPy arrays: positions, velocities (R, N, d);
        internal_energy, masses, density, cohesive_density, temperature (R, N) (the last three
        from the latest rate evaluation)."""
        read = self.particle_array
        return {"positions": read(self.x), "velocities": read(self.v),
                "internal_energy": read(self.u), "masses": read(self.mass),
                "density": read(self.rho), "cohesive_density": read(self.rhobar),
                "temperature": read(self.temperature)}

    def particle_array(self, a: wp.array, dtype=float) -> np.ndarray:
        """A host copy of the per-particle device array ``a`` ((R N,) of scalars, vectors or
        matrices) as ``dtype`` (None: the device array's own), shaped (R, N, ...), with the
        particles in their original order (the order they were given in, whatever order they
        are stored in: reordered on the device, `warpvdw.engine.cell_order.in_original_order`)."""
        values = in_original_order(a, self.particle_id).numpy()
        if dtype is not None:
            values = values.astype(dtype)
        return values.reshape((self.n_replicas, self.n_per_replica) + values.shape[1:])

    def _to_storage(self, values) -> np.ndarray:
        """(R N, ...) rows of an (R, N, ...) original-order array, in the storage order."""
        values = np.asarray(values, dtype=float)
        return values.reshape((self.n_total,) + values.shape[2:])[self.particle_id.numpy()]

    def set_state(self, positions=None, velocities=None, internal_energy=None) -> None:
        """Overwrite parts of the state ((R, N, d) or (R, N) arrays, original order)."""
        d = self.dim
        if positions is not None:
            pos = self._to_storage(np.asarray(positions, float).reshape(-1, self.n_per_replica, d))
            with np.errstate(invalid="ignore"):
                pos = pos - self.box * np.floor(pos / self.box)
            self.x.assign(wp.array(pos, dtype=self.vec, device=self.device))
        if velocities is not None:
            vel = np.asarray(velocities, float).reshape(-1, self.n_per_replica, d)
            self.v.assign(wp.array(self._to_storage(vel), dtype=self.vec, device=self.device))
        if internal_energy is not None:
            u = np.asarray(internal_energy, float).reshape(-1, self.n_per_replica)
            self.u.assign(wp.array(self._to_storage(u), dtype=self.scalar, device=self.device))
        self.integrator.invalidate()

    def _replica_total(self, on: bool, per_particle: wp.array) -> np.ndarray:
        """(R,) sums of a per-particle potential energy of the latest rate evaluation, zeros
        while its term is off."""
        if not on:
            return np.zeros(self.n_replicas)
        return self._sum(per_particle, wp.zeros(self.n_replicas, dtype=wp.float64,
                                                device=self.device)).numpy()

    def _core_energy(self) -> np.ndarray:
        return self._replica_total(self.effects.anti_clumping, self.core_energy)

    def _capillary_energy(self) -> np.ndarray:
        return self._replica_total(self.effects.capillary_energy, self.capillary_energy)

    def energies(self) -> dict[str, np.ndarray]:
        """Per-replica energies (R,) float64 at the current state, summed on the device:
        kinetic sum m v^2/2, internal sum m u, core (anti-clumping potential Phi) and capillary
        (E_cap of the energy-derived capillary force; zero otherwise), both from the latest
        rate evaluation (with Verlet at the current positions; with RK4 at its last stage's),
        total = kinetic + internal + core + capillary, thermostat_work
        (energy added so far) and mean_temperature (mass-weighted, from the latest rate
        evaluation)."""
        if self._speed2 is None:
            self._speed2 = wp.zeros(self.n_total, dtype=self.scalar, device=self.device)
        wp.launch(_half_speed_squared_kernel(self.dim, self.scalar), dim=self.n_total,
                  inputs=[self.v, self._speed2], device=self.device)
        out = wp.zeros(self.n_replicas, dtype=wp.float64, device=self.device)
        kinetic = self._sum(self._speed2, out, self.mass).numpy().copy()
        internal = self._sum(self.u, out, self.mass).numpy().copy()
        mean_T = self._sum(self.temperature, out, self.mass).numpy() / self._total_mass.numpy()
        core = self._core_energy()
        cap = self._capillary_energy()
        return {"kinetic": kinetic, "internal": internal, "core": core, "capillary": cap,
                "total": kinetic + internal + core + cap,
                "thermostat_work": self.thermostat_work.numpy().copy(),
                "mean_temperature": mean_T}

    def replica_status(self) -> list[dict]:
        """One dict per replica: code, reason and the step of the first failure (None if ok)."""
        codes = self.status.numpy()
        steps = self.failed_step.numpy()
        return [{"code": int(c), "reason": STATUS_REASONS[int(c)],
                 "step": None if c == 0 else int(s)} for c, s in zip(codes, steps)]

    @property
    def running(self) -> np.ndarray:
        """(R,) bool: replicas still running."""
        return self.status.numpy() == 0


@functools.lru_cache(maxsize=None)
def _scale_kernel():
    @wp.kernel(enable_backward=False, module="unique")
    def scale(a: wp.array(dtype=wp.float64), factor: wp.float64):
        r = wp.tid()
        a[r] = a[r] * factor

    return scale


@functools.lru_cache(maxsize=None)
def _half_speed_squared_kernel(dim: int, scalar):
    vec = wp.types.vector(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def half_speed_squared(v: wp.array(dtype=vec), out: wp.array(dtype=scalar)):
        i = wp.tid()
        out[i] = scalar(0.5) * wp.dot(v[i], v[i])

    return half_speed_squared
