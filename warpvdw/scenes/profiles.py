"""The slab's density profile of every replica at once, on the device.

The y-averaged SPH mass-density field on the line points x_b = (b + 1/2) L_x / B,

    rho(x_b) = sum_j m_j K(x_b - x'_j) / A,    x'_j = (x_j - c + L_x / 2) mod L_x,

K the Lucy kernel integrated over the transverse directions (linear interpolation in the table
of `warpvdw.scenes.measurements.projected_kernel`), c the replica's slab centre and A the
transverse area: `warpvdw.scenes.measurements.density_profile`, which is its NumPy float64
reference, for all replicas in one launch. One thread a (replica, bin) sums over the replica's
particles in a fixed order, so the result does not depend on the launch (no atomics) and is
float64 whatever the batch's precision. It moves the slab sample's profile off the host:
NumPy took ~3.3 ms a replica of 8266 particles a sample, in the host's time between the GPU's
steps.
"""

import functools

import numpy as np
import warp as wp


@functools.lru_cache(maxsize=None)
def _shift_kernel(dim: int, scalar):
    vec = wp.types.vector(dim, scalar)
    f64 = wp.float64

    @wp.kernel(enable_backward=False, module="unique")
    def shift(x: wp.array(dtype=vec), mass: wp.array(dtype=scalar), n_per_replica: int,
              centre: wp.array(dtype=f64), length: f64, xs: wp.array(dtype=f64),
              ms: wp.array(dtype=f64)):
        j = wp.tid()
        y = wp.mod(f64(x[j][0]) + f64(0.5) * length - centre[j / n_per_replica], length)
        if y < f64(0.0):
            y += length
        xs[j] = y
        ms[j] = f64(mass[j])

    return shift


@wp.kernel(enable_backward=False)
def _profile(xs: wp.array(dtype=wp.float64), ms: wp.array(dtype=wp.float64), n_per_replica: int,
             length: wp.float64, h: wp.float64, table: wp.array(dtype=wp.float64),
             inv_area: wp.float64, out: wp.array2d(dtype=wp.float64)):
    r, b = wp.tid()
    half = wp.float64(0.5) * length
    scale = wp.float64(table.shape[0] - 1) / h
    last = table.shape[0] - 2
    x_b = (wp.float64(b) + wp.float64(0.5)) * length / wp.float64(out.shape[1])
    total = wp.float64(0.0)
    for j in range(r * n_per_replica, (r + 1) * n_per_replica):
        s = wp.abs(x_b - xs[j])
        if s > half:            # the minimum image: both points lie in [0, L)
            s = length - s
        if s < h:
            t = s * scale
            i0 = wp.min(int(t), last)
            w = t - wp.float64(i0)
            total += ms[j] * (table[i0] + w * (table[i0 + 1] - table[i0]))
    out[r, b] = total * inv_area


class DensityProfiles:
    """The slab profiles (module docstring) for one batch geometry, its kernel table kept on
    the device.

    Args:
        batch: the `warpvdw.engine.batch.Batch` (its box, h, dim, precision and device).
        n_bins: line points B along x.
        table: (n,) K at n equally spaced points of [0, h], K(h) = 0
            (`warpvdw.scenes.measurements.projected_kernel_table`).
    """

    def __init__(self, batch, n_bins: int, table):
        self.n_bins = int(n_bins)
        self.box = np.asarray(batch.box, float)
        self.h = float(batch.physics.h)
        dev = batch.device
        self._table = wp.array(np.asarray(table, float), dtype=wp.float64, device=dev)
        self._shift = _shift_kernel(batch.dim, batch.scalar)
        self._xs = wp.zeros(batch.n_total, dtype=wp.float64, device=dev)
        self._ms = wp.zeros(batch.n_total, dtype=wp.float64, device=dev)
        self._out = wp.zeros((batch.n_replicas, self.n_bins), dtype=wp.float64, device=dev)
        self._geometry = self._geometry_of(batch)

    @staticmethod
    def _geometry_of(batch) -> tuple:
        return (batch.n_replicas, batch.n_per_replica, tuple(np.asarray(batch.box, float)),
                float(batch.physics.h), batch.dim, str(batch.device))

    def __call__(self, batch, centres) -> np.ndarray:
        """(R, B) float64 profiles of every replica, each moved so that its ``centres`` ((R,)
        slab centres along x) sits at L_x / 2. Replicas that are not running are computed
        too (mask them)."""
        if self._geometry_of(batch) != self._geometry:
            raise ValueError(f"DensityProfiles: made for (R, N, box, h, dim, device) "
                             f"{self._geometry}, called with {self._geometry_of(batch)}")
        dev, L = batch.device, float(self.box[0])
        centres = wp.array(np.asarray(centres, float), dtype=wp.float64, device=dev)
        wp.launch(self._shift, dim=batch.n_total,
                  inputs=[batch.x, batch.mass, batch.n_per_replica, centres, L, self._xs,
                          self._ms], device=dev)
        wp.launch(_profile, dim=(batch.n_replicas, self.n_bins),
                  inputs=[self._xs, self._ms, batch.n_per_replica, L, self.h, self._table,
                          1.0 / float(np.prod(self.box[1:])), self._out], device=dev)
        return self._out.numpy().copy()
