"""Independent NumPy float64 pair forces and per-particle virial of the discrete equations
(`docs/equations.md`, pass 3), the reference for `warpvdw.engine.virial`.

Built on the kernel and geometry of `tests/reference_numpy.py` (not the package's), with a
scipy cKDTree for the periodic pair search.
"""

from __future__ import annotations

import numpy as np
from reference_numpy import lucy_F, minimum_image, wrap_positions
from scipy.spatial import cKDTree


def _stress_matrix(s, n, d):
    s = np.asarray(s, float)
    if s.ndim == 1 or s.shape[1:] == ():
        return s.reshape(n)[:, None, None] * np.eye(d)
    return s.reshape(n, d, d)


def pair_forces(positions, velocities, masses, rho, stress_h, stress_H, box, physics, effects,
                hs=None, sound_speed=None):
    """All interacting pairs of one replica and the force f_ij on i from j (f_ji = -f_ij).

    Args:
        positions, velocities: (N, d); masses, rho: (N,).
        stress_h, stress_H: A^h = P^h/rho^2 and A^H = P^H/rhobar^2, (N,) or (N, d, d)
            (``stress_H`` ignored without cohesion).
        physics, effects: the batch's `Physics` and `Effects`.
        hs: (N,) adaptive smoothing lengths (with ADKE), else None.
        sound_speed: (N,) (needed with artificial viscosity).
    Returns:
        i, j (P,) pair indices (i < j), r_ij (P, d) = min image of x_i - x_j, f_ij (P, d).
    """
    box = np.asarray(box, float)
    d = box.size
    x = wrap_positions(np.asarray(positions, float), box)
    n = len(x)
    m = np.asarray(masses, float).reshape(n)
    rmax = max(physics.h * (physics.h_max_factor if effects.adaptive_h else 1.0),
               physics.H * (physics.h_max_factor if effects.adaptive_h else 1.0) * effects.cohesion,
               physics.core_radius * effects.anti_clumping)
    pairs = cKDTree(x, boxsize=box).query_pairs(rmax, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    r_ij = minimum_image(x[i] - x[j], box)
    r = np.sqrt(np.sum(r_ij * r_ij, axis=1))
    if effects.adaptive_h and hs is not None:
        hs = np.asarray(hs, float).reshape(n)
        h_ij = 0.5 * (hs[i] + hs[j])
    else:
        h_ij = np.full(len(i), physics.h)
    H_ij = h_ij * (physics.H / physics.h)
    mm = m[i] * m[j]
    f_h = lucy_F(r, h_ij, d)
    Ah = _stress_matrix(stress_h, n, d)
    force = (mm * f_h)[:, None] * np.einsum("pab,pb->pa", Ah[i] + Ah[j], r_ij)
    if effects.cohesion:
        AH = _stress_matrix(stress_H, n, d)
        f_H = lucy_F(r, H_ij, d)
        force += (mm * f_H)[:, None] * np.einsum("pab,pb->pa", AH[i] + AH[j], r_ij)
    if effects.artificial_viscosity:
        v = np.asarray(velocities, float).reshape(n, d)
        c = np.asarray(sound_speed, float).reshape(n)
        rh = np.asarray(rho, float).reshape(n)
        vr = np.sum((v[i] - v[j]) * r_ij, axis=1)
        mu = h_ij * vr / (r * r + 0.01 * h_ij * h_ij)
        Pi = (-physics.alpha * 0.5 * (c[i] + c[j]) * mu + physics.beta * mu * mu) / (0.5 * (rh[i] + rh[j]))
        Pi = np.where((vr < 0) & (r < h_ij), Pi, 0.0)
        force += (mm * Pi * f_h)[:, None] * r_ij
    if effects.anti_clumping:
        sig2 = physics.core_radius ** 2
        s = np.clip(1.0 - r * r / sig2, 0.0, None)
        force += (8.0 * physics.core_strength / sig2 * s ** 3)[:, None] * r_ij
    return i, j, r_ij, force


def particle_virial(positions, velocities, masses, rho, stress_h, stress_H, box, physics, effects,
                    hs=None, sound_speed=None, kinetic: bool = True):
    """Per-particle virial tensors (N, d, d) of one replica:
    w_i = m_i v_i v_i + 1/2 sum_j r_ij (x) f_ij (symmetrised, each pair half to each side)."""
    box = np.asarray(box, float)
    d = box.size
    n = len(positions)
    i, j, r_ij, f = pair_forces(positions, velocities, masses, rho, stress_h, stress_H, box,
                                physics, effects, hs=hs, sound_speed=sound_speed)
    pv = 0.25 * (r_ij[:, :, None] * f[:, None, :] + f[:, :, None] * r_ij[:, None, :])
    w = np.zeros((n, d, d))
    np.add.at(w, i, pv)
    np.add.at(w, j, pv)
    if kinetic:
        v = np.asarray(velocities, float).reshape(n, d)
        w += np.asarray(masses, float).reshape(n)[:, None, None] * v[:, :, None] * v[:, None, :]
    return w
