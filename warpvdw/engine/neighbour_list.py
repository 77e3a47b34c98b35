"""The neighbour list of one rate evaluation: the density pass filters the hash grid's
candidates once and writes, per particle, the indices of those closer than the force pass's
support (`Physics.force_pass_support`: the largest support, or h when the cohesion is fused
into the density pass); the force pass and the gradient pass of a tensor stress (whose support
is then the largest too) read the list instead of filtering the candidates again.

The grid's cells are one largest support wide, so a query visits 3^d cells (9 in 2D): about
9 / pi = 2.9 candidates per neighbour, and a force pass within h = H / 2 visits 2^d cells for
about 4 / (pi / 4) = 5 candidates per neighbour. Reading the list saves that filter (a gather
of the candidate's position, a minimum image and a distance) in every later pass. The list
holds the candidates in the grid's visiting order, so a pass over it adds the same pair terms
in the same order as a pass over the grid: the rates are bit for bit the same with and
without it. (With the cohesion fused, the force pass's own search visits a sub-range of the
density pass's cells, in the same order, except in a box under 3 cells a side, where Warp wraps
the range: there the same pairs are added in another order.)

Layout (`list_slot`): entry c of the particle visited by thread ``tid`` is ``nbr[c * n + tid]``
(threads follow the grid's cell order, so a warp's reads of entry c are contiguous). A particle with
more neighbours than ``capacity`` has its count (> capacity) recorded and the later passes
search the grid for it, so the capacity sets memory and speed, never the result.
"""

from __future__ import annotations

import math

import warp as wp

from warpvdw.engine.physics import Physics

#: Capacity margin over the neighbours at close packing (rho b = 1, where a replica is frozen):
#: the densest liquid of the phase diagram (T = 0.5) is at 0.85 of it.
CLOSE_PACKING_MARGIN = 1.2
#: Without a co-volume (b = 0): neighbours at this many times the mean number density.
MEAN_DENSITY_MARGIN = 4.0
#: Entries a list may hold: the kernels index it with 32-bit integers (c n + tid).
MAX_ENTRIES = 2**31 - 1


def ball_volume(radius: float, dim: int) -> float:
    """Area (2D) or volume (3D) of a ball of ``radius``."""
    return math.pi * radius**2 if dim == 2 else 4.0 / 3.0 * math.pi * radius**3


def list_capacity(physics: Physics, radius: float, min_mass: float, mean_number_density: float,
                  dim: int) -> int:
    """Entries per particle: CLOSE_PACKING_MARGIN x the particles of mass ``min_mass`` within
    ``radius`` at close packing, number density 1 / (b m) (or, with b = 0, MEAN_DENSITY_MARGIN x
    ``mean_number_density``, particles per unit area or volume)."""
    if physics.b > 0:
        density = CLOSE_PACKING_MARGIN / (physics.b * min_mass)
    else:
        density = MEAN_DENSITY_MARGIN * mean_number_density
    return max(1, math.ceil(density * ball_volume(radius, dim)) + 1)   # + 1: the particle itself


@wp.func
def listed_length(nbr_count: wp.array(dtype=wp.int32), tid: int, capacity: int) -> int:
    """Entries of thread ``tid``'s list, or -1 when they overflowed the capacity (then the pass
    searches the grid for it)."""
    count = nbr_count[tid]
    if count > capacity:
        return -1
    return count


@wp.func
def list_slot(nbr_count: wp.array(dtype=wp.int32), c: int, tid: int) -> int:
    """Index of entry c of thread ``tid``'s list: entry-major, c n + tid, so that a warp's
    accesses to entry c are contiguous."""
    return c * nbr_count.shape[0] + tid


@wp.func
def listed_neighbour(nbr: wp.array(dtype=wp.int32), nbr_count: wp.array(dtype=wp.int32), c: int,
                     tid: int) -> int:
    """Entry c of thread ``tid``'s list."""
    return nbr[list_slot(nbr_count, c, tid)]


class NeighbourList:
    """Device storage of the list for ``n`` particles.

    Attributes:
        capacity: K, entries per particle (at most MAX_ENTRIES / n).
        radius: the list's cut-off (the force pass's support), length.
        neighbours: (K n,) int32 particle indices, entry c of thread tid at c n + tid.
        counts: (n,) int32 neighbours found per thread (may exceed K: then not listed).
    """

    def __init__(self, n: int, capacity: int, radius: float, device):
        # a batch too large for the full capacity gets fewer entries a particle; the particles
        # with more neighbours search the grid (slower, the same result)
        self.capacity = min(int(capacity), MAX_ENTRIES // max(1, n))
        self.radius = float(radius)
        self.neighbours = wp.zeros(self.capacity * n, dtype=wp.int32, device=device)
        self.counts = wp.zeros(n, dtype=wp.int32, device=device)

    def overflowed(self) -> int:
        """How many particles had more neighbours than the capacity at the last density pass
        (a host synchronisation: for diagnostics and tests)."""
        return int((self.counts.numpy() > self.capacity).sum())
