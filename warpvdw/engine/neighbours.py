"""One `wp.HashGrid` for a whole batch of periodic replicas.

Particles are hashed in *grid coordinates*: each periodic axis of length L_a is cut into
n_a = floor(L_a / r_max) cells of width L_a / n_a >= r_max, and a particle's grid coordinate is
x_a / (L_a / n_a), so the grid's cell width is 1 and its dimension along a is n_a. Hash cells
wrap modulo the grid dimensions, so a query near one face visits the cells at the opposite face:
the grid finds periodic neighbours and the pair kernels apply the minimum image. A query never
visits a cell twice (Warp caps the range at one pass per axis), so no pair is counted twice as
long as every box length is at least 2 r_max.

Replicas are kept apart in one of two ways:
- ``"groups"`` (any dimension): the replica index is the grid's group id (Warp >= 1.16) and each
  query passes its replica, so it only visits that replica's points;
- ``"zplanes"`` (2D only): replica r sits on grid z-plane 2r + 1/2 of a grid with 2R z cells, so
  a query of radius <= 1 cell never reaches a neighbouring replica's plane.
"""


import functools

import numpy as np
import warp as wp

NEIGHBOUR_MODES = ("groups", "zplanes")


@functools.lru_cache(maxsize=None)
def periodic_functions(dim: int, scalar):
    """Warp functions of the periodic box: ``min_image(d, box)`` (each component reduced to
    [-L/2, L/2]) and ``wrap(x, box)`` (each component into [0, L))."""
    vec = wp.types.vector(dim, scalar)

    @wp.func
    def min_image(d: vec, box: vec) -> vec:
        for a in range(wp.static(dim)):
            d[a] = d[a] - box[a] * wp.round(d[a] / box[a])
        return d

    @wp.func
    def wrap(p: vec, box: vec) -> vec:
        for a in range(wp.static(dim)):
            p[a] = p[a] - box[a] * wp.floor(p[a] / box[a])
        return p

    return min_image, wrap


@functools.lru_cache(maxsize=None)
def query_function(mode: str):
    """Warp function ``neighbours(grid, point, radius, replica)``: the hash-grid query of one
    particle's candidates in ``mode`` (`NEIGHBOUR_MODES`; the replica is the group id in
    "groups" and unused in "zplanes"), iterated as ``for j in neighbours(...)``."""
    grouped = mode == "groups"

    @wp.func
    def neighbours(grid: wp.uint64, point: wp.vec3, radius: float, r: int):
        if wp.static(grouped):
            return wp.hash_grid_query(grid, point, radius, r)
        return wp.hash_grid_query(grid, point, radius)

    return neighbours


@functools.lru_cache(maxsize=None)
def _grid_coordinate_kernel(dim: int, scalar, zplanes: bool):
    vec = wp.types.vector(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def to_grid(x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), inv_cell: vec,
                points: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        p = x[i]
        gx = float(p[0] * inv_cell[0])
        gy = float(p[1] * inv_cell[1])
        gz = float(0.0)
        if wp.static(dim == 3):
            gz = float(p[2] * inv_cell[2])
        if wp.static(zplanes):
            gz = float(2 * replica[i]) + 0.5
        points[i] = wp.vec3(gx, gy, gz)

    return to_grid


class NeighbourGrid:
    """Hash grid over all particles of a batch.

    Args:
        n_replicas: number of replicas R.
        box: (d,) periodic box lengths shared by the replicas.
        max_radius: largest support radius any pair kernel queries.
        n_particles: total particle count (all replicas).
        dim, scalar: spatial dimension and Warp float type of the positions.
        mode: ``"groups"`` or ``"zplanes"`` (2D only), see the module docstring.
        device: Warp device.
    """

    def __init__(self, n_replicas: int, box, max_radius: float, n_particles: int, dim: int, scalar,
                 mode: str = "groups", device: str = "cpu"):
        box = np.asarray(box, dtype=float)
        if mode not in NEIGHBOUR_MODES:
            raise ValueError(f"neighbour_mode: got {mode!r}; allowed: {NEIGHBOUR_MODES}")
        if mode == "zplanes" and dim != 2:
            raise ValueError("neighbour_mode: 'zplanes' stacks 2D replicas; use 'groups' in 3D")
        if box.shape != (dim,):
            raise ValueError(f"box: expected {dim} lengths, got shape {box.shape}")
        if np.any(box < 2.0 * max_radius):
            raise ValueError(
                f"box: every length must be >= 2 x the largest support radius ({2 * max_radius:g}); "
                f"got {box.tolist()}")
        self.dim = dim
        self.mode = mode
        self.device = device
        self.max_radius = float(max_radius)
        self.cells = np.maximum(1, np.floor(box / max_radius + 1e-9)).astype(int)
        self.cell_width = box / self.cells
        self.inv_cell = wp.types.vector(dim, scalar)(*(1.0 / self.cell_width))
        if mode == "zplanes":
            dims = (int(self.cells[0]), int(self.cells[1]), 2 * n_replicas)
        elif dim == 2:
            dims = (int(self.cells[0]), int(self.cells[1]), 1)
        else:
            dims = tuple(int(c) for c in self.cells)
        self.grid_dims = dims
        self.grid = wp.HashGrid(*dims, device=device)
        self.grid.reserve(n_particles, with_groups=(mode == "groups"))
        self.points = wp.zeros(n_particles, dtype=wp.vec3, device=device)
        self._to_grid = _grid_coordinate_kernel(dim, scalar, mode == "zplanes")

    def query_radius(self, radius: float) -> float:
        """A physical radius in grid units (conservative along the axis with the finest cells)."""
        return float(radius / self.cell_width.min()) * (1.0 + 1e-6)

    def build(self, x: wp.array, replica: wp.array) -> None:
        """Hash the positions ``x`` ((N,) vec) of replicas ``replica`` ((N,) int32)."""
        wp.launch(self._to_grid, dim=x.shape[0], inputs=[x, replica, self.inv_cell, self.points],
                  device=self.device)
        self.grid.build(self.points, 1.0, groups=replica if self.mode == "groups" else None)

    @property
    def id(self):
        return self.grid.id


@functools.lru_cache(maxsize=None)
def _pair_kernels(dim: int, scalar, grouped: bool):
    vec = wp.types.vector(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def pairs(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float, x: wp.array(dtype=vec),
              replica: wp.array(dtype=wp.int32), box: vec, radius: scalar, count_only: int,
              offsets: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32),
              neighbours: wp.array(dtype=wp.int32)):
        i = wp.tid()
        r = replica[i]
        if wp.static(grouped):
            query = wp.hash_grid_query(grid, points[i], qr, r)
        else:
            query = wp.hash_grid_query(grid, points[i], qr)
        c = int(0)
        for j in query:
            if j != i:
                d = min_image(x[i] - x[j], box)
                if wp.dot(d, d) < radius * radius:
                    if count_only == 0:
                        neighbours[offsets[i] + c] = j
                    c += 1
        counts[i] = c

    return pairs


def find_pairs(grid: NeighbourGrid, x: wp.array, replica: wp.array, box, radius: float) -> np.ndarray:
    """All ordered pairs (i, j), i != j, of the same replica closer than ``radius`` (minimum
    image), found through the hash grid; returns a (P, 2) int array sorted by (i, j). For tests,
    diagnostics and neighbour-count statistics."""
    if radius > grid.max_radius:
        raise ValueError(f"radius {radius} exceeds the grid's max_radius {grid.max_radius}")
    n = x.shape[0]
    scalar = x.dtype._wp_scalar_type_
    kernel = _pair_kernels(grid.dim, scalar, grid.mode == "groups")
    grid.build(x, replica)
    box_vec = wp.types.vector(grid.dim, scalar)(*np.asarray(box, dtype=float))
    counts = wp.zeros(n, dtype=wp.int32, device=grid.device)
    offsets = wp.zeros(n, dtype=wp.int32, device=grid.device)
    dummy = wp.zeros(1, dtype=wp.int32, device=grid.device)
    qr = grid.query_radius(radius)
    args = [grid.id, grid.points, qr, x, replica, box_vec, scalar(radius)]
    wp.launch(kernel, dim=n, inputs=[*args, 1, offsets, counts, dummy], device=grid.device)
    c = counts.numpy()
    off = np.concatenate([[0], np.cumsum(c)[:-1]]).astype(np.int32)
    offsets.assign(off)
    neighbours = wp.zeros(max(1, int(c.sum())), dtype=wp.int32, device=grid.device)
    wp.launch(kernel, dim=n, inputs=[*args, 0, offsets, counts, neighbours], device=grid.device)
    j = neighbours.numpy()[: int(c.sum())]
    i = np.repeat(np.arange(n), c)
    out = np.stack([i, j], axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))]
