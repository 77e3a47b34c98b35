"""The step a user would otherwise write: vectorised NumPy with SciPy's periodic cKDTree.

Same discrete equations as the Warp kernels (docs/equations.md) for the effect sets of
`warpvdw.studies.bench` (cohesion, capillary, viscosity, conduction, scaling thermostat; 2D or 3D,
fixed h), velocity Verlet, one replica at a time, float64. It exists to be timed against
the Warp engine (`warpvdw bench --baseline`) and is checked against it in
tests/test_baseline.py so the comparison is like for like.
"""

import math

import numpy as np
from scipy.spatial import cKDTree


class NumpyReplica:
    """One replica: positions x (N, d), velocities v (N, d), specific internal energy u (N,),
    masses m (N,), box (d,), in float64."""

    #: the switches it implements; a batch with any other term on is refused
    SUPPORTED = ("cohesion", "capillary", "viscosity", "conduction", "thermostat")

    @classmethod
    def unsupported(cls, effects) -> list[str]:
        """The switches on in ``effects`` that the baseline does not implement."""
        return [k for k, on in effects.as_dict().items() if on and k not in cls.SUPPORTED]

    def __init__(self, x, v, u, m, box, physics, effects, target_temperature=1.0, M=0.0):
        extra = self.unsupported(effects)
        if extra:
            raise ValueError(f"effects: {extra} not in the NumPy baseline; allowed: "
                             f"{list(self.SUPPORTED)}")
        self.box = np.asarray(box, float)
        self.x = np.mod(np.asarray(x, float), self.box)
        self.v = np.array(v, float)
        self.u = np.array(u, float)
        self.m = np.broadcast_to(np.asarray(m, float), self.u.shape).copy()
        self.p, self.e = physics, effects
        self.T_target, self.M = float(target_temperature), float(M)
        self.d = self.x.shape[1]
        self.cw = 5.0 / math.pi if self.d == 2 else 105.0 / (16.0 * math.pi)
        self._a = None

    def _kernel(self, r, h):
        q = r / h
        inside = q < 1.0
        s = np.where(inside, 1.0 - q, 0.0)
        w = self.cw / h**self.d * (1.0 + 3.0 * q) * s**3
        f = 12.0 * self.cw / h ** (self.d + 2) * s**2
        return w, f

    def rates(self, x, v, u):
        """(dvdt (N, d), dudt (N,), temperature (N,)) at state (x, v, u)."""
        p, e, m, n = self.p, self.e, self.m, len(u)
        h, H = p.h, p.H
        rmax = max(h, H) if e.cohesion else h
        pairs = cKDTree(x, boxsize=self.box).query_pairs(rmax, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[i] - x[j]
        d -= self.box * np.round(d / self.box)
        r = np.sqrt((d * d).sum(1))
        w_h, f_h = self._kernel(r, h)
        w0 = self.cw / h**self.d
        rho = m * w0 + np.bincount(i, m[j] * w_h, n) + np.bincount(j, m[i] * w_h, n)
        if e.cohesion:
            w_H, f_H = self._kernel(r, H)
            rb = m * self.cw / H**self.d + np.bincount(i, m[j] * w_H, n) + np.bincount(j, m[i] * w_H, n)
            T = (u + p.a * rb) / p.kb
        else:
            rb = rho
            T = u / p.kb
        p_rep = rho * p.kb * T / (1.0 - rho * p.b)
        eye = np.eye(self.d)
        A_h = (p_rep / rho**2)[:, None, None] * eye
        A_H = (-p.a * np.ones(n))[:, None, None] * eye if e.cohesion else None
        gw_h = -f_h[:, None] * d
        if e.viscosity:
            dv = v[j] - v[i]
            outer = dv[:, :, None] * gw_h[:, None, :]
            G = np.zeros((n, self.d, self.d))
            np.add.at(G, i, (m[j] / rho[j])[:, None, None] * outer)
            np.add.at(G, j, (m[i] / rho[i])[:, None, None] * outer)
            div = np.trace(G, axis1=1, axis2=2)
            S = 0.5 * (G + G.transpose(0, 2, 1)) - (div / self.d)[:, None, None] * eye
            A_h = A_h + (-2.0 * p.eta * S - (p.eta_v * div)[:, None, None] * eye) / rho[:, None, None] ** 2
        if e.capillary:
            gw_H = -f_H[:, None] * d
            diff = rb[j] - rb[i]
            g = np.zeros((n, self.d))
            np.add.at(g, i, (m[j] / rb[j] * diff)[:, None] * gw_H)
            np.add.at(g, j, (m[i] / rb[i] * diff)[:, None] * gw_H)
            lap = 2.0 * (np.bincount(i, m[j] / rb[j] * diff * f_H, n) - np.bincount(j, m[i] / rb[i] * diff * f_H, n))
            C = (-self.M * (rb * lap + 0.5 * (g * g).sum(1)))[:, None, None] * eye \
                + self.M * g[:, :, None] * g[:, None, :]
            A_H = A_H + C / rb[:, None, None] ** 2
        acc = np.zeros_like(x)
        du = np.zeros(n)
        vij = v[i] - v[j]
        for A, gw in ((A_h, gw_h), (A_H, -f_H[:, None] * d if e.cohesion else None)):
            if A is None:
                continue
            Ag = np.einsum("pab,pb->pa", A[i] + A[j], gw)
            np.add.at(acc, i, -m[j][:, None] * Ag)
            np.add.at(acc, j, m[i][:, None] * Ag)
            work = 0.5 * (vij * Ag).sum(1)
            du += np.bincount(i, m[j] * work, n) + np.bincount(j, m[i] * work, n)
        if e.conduction:
            q = 2.0 * p.conductivity * (T[i] - T[j]) * f_h / (rho[i] * rho[j])
            du += -np.bincount(i, m[j] * q, n) + np.bincount(j, m[i] * q, n)
        return acc, du, T

    def step(self):
        """One velocity-Verlet step as in docs/equations.md, then the scaling thermostat."""
        dt = self.dt
        if self._a is None:
            self._a, self._du, self._T = self.rates(self.x, self.v, self.u)
        v_half = self.v + 0.5 * dt * self._a
        u_half = self.u + 0.5 * dt * self._du
        self.x = np.mod(self.x + dt * v_half, self.box)
        self._a, self._du, self._T = self.rates(self.x, v_half + 0.5 * dt * self._a, u_half + 0.5 * dt * self._du)
        self.v = v_half + 0.5 * dt * self._a
        self.u = u_half + 0.5 * dt * self._du
        if self.e.thermostat:
            s = self.T_target / (np.sum(self.m * self._T) / np.sum(self.m))
            self.u = self.u + (s - 1.0) * self.p.kb * self._T
