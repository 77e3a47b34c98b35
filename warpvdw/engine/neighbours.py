"""The neighbour search of a whole batch of periodic replicas: one grid over all particles.

Particles are placed in *grid coordinates*: each periodic axis of length L_a is cut into n_a
cells of width L_a / n_a, and a particle's grid coordinate is x_a / (L_a / n_a), so a cell is
1 wide and the grid is n_a cells long along a. Cells wrap modulo the grid's dimensions, so a
query near one face visits the cells at the opposite face: the grid finds periodic neighbours
and the pair kernels apply the minimum image. A query visits the cells that its box
[p - radius, p + radius] touches along each axis, never a cell twice (the range is capped at
one pass per axis), so no pair is counted twice as long as every box length is at least
2 r_max.

The modes (`NEIGHBOUR_MODES`):
- ``"groups"`` (any dimension): Warp's `wp.HashGrid`, cells r_max wide (3^d a query); the
  replica index is the grid's group id (Warp >= 1.16) and each query passes its replica, so it
  only visits that replica's points (a binary search of each cell's points for the group);
- ``"zplanes"`` (2D only): the HashGrid, cells r_max wide; replica r sits on grid z-plane
  2r + 1/2 of a grid with 2R z cells, so a query of radius <= 1 cell never reaches a
  neighbouring replica's plane;
- ``"cells"`` (any dimension): a cell list of this module, cells r_max / 2 wide
  (`CELLS_PER_SUPPORT`): the particles are sorted by (replica, cell) with a radix sort and each
  cell's range found by `cell_starts`, and a query visits 5^d cells of its own replica, 6.25 r^2
  of area in 2D for the 9 r^2 of 3 x 3 cells r wide (about 30 % fewer candidates, 42 % in 3D),
  reading each row of them as one contiguous range (the default, `DEFAULT_MODE`);
  Warp's HashGrid cannot do this for a batch: its query box is as deep in the replica axis as
  it is wide (`benchmarks/gpu/cell_width.py`).

The kernels are written once for every mode through `search_functions`: the grid argument's
type, the particle of a thread, and a query iterated as ``while advance(grid, query, j)``.
"""


import functools
from types import SimpleNamespace

import numpy as np
import warp as wp

from warpvdw.engine.cell_order import CellOrder

NEIGHBOUR_MODES = ("groups", "zplanes", "cells")
#: In the ``cells`` mode, cells per largest support radius along each axis.
CELLS_PER_SUPPORT = 2


#: The mode ``"auto"`` stands for: the cell list, faster than Warp's HashGrid on a CPU core and
#: on an H100 in 2D (1.16x ``zplanes`` for the full set at 256 x 4096, 1.36x for cohesion
#: alone) and in 3D (1.66x and 2.79x ``groups`` at 64 x 4096; BENCHMARKS.md).
DEFAULT_MODE = "cells"


@functools.lru_cache(maxsize=None)
def periodic_functions(dim: int, scalar):
    """Warp functions of the periodic box: ``min_image(d, box)`` (each component reduced to
    [-L/2, L/2]) and ``wrap(x, box)`` (each component into [0, L))."""
    vec = wp.types.vector(dim, scalar)
    one = scalar(1.0)

    @wp.func
    def min_image(d: vec, box: vec) -> vec:
        # times the reciprocal, not over the length: inlined in a pair loop, the reciprocal
        # is loop-invariant and leaves the loop, a division per candidate would not
        for a in range(wp.static(dim)):
            d[a] = d[a] - box[a] * wp.round(d[a] * (one / box[a]))
        return d

    @wp.func
    def wrap(p: vec, box: vec) -> vec:
        for a in range(wp.static(dim)):
            p[a] = p[a] - box[a] * wp.floor(p[a] / box[a])
        return p

    return min_image, wrap


@wp.struct
class CellList:
    """The ``cells`` mode's grid as the kernels see it: ``order`` ((2 n,) int32; its first n
    entries are the particles sorted by replica-major, row-major cell, the rest is the radix
    sort's scratch), ``start`` ((R C + 1,) int32: cell c's particles are order[start[c]:
    start[c + 1]]), the cells ``nx``, ``ny``, ``nz`` of one replica (nz = 1 in 2D)."""
    order: wp.array(dtype=wp.int32)
    start: wp.array(dtype=wp.int32)
    nx: int
    ny: int
    nz: int


@wp.struct
class CellQuery:
    """A query's position in the ``cells`` mode. Its cell box is [x0, x1] x [y0, y1] x
    [z0, z1] (unwrapped cell coordinates; z0 is where z started) in the replica whose cells
    start at ``base``; (y, z) is the current row. Cells are numbered
    row-major, so the cells x0..x1 of one row (y, z) hold one contiguous range of the sorted
    particles, two where the row wraps around the periodic boundary: the current row's
    candidates are [p, end) then [p2, end2)."""
    x0: int
    x1: int
    y0: int
    y1: int
    z1: int
    y: int
    z: int
    base: int
    p: int
    end: int
    p2: int
    end2: int


@wp.func
def _wrap_cell(c: int, n: int) -> int:
    w = c % n
    if w < 0:
        w += n
    return w


@wp.func
def _last_cell(first: int, last: int, n: int) -> int:
    # one pass per axis at most, as Warp's HashGrid: no cell is visited twice
    if last - first >= n:
        return first + n - 1
    return last


@wp.func
def _enter_row(grid: CellList, q: wp.ref[CellQuery]):
    """Set the candidate ranges of row (q.y, q.z): cells x0..x1, wrapped."""
    row = q.base + (_wrap_cell(q.z, grid.nz) * grid.ny + _wrap_cell(q.y, grid.ny)) * grid.nx
    a = _wrap_cell(q.x0, grid.nx)
    b = _wrap_cell(q.x1, grid.nx)
    q.p2 = 0
    q.end2 = 0
    if q.x1 - q.x0 + 1 >= grid.nx:      # the whole row, from cell a on
        b = a + grid.nx - 1
    if b < grid.nx:
        if a <= b:
            q.p = grid.start[row + a]
            q.end = grid.start[row + b + 1]
            return
        b = b + grid.nx     # wraps: a..nx-1, then 0..b
    q.p = grid.start[row + a]
    q.end = grid.start[row + grid.nx]
    q.p2 = grid.start[row]
    q.end2 = grid.start[row + b - grid.nx + 1]


@wp.func
def cells_point_id(grid: CellList, tid: int) -> int:
    """The particle of thread ``tid``: threads run in cell order."""
    return grid.order[tid]


@wp.func
def cells_begin(grid: CellList, point: wp.vec3, radius: float, r: int) -> CellQuery:
    """The query of the cells that the box [point - radius, point + radius] (grid
    coordinates) touches in replica r."""
    q = CellQuery()
    q.x0 = int(wp.floor(point[0] - radius))
    q.y0 = int(wp.floor(point[1] - radius))
    q.z = int(wp.floor(point[2] - radius))
    q.x1 = _last_cell(q.x0, int(wp.floor(point[0] + radius)), grid.nx)
    q.y1 = _last_cell(q.y0, int(wp.floor(point[1] + radius)), grid.ny)
    q.z1 = _last_cell(q.z, int(wp.floor(point[2] + radius)), grid.nz)
    q.y = q.y0
    q.base = r * grid.nx * grid.ny * grid.nz
    _enter_row(grid, q)
    return q


@wp.func
def cells_advance(grid: CellList, q: wp.ref[CellQuery], j: wp.ref[int]) -> bool:
    """Next candidate: writes it to j and returns True, or False when the query is done."""
    while q.p >= q.end:
        if q.p2 < q.end2:       # the wrapped part of this row
            q.p = q.p2
            q.end = q.end2
            q.end2 = q.p2
        else:
            q.y += 1
            if q.y > q.y1:
                q.y = q.y0
                q.z += 1
                if q.z > q.z1:
                    return False
            _enter_row(grid, q)
    j = grid.order[q.p]  # noqa: F841 (j is a wp.ref: this writes the caller's variable)
    q.p += 1
    return True


@wp.func
def hash_point_id(grid: wp.uint64, tid: int) -> int:
    """The particle of thread ``tid``: threads run in the hash grid's cell order."""
    return wp.hash_grid_point_id(grid, tid)


# Warp's builtin advances its query in place; a @wp.func would advance a copy of it
@wp.func_native("return wp::hash_grid_query_next(query, j);")
def hash_advance(grid: wp.uint64, query: wp.ref[wp.HashGridQuery], j: wp.ref[int]) -> bool:
    """Next candidate of a hash-grid query: writes it to j, or returns False when done."""
    ...


@functools.lru_cache(maxsize=None)
def search_functions(mode: str) -> SimpleNamespace:
    """The neighbour search of ``mode`` (`NEIGHBOUR_MODES`) for a kernel: ``grid_t`` (the type
    of the kernel's ``grid`` argument, `NeighbourGrid.id`), ``point_id(grid, tid)`` (the
    particle of thread tid), ``begin(grid, point, radius, replica)`` (a query of one
    particle's candidates; ``point`` in grid coordinates, `NeighbourGrid.points`) and
    ``advance(grid, query, j)``. A kernel visits the candidates j of particle i as

        query = begin(grid, points[i], qr, r)
        j = int(0)
        while advance(grid, query, j):
            ...

    (the candidates include i itself and particles up to a cell beyond the radius)."""
    if mode not in NEIGHBOUR_MODES:
        raise ValueError(f"neighbour_mode: got {mode!r}; allowed: {NEIGHBOUR_MODES}")
    if mode == "cells":
        return SimpleNamespace(grid_t=CellList, point_id=cells_point_id, begin=cells_begin,
                               advance=cells_advance)
    grouped = mode == "groups"

    @wp.func
    def begin(grid: wp.uint64, point: wp.vec3, radius: float, r: int):
        if wp.static(grouped):
            return wp.hash_grid_query(grid, point, radius, r)
        return wp.hash_grid_query(grid, point, radius)

    return SimpleNamespace(grid_t=wp.uint64, point_id=hash_point_id, begin=begin,
                           advance=hash_advance)


@wp.kernel(enable_backward=False)
def _cell_keys(points: wp.array(dtype=wp.vec3), replica: wp.array(dtype=wp.int32), nx: int,
               ny: int, nz: int, keys: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32)):
    # the cell of a point as a query computes it (floor, then wrap), from the same float32 point
    i = wp.tid()
    p = points[i]
    c = (_wrap_cell(int(wp.floor(p[2])), nz) * ny + _wrap_cell(int(wp.floor(p[1])), ny)) * nx \
        + _wrap_cell(int(wp.floor(p[0])), nx)
    keys[i] = replica[i] * nx * ny * nz + c
    order[i] = i


@wp.kernel(enable_backward=False)
def cell_starts(keys: wp.array(dtype=wp.int32), n: int, n_cells: int,
                start: wp.array(dtype=wp.int32)):
    """From the sorted keys ``keys[:n]`` (cell indices), ``start`` ((n_cells + 1,)): cell c's
    entries are [start[c], start[c + 1]), empty cells included. One thread per entry."""
    p = wp.tid()
    key = keys[p]
    previous = int(-1)
    if p > 0:
        previous = keys[p - 1]
    for c in range(previous + 1, key + 1):
        start[c] = p
    if p == n - 1:
        for c in range(key + 1, n_cells + 1):
            start[c] = n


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
    """The neighbour grid over all particles of a batch (module docstring).

    Args:
        n_replicas: number of replicas R.
        box: (d,) periodic box lengths shared by the replicas.
        max_radius: largest support radius any pair kernel queries.
        n_particles: total particle count (all replicas).
        dim, scalar: spatial dimension and Warp float type of the positions.
        mode: one of `NEIGHBOUR_MODES` (``"zplanes"`` 2D only), see the module docstring.
        device: Warp device.

    Attributes:
        cells: (d,) cells along each axis of a replica; cell_width: (d,) their widths.
        points: (n,) vec3 float32, the particles' grid coordinates at the last `build`.
        id: what the kernels take as ``grid`` (`search_functions`).
    """

    def __init__(self, n_replicas: int, box, max_radius: float, n_particles: int, dim: int, scalar,
                 mode: str = "groups", device: str = "cpu"):
        box = np.asarray(box, dtype=float)
        if mode not in NEIGHBOUR_MODES:
            raise ValueError(f"neighbour_mode: got {mode!r}; allowed: {NEIGHBOUR_MODES}")
        if mode == "zplanes" and dim != 2:
            raise ValueError("neighbour_mode: 'zplanes' stacks 2D replicas; use 'groups' or "
                             "'cells' in 3D")
        if box.shape != (dim,):
            raise ValueError(f"box: expected {dim} lengths, got shape {box.shape}")
        if np.any(box < 2.0 * max_radius):
            raise ValueError(
                f"box: every length must be >= 2 x the largest support radius ({2 * max_radius:g}); "
                f"got {box.tolist()}")
        self.dim = dim
        self.mode = mode
        self.device = device
        self.n = int(n_particles)
        self.n_replicas = int(n_replicas)
        self._scalar = scalar
        self._cell_order = None     # the HashGrid modes' storage sort, made at a first use
        self.max_radius = float(max_radius)
        per_support = CELLS_PER_SUPPORT if mode == "cells" else 1
        self.cells = np.maximum(1, np.floor(box * per_support / max_radius + 1e-9)).astype(int)
        self.cell_width = box / self.cells
        self.inv_cell = wp.types.vector(dim, scalar)(*(1.0 / self.cell_width))
        self.points = wp.zeros(n_particles, dtype=wp.vec3, device=device)
        self._to_grid = _grid_coordinate_kernel(dim, scalar, mode == "zplanes")
        if mode == "cells":
            nx, ny, nz = (*(int(c) for c in self.cells), 1)[:3]
            self.n_cells = n_replicas * nx * ny * nz
            if self.n_cells >= 2**31 - 1:
                raise ValueError(f"neighbour_mode 'cells': {n_replicas} replicas x "
                                 f"{nx * ny * nz} cells overflow its 32-bit cell keys")
            self._keys = wp.zeros(2 * self.n, dtype=wp.int32, device=device)
            self.cell_list = CellList()
            self.cell_list.order = wp.zeros(2 * self.n, dtype=wp.int32, device=device)
            self.cell_list.start = wp.zeros(self.n_cells + 1, dtype=wp.int32, device=device)
            self.cell_list.nx, self.cell_list.ny, self.cell_list.nz = nx, ny, nz
            self.grid_dims = (nx, ny, nz)
            return
        if mode == "zplanes":
            dims = (int(self.cells[0]), int(self.cells[1]), 2 * n_replicas)
        elif dim == 2:
            dims = (int(self.cells[0]), int(self.cells[1]), 1)
        else:
            dims = tuple(int(c) for c in self.cells)
        self.grid_dims = dims
        self.grid = wp.HashGrid(*dims, device=device)
        self.grid.reserve(n_particles, with_groups=(mode == "groups"))

    def query_radius(self, radius: float) -> float:
        """A physical radius in grid units (conservative along the axis with the finest cells)."""
        return float(radius / self.cell_width.min()) * (1.0 + 1e-6)

    def build(self, x: wp.array, replica: wp.array) -> None:
        """Grid the positions ``x`` ((N,) vec) of replicas ``replica`` ((N,) int32)."""
        wp.launch(self._to_grid, dim=x.shape[0], inputs=[x, replica, self.inv_cell, self.points],
                  device=self.device)
        if self.mode != "cells":
            self.grid.build(self.points, 1.0, groups=replica if self.mode == "groups" else None)
            return
        cl = self.cell_list
        wp.launch(_cell_keys, dim=self.n, inputs=[self.points, replica, cl.nx, cl.ny, cl.nz,
                                                  self._keys, cl.order], device=self.device)
        wp.utils.radix_sort_pairs(self._keys, cl.order, self.n)
        wp.launch(cell_starts, dim=self.n, inputs=[self._keys, self.n, self.n_cells, cl.start],
                  device=self.device)

    @property
    def id(self):
        return self.cell_list if self.mode == "cells" else self.grid.id

    def cell_order(self, x: wp.array, replica: wp.array) -> wp.array:
        """The storage order of the positions ``x`` by this grid's cells (`warpvdw.engine.
        cell_order`): an int32 array whose first n entries are the particles' current indices
        in cell order. The cell list is that order already (it is built at x); the HashGrid
        modes sort with a `CellOrder` over the grid's cells, made at the first call."""
        if self.mode == "cells":
            self.build(x, replica)
            return self.cell_list.order
        self.prepare_cell_order()
        return self._cell_order.sort(x, replica)

    def prepare_cell_order(self) -> None:
        """Make the `CellOrder` that `cell_order` sorts with in the HashGrid modes now, so that
        its key range is checked at start; nothing for the cell list, which is that order."""
        if self.mode != "cells" and self._cell_order is None:
            self._cell_order = CellOrder(self.n_replicas, self.cells, self.inv_cell, self.n,
                                         self.dim, self._scalar, self.device)


@functools.lru_cache(maxsize=None)
def _pair_kernels(dim: int, scalar, mode: str):
    vec = wp.types.vector(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)

    @wp.kernel(enable_backward=False, module="unique")
    def pairs(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
              x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), box: vec, radius: scalar,
              count_only: int, offsets: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32),
              neighbours: wp.array(dtype=wp.int32)):
        i = wp.tid()
        r = replica[i]
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        c = int(0)
        while search.advance(grid, query, j):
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
    kernel = _pair_kernels(grid.dim, scalar, grid.mode)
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
