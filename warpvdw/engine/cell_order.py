"""Particles stored in cell order: every so many steps each replica's particles are sorted by
the neighbour grid's cell (row-major within the replica), so that a cell's particles, and the
particles of the cells around it, lie together in memory and the neighbour loops' gathers
(x_j, rho_j, the stresses of j) read nearly contiguous memory (issue 16).

Only the order within a replica changes (replica r keeps the indices [rN, (r+1)N)); the rates
do not depend on it but for the order of their sums. ``particle_id`` ((R N,) int32, permuted with
the state) is each stored particle's original index, which `warpvdw.engine.batch.Batch` uses to
give its state back in the original order.

In the 2D ``zplanes`` mode and the ``cells`` mode the grid's threads run in this same order
(`warpvdw.engine.neighbours.search_functions`' ``point_id``), so after a sort thread t works on
slot t; in the ``groups`` mode Warp orders the grid by cell and then replica, so only the
neighbours' gathers gain.
"""

import functools
from typing import Any

import numpy as np
import warp as wp

_INT32_KEYS = 2**31 - 1


@wp.kernel(enable_backward=False)
def _gather(src: wp.array(dtype=Any), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=Any)):
    i = wp.tid()
    dst[i] = src[order[i]]


@wp.kernel(enable_backward=False)
def _scatter(src: wp.array(dtype=Any), particle_id: wp.array(dtype=wp.int32),
             dst: wp.array(dtype=Any)):
    i = wp.tid()
    dst[particle_id[i]] = src[i]


def in_original_order(a: wp.array, particle_id: wp.array) -> wp.array:
    """A new device array holding ``a`` ((R N,) in the storage order) in the particles'
    original order: ``out[particle_id[i]] = a[i]``, so that a host copy needs no reordering
    (a random scatter on the host costs ~60 ms for 2^20 positions; on a GPU this is ~0.02 ms).
    ValueError when ``a`` is not one entry a particle (an effect's one-element placeholder)."""
    if a.shape[0] != particle_id.shape[0]:
        raise ValueError(f"in_original_order: got {a.shape[0]} entries for "
                         f"{particle_id.shape[0]} particles; allowed: one a particle")
    out = wp.empty_like(a)
    wp.launch(_scatter, a.shape[0], inputs=[a, particle_id, out], device=a.device)
    return out


@functools.lru_cache(maxsize=None)
def cell_key_kernel(dim: int, scalar):
    """Kernel writing each particle's replica-major, row-major cell key and its own index."""
    vec = wp.types.vector(dim, scalar)
    ivec = wp.types.vector(dim, wp.int32)

    @wp.kernel(enable_backward=False, module="unique")
    def cell_keys(x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), inv_cell: vec,
                  cells: ivec, keys: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32)):
        i = wp.tid()
        p = x[i]
        key = replica[i]
        if wp.static(dim == 3):
            key = key * cells[2] + wp.clamp(int(p[2] * inv_cell[2]), 0, cells[2] - 1)
        key = key * cells[1] + wp.clamp(int(p[1] * inv_cell[1]), 0, cells[1] - 1)
        keys[i] = key * cells[0] + wp.clamp(int(p[0] * inv_cell[0]), 0, cells[0] - 1)
        order[i] = i

    return cell_keys


class CellOrder:
    """The cell order of a batch's particles (module docstring); `permute` applies it.

    Args:
        n_replicas: R.
        cells: (d,) cells of the neighbour grid along each axis of a replica's box.
        inv_cell: (d,) Warp vector, cells per unit length along each axis.
        n_particles: R N.
        dim, scalar: spatial dimension and Warp float type of the positions.
        device: Warp device.
    """

    def __init__(self, n_replicas: int, cells, inv_cell, n_particles: int, dim: int, scalar,
                 device):
        cells = np.asarray(cells, dtype=int)
        if n_replicas * int(np.prod(cells)) > _INT32_KEYS:
            raise ValueError(f"cell order: {n_replicas} replicas x {int(np.prod(cells))} cells "
                             "overflow its 32-bit cell key")
        self.n, self.device = int(n_particles), device
        self._kernel = cell_key_kernel(dim, scalar)
        self._cells = wp.types.vector(dim, wp.int32)(*cells.tolist())
        self._inv_cell = inv_cell
        # the radix sort's scratch is each array's second half; after `sort` the first n
        # entries of ``keys`` are the sorted cell keys, of ``order`` the particles in that order
        self.keys = wp.zeros(2 * self.n, dtype=wp.int32, device=device)
        self.order = wp.zeros(2 * self.n, dtype=wp.int32, device=device)

    def sort(self, x: wp.array, replica: wp.array) -> wp.array:
        """The storage order by cell of the positions ``x`` ((R N,) vec): a (2 R N,) int32
        array whose first R N entries are the particles' current indices in cell order."""
        wp.launch(self._kernel, self.n, inputs=[x, replica, self._inv_cell, self._cells,
                                               self.keys, self.order], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.order, self.n)
        return self.order


def permute(order: wp.array, arrays: list[wp.array], scratch: dict) -> None:
    """a <- a[order] for each of ``arrays`` (same length n, the first n entries of ``order``),
    in place, so that captured graphs keep reading the same memory; ``scratch`` keeps one
    buffer per (dtype, shape) between calls."""
    for a in arrays:
        key = (a.dtype, a.shape)
        if key not in scratch:
            scratch[key] = wp.empty_like(a)
        tmp = scratch[key]
        wp.launch(_gather, a.shape[0], inputs=[a, order, tmp], device=a.device)
        wp.copy(a, tmp)
