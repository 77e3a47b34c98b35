"""Heat conduction split off the integrator and super-time-stepped (``Physics.conduction_scheme
= "sts"``; `warpvdw.engine.terms.conduction` has the scheme and its facts).

A step is C(dt/2) H(dt) C(dt/2) (Strang): H the batch's integrator (velocity Verlet or RK4)
with the conduction pair left out of the force pass, C the conduction term alone,

    du_i/dt = -sum_j m_j / (rho_i rho_j) 2 lambda (T_i - T_j) F(r_ij, h_ij),
    T_i = (u_i + a rhobar_i) / k_b (u_i / k_b without cohesion),

at fixed positions, so rho, rhobar, h_i and the neighbour grid of the last density evaluation
hold for every stage. C(dt/2) is one RKL2 step of s stages (`conduction.rkl2_stages` from dt
and the Gershgorin bound), each stage one h-neighbour pass composed from conduction's ``pair``
function. Every stage conserves sum_i m_i u_i to round-off (the pair is antisymmetric).

The stage count depends only on dt and the bound kept on the batch
(``Batch.conduction_rate_bound``, measured once when unset), so a step has a fixed sequence
of launches and no host synchronisation: it can be captured as a CUDA graph. Frozen replicas
are skipped by every stage (their u, temperature untouched).

With velocity Verlet the first half-kick of H uses the rates cached at the end of the
previous H. Evaluated at the predicted u, they would lag the two conduction half steps
between the two kicks by dt/2 and make the scheme first order; so the predicted evaluation
reads u_pred + (dt/2) L(u_pred) (`ConductionSplit.lead`, one more conduction pass a step),
the state between the two half steps, and the composition stays second order (measured:
tests/test_conduction_split.py).
"""

import functools

import warp as wp

from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbours import periodic_functions, search_functions
from warpvdw.engine.terms import adaptive_h, cohesion, conduction


@functools.lru_cache(maxsize=None)
def stage_kernel(dim: int, scalar, mode: str, with_cohesion: bool, adaptive: bool):
    """The Warp kernel of one RKL2 stage: L(Y_{j-1})_i by the conduction pair over the
    h-neighbours of i, then Y_j = mu Y_{j-1} + nu Y_{j-2} + (1 - mu - nu) Y_0 + mu~ L(Y_{j-1})
    + gamma~ L(Y_0) (``mu_t``, ``gamma_t`` already multiplied by the step tau). Stage 1
    (``first``) stores L(Y_0); the last (``last``) also writes T(Y_s) into ``temperature``.
    Arrays are (R N,) in the batch's precision."""
    vec = wp.types.vector(dim, scalar)
    _, kernel_f = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    pair_lengths = adaptive_h.funcs(dim, scalar, adaptive)
    heat_pair = conduction.funcs(dim, scalar)
    cohesive_temperature = cohesion.funcs(dim, scalar, scalar, False)["temperature"]
    one = scalar(1.0)
    zero = scalar(0.0)

    @wp.func
    def temperature_of(u: scalar, rb: scalar, a: scalar, kb: scalar) -> scalar:
        if wp.static(with_cohesion):
            return cohesive_temperature(u, rb, a, kb)
        else:
            return u / kb

    @wp.kernel(enable_backward=False, module="unique")
    def rkl2_stage(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                   x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                   status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
                   h0: scalar, H0: scalar, hs: wp.array(dtype=scalar),
                   rho: wp.array(dtype=scalar), rhobar: wp.array(dtype=scalar), a: scalar,
                   kb: scalar, conductivity: scalar, y_prev: wp.array(dtype=scalar),
                   y_prev2: wp.array(dtype=scalar), y0: wp.array(dtype=scalar),
                   L0: wp.array(dtype=scalar), out: wp.array(dtype=scalar),
                   temperature: wp.array(dtype=scalar), mu: scalar, nu: scalar, mu_t: scalar,
                   gamma_t: scalar, first: int, last: int):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        rho_i = rho[i]
        T_i = temperature_of(y_prev[i], rhobar[i], a, kb)
        du = zero
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        while search.advance(grid, query, j):
            if j == i:
                continue
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
            if rr < h_ij * h_ij:
                du = heat_pair(du, mass[j], rho_i, rho[j], conductivity, T_i,
                               temperature_of(y_prev[j], rhobar[j], a, kb),
                               kernel_f(wp.sqrt(rr), h_ij))
        if first == 1:
            L0[i] = du
        y = mu * y_prev[i] + nu * y_prev2[i] + (one - mu - nu) * y0[i] + mu_t * du \
            + gamma_t * L0[i]
        out[i] = y
        if last == 1:
            temperature[i] = temperature_of(y, rhobar[i], a, kb)

    return rkl2_stage


class ConductionSplit:
    """An integrator wrapped in two super-time-stepped conduction half steps (module
    docstring). Same interface as the integrators: ``name``, ``evaluations_per_step``,
    ``rates_valid``, ``step(dt)``, ``invalidate()``; plus ``advance(tau, stages)``, the
    conduction-only RKL2 update of u over tau at the current positions."""

    def __init__(self, batch, inner):
        self.batch = b = batch
        self.inner = inner
        self.name = inner.name
        self.evaluations_per_step = inner.evaluations_per_step
        n, dev = b.n_total, b.device
        self._kernel = stage_kernel(b.dim, b.scalar, b.neighbour_mode, b.effects.cohesion,
                                    b.effects.adaptive_h)
        self._buffers = [wp.zeros(n, dtype=b.scalar, device=dev) for _ in range(3)]
        self._L0 = wp.zeros(n, dtype=b.scalar, device=dev)
        self._fields_valid = False   # rho, rhobar, h_i and the grid at the current x
        p = b.physics
        reach = conduction.TERM.support(p)[0] * (p.h_max_factor if b.effects.adaptive_h else 1.0)
        self._query_radius = b.grid.query_radius(reach)
        self._lead = wp.zeros(n if inner.name == "verlet" else 1, dtype=b.scalar, device=dev)
        if inner.name == "verlet":
            inner.predicted_u_lead = self.lead

    @property
    def rates_valid(self) -> bool:
        return self.inner.rates_valid and self._fields_valid

    @rates_valid.setter
    def rates_valid(self, value: bool) -> None:
        self.inner.rates_valid = bool(value)

    def invalidate(self) -> None:
        self.inner.invalidate()
        self._fields_valid = False

    def _refresh_fields(self) -> None:
        """rho, rhobar, h_i and the grid at the current positions (Verlet: its own first rate
        evaluation, the one it would make anyway; RK4: the density passes)."""
        b = self.batch
        if self.inner.name == "verlet":
            if not self.inner.rates_valid:
                b.rates(b.x, b.v, b.u)
                self.inner.rates_valid = True
            else:
                b.grid.build(b.x, b.replica)
        else:
            b.density_passes(b.x, b.v)
        self._fields_valid = True

    def step(self, dt: float) -> None:
        b = self.batch
        if not self._fields_valid or not self.inner.rates_valid:
            self._refresh_fields()
        stages = b.conduction_stages(dt)
        self.advance(0.5 * dt, stages)
        self.inner.step(dt)
        if self.inner.name != "verlet":   # RK4's last evaluation was at its 4th stage's x
            b.density_passes(b.x, b.v)
        self.advance(0.5 * dt, stages)

    def _fixed_inputs(self) -> list:
        b = self.batch
        p, s = b.physics, b.scalar
        return [b.grid.id, b.grid.points, self._query_radius, b.x, b.replica, b.status, b.mass,
                b.box_vec, s(p.h), s(p.H), b.hs, b.rho, b.rhobar, s(p.a), s(p.kb),
                s(p.conductivity)]

    def lead(self, u: wp.array, tau: float) -> wp.array:
        """u + tau L(u) (one forward-Euler conduction stage at the densities just evaluated)
        in a scratch array: Verlet's predicted evaluation reads it, so that its cached rates
        are those of the state between the two conduction half steps around the step
        boundary, where the next first half-kick starts (second order overall)."""
        b = self.batch
        s = b.scalar
        wp.launch(self._kernel, dim=b.n_total,
                  inputs=[*self._fixed_inputs(), u, u, u, self._L0, self._lead, b.temperature,
                          s(1.0), s(0.0), s(tau), s(0.0), 1, 0], device=b.device)
        return self._lead

    def advance(self, tau: float, stages: int) -> None:
        """u <- one s-stage RKL2 step of the conduction term over ``tau`` (time units) at the
        current rho, rhobar, h_i and grid (valid after a rate or density evaluation at the
        current x); writes the batch's temperature (R N,) at the new u."""
        b = self.batch
        s = b.scalar
        fixed = self._fixed_inputs()
        coeffs = conduction.rkl2_coefficients(int(stages))
        y0 = b.u
        prev, prev2 = y0, y0
        for j, (mu, nu, mu_t, gamma_t) in enumerate(coeffs, start=1):
            last = j == len(coeffs)
            out = b.u if last else self._buffers[j % 3]
            wp.launch(self._kernel, dim=b.n_total,
                      inputs=[*fixed, prev, prev2, y0, self._L0, out, b.temperature, s(mu),
                              s(nu), s(mu_t * tau), s(gamma_t * tau), 1 if j == 1 else 0,
                              1 if last else 0], device=b.device)
            prev2, prev = prev, out
