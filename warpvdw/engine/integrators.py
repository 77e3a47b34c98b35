"""Time integrators over the batch state (x, v, u): velocity Verlet and classical RK4.

Both advance only replicas whose status is 0 (running) and wrap positions into [0, L).
``rates(x, v, u, dvdt, dudt)`` is the batch's rate evaluation (see `warpvdw.engine.batch`).

- `VelocityVerlet` (second order, one rate evaluation a step): kick-drift-kick with the
  velocity- and energy-dependent rates taken at a predicted (v, u); rates are cached between
  steps, so the cache is part of the state (see `warpvdw.engine.checkpoint`).
- `RungeKutta4` (fourth order, the paper's, four evaluations a step).
"""


import functools

import warp as wp

from warpvdw.engine.neighbours import periodic_functions

INTEGRATORS = ("verlet", "rk4")


@functools.lru_cache(maxsize=None)
def _kernels(dim: int, scalar):
    vec = wp.types.vector(dim, scalar)
    _, wrap = periodic_functions(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def verlet_first_half(x: wp.array(dtype=vec), v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
                          dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
                          replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                          dt: scalar, box: vec, v_pred: wp.array(dtype=vec),
                          u_pred: wp.array(dtype=scalar)):
        i = wp.tid()
        if status[replica[i]] != 0:
            return
        kick_v = scalar(0.5) * dt * dvdt[i]
        kick_u = scalar(0.5) * dt * dudt[i]
        v_half = v[i] + kick_v
        u_half = u[i] + kick_u
        x[i] = wrap(x[i] + dt * v_half, box)
        v[i] = v_half
        u[i] = u_half
        v_pred[i] = v_half + kick_v
        u_pred[i] = u_half + kick_u

    @wp.kernel(enable_backward=False, module="unique")
    def verlet_second_half(v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
                           dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
                           replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                           dt: scalar):
        i = wp.tid()
        if status[replica[i]] != 0:
            return
        v[i] = v[i] + scalar(0.5) * dt * dvdt[i]
        u[i] = u[i] + scalar(0.5) * dt * dudt[i]

    @wp.kernel(enable_backward=False, module="unique")
    def rk4_stage(x0: wp.array(dtype=vec), v0: wp.array(dtype=vec), u0: wp.array(dtype=scalar),
                  xs: wp.array(dtype=vec), vs: wp.array(dtype=vec), us: wp.array(dtype=scalar),
                  dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
                  acc_x: wp.array(dtype=vec), acc_v: wp.array(dtype=vec), acc_u: wp.array(dtype=scalar),
                  replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                  stage_dt: scalar, weight_dt: scalar, first: int, box: vec):
        # Accumulate weight_dt * k of the stage just evaluated at (xs, vs, us), then overwrite
        # (xs, vs, us) with the next stage's state x0 + stage_dt * k.
        i = wp.tid()
        if status[replica[i]] != 0:
            return
        kx = vs[i]
        kv = dvdt[i]
        ku = dudt[i]
        if first == 1:
            acc_x[i] = weight_dt * kx
            acc_v[i] = weight_dt * kv
            acc_u[i] = weight_dt * ku
        else:
            acc_x[i] = acc_x[i] + weight_dt * kx
            acc_v[i] = acc_v[i] + weight_dt * kv
            acc_u[i] = acc_u[i] + weight_dt * ku
        xs[i] = wrap(x0[i] + stage_dt * kx, box)
        vs[i] = v0[i] + stage_dt * kv
        us[i] = u0[i] + stage_dt * ku

    @wp.kernel(enable_backward=False, module="unique")
    def rk4_finish(x: wp.array(dtype=vec), v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
                   acc_x: wp.array(dtype=vec), acc_v: wp.array(dtype=vec), acc_u: wp.array(dtype=scalar),
                   replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32), box: vec):
        i = wp.tid()
        if status[replica[i]] != 0:
            return
        x[i] = wrap(x[i] + acc_x[i], box)
        v[i] = v[i] + acc_v[i]
        u[i] = u[i] + acc_u[i]

    return verlet_first_half, verlet_second_half, rk4_stage, rk4_finish


class VelocityVerlet:
    """Kick-drift-kick velocity Verlet; see docs/equations.md."""

    name = "verlet"
    evaluations_per_step = 1

    def __init__(self, batch):
        self.batch = batch
        n = batch.n_total
        self._first, self._second, _, _ = _kernels(batch.dim, batch.scalar)
        self.v_pred = wp.zeros(n, dtype=batch.vec, device=batch.device)
        self.u_pred = wp.zeros(n, dtype=batch.scalar, device=batch.device)
        self.rates_valid = False
        #: ``(u, tau) -> u'`` applied to the predicted u after the density passes of the
        #: predicted evaluation (set by `warpvdw.engine.conduction_split`), else None
        self.predicted_u_lead = None

    def step(self, dt: float) -> None:
        b = self.batch
        if not self.rates_valid:
            b.rates(b.x, b.v, b.u)
        common = [b.replica, b.status]
        wp.launch(self._first, dim=b.n_total,
                  inputs=[b.x, b.v, b.u, b.dvdt, b.dudt, *common, b.scalar(dt), b.box_vec,
                          self.v_pred, self.u_pred], device=b.device)
        if self.predicted_u_lead is None:
            b.rates(b.x, self.v_pred, self.u_pred)
        else:
            lead = self.predicted_u_lead
            b.rates(b.x, self.v_pred, self.u_pred, adjust_u=lambda u: lead(u, 0.5 * dt))
        wp.launch(self._second, dim=b.n_total,
                  inputs=[b.v, b.u, b.dvdt, b.dudt, *common, b.scalar(dt)], device=b.device)
        self.rates_valid = True

    def invalidate(self) -> None:
        """Forget cached rates (after the state was changed from outside)."""
        self.rates_valid = False


class RungeKutta4:
    """Classical fourth-order Runge-Kutta on (x, v, u)."""

    name = "rk4"
    evaluations_per_step = 4
    _STAGE = (0.5, 0.5, 1.0)
    _WEIGHT = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)

    def __init__(self, batch):
        self.batch = batch
        n, dev = batch.n_total, batch.device
        _, _, self._stage, self._finish = _kernels(batch.dim, batch.scalar)
        self.xs = wp.zeros(n, dtype=batch.vec, device=dev)
        self.vs = wp.zeros(n, dtype=batch.vec, device=dev)
        self.us = wp.zeros(n, dtype=batch.scalar, device=dev)
        self.acc_x = wp.zeros(n, dtype=batch.vec, device=dev)
        self.acc_v = wp.zeros(n, dtype=batch.vec, device=dev)
        self.acc_u = wp.zeros(n, dtype=batch.scalar, device=dev)
        self.rates_valid = True  # RK4 keeps no rates between steps: every step can be captured

    def step(self, dt: float) -> None:
        b = self.batch
        s = b.scalar
        wp.copy(self.xs, b.x)
        wp.copy(self.vs, b.v)
        wp.copy(self.us, b.u)
        for k in range(4):
            b.rates(self.xs, self.vs, self.us)
            stage_dt = self._STAGE[k] * dt if k < 3 else 0.0
            wp.launch(self._stage, dim=b.n_total,
                      inputs=[b.x, b.v, b.u, self.xs, self.vs, self.us, b.dvdt, b.dudt,
                              self.acc_x, self.acc_v, self.acc_u, b.replica, b.status,
                              s(stage_dt), s(self._WEIGHT[k] * dt), 1 if k == 0 else 0, b.box_vec],
                      device=b.device)
        wp.launch(self._finish, dim=b.n_total,
                  inputs=[b.x, b.v, b.u, self.acc_x, self.acc_v, self.acc_u, b.replica, b.status,
                          b.box_vec], device=b.device)

    def invalidate(self) -> None:
        pass


def make_integrator(name: str, batch):
    if name == "verlet":
        return VelocityVerlet(batch)
    if name == "rk4":
        return RungeKutta4(batch)
    raise ValueError(f"integrator: got {name!r}; allowed: {INTEGRATORS}")
