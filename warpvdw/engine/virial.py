"""The per-particle virial pressure tensor of the discrete equations, from the force pass's own
pair function (`warpvdw.engine.passes.pair_forces`), so no pair force is written twice.

For every particle i (one thread), with f_ij the force on i from j of `docs/equations.md`
(pass 3: both kernels' stresses, artificial viscosity, the capillary energy's force, the
core; f_ji = -f_ij),

    w_i = m_i v_i (x) v_i  +  1/4 sum_{j != i} (r_ij (x) f_ij + f_ij (x) r_ij),

so that sum_i w_i = sum_i m_i v_i v_i + sum_{i<j} r_ij (x) f_ij = int P dV, the box-integrated
(Irving-Kirkwood) pressure tensor; each pair's share is split half to each particle. The
pass reads the stored fields of the batch's last rate evaluation (rho, the sound speed, the
stresses A^h, A^H and, with ADKE, h_i): it adds no rate evaluation, and the trajectory is
untouched (the grid is rebuilt on the current positions; every step rebuilds it anyway).
"""

import functools

import numpy as np
import warp as wp

from warpvdw.engine.neighbours import periodic_functions, search_functions
from warpvdw.engine.passes import pair_forces
from warpvdw.engine.physics import Effects

__all__ = ["particle_virials", "virial_kernel"]


@functools.lru_cache(maxsize=None)
def virial_kernel(effects: Effects, dim: int, scalar, mode: str):
    """The Warp kernel ``virial(...)`` of one effect set (its arguments: see
    `particle_virials`); off terms are absent from its code, as in the force pass."""
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    stress_t = mat if effects.tensor_stress else scalar
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    # the force pass's pair function, with every pair force (the cohesion too, wherever the
    # force pass leaves it to the density pass) and no heat
    force_pair = pair_forces(effects, dim, scalar, effects.cohesion, False)
    with_cohesion = effects.cohesion
    zero = scalar(0.0)
    quarter = scalar(0.25)

    @wp.kernel(enable_backward=False, module="unique")
    def virial(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
               x: wp.array(dtype=vec), v: wp.array(dtype=vec),
               replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               mass: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar,
               hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
               sound_speed: wp.array(dtype=scalar), stress_h: wp.array(dtype=stress_t),
               stress_H: wp.array(dtype=stress_t), temperature: wp.array(dtype=scalar),
               alpha: scalar, beta: scalar, core_strength: scalar, core_radius: scalar,
               gradient_coefficient: wp.array(dtype=scalar), rhobar: wp.array(dtype=scalar),
               grad_rhobar: wp.array(dtype=vec), capillary_potential: wp.array(dtype=scalar),
               kinetic: int, w: wp.array(dtype=mat)):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        M = gradient_coefficient[r]
        xi = x[i]
        vi = v[i]
        m_i = mass[i]
        A_hi = stress_h[i]
        A_Hi = A_hi
        if wp.static(with_cohesion):
            A_Hi = stress_H[i]
        W = mat()
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        while search.advance(grid, query, j):
            if j == i:
                continue
            # this pair's f_ij / m_i (its work and core energy unused here)
            acc, du, phi = force_pair(vec(), zero, zero, i, j, xi, vi, A_hi, A_Hi, x, v, mass,
                                      box, h0, H0, hs, rho, temperature, sound_speed, stress_h,
                                      stress_H, alpha, beta, zero, core_strength, core_radius,
                                      M, rhobar, grad_rhobar, capillary_potential)
            f = m_i * acc
            d = min_image(xi - x[j], box)
            W += quarter * (wp.outer(d, f) + wp.outer(f, d))
        if kinetic != 0:
            W += m_i * wp.outer(vi, vi)
        w[i] = W

    return virial


def particle_virials(batch, kinetic: bool = True) -> np.ndarray:
    """Per-particle virial tensors w_i (module docstring) of every replica, float64
    (R, N, d, d), in the batch's units of energy (pressure x area in 2D, x volume in 3D).
    Replicas that are not running get NaN. ``kinetic``: include m_i v_i v_i."""
    d = batch.dim
    k, p, s = batch.kernels, batch.physics, batch.scalar
    kernel = virial_kernel(batch.effects, d, s, batch.neighbour_mode)
    out = wp.zeros(batch.n_total, dtype=k.mat, device=batch.device)
    batch.grid.build(batch.x, batch.replica)
    wp.launch(kernel, dim=batch.n_total,
              inputs=[batch.grid.id, batch.grid.points, batch.grid.query_radius(batch.max_radius),
                      batch.x, batch.v, batch.replica, batch.status, batch.mass, batch.box_vec,
                      s(p.h), s(p.H), batch.hs, batch.rho, batch.sound_speed, batch.stress_h,
                      batch.stress_H, batch.temperature, s(p.alpha), s(p.beta),
                      s(p.core_strength), s(p.core_radius), batch._M, batch.rhobar,
                      batch.grad_rhobar, batch.capillary_potential, int(kinetic), out],
              device=batch.device)
    w = batch.particle_array(out)
    w[~np.asarray(batch.running, bool)] = np.nan
    return w
