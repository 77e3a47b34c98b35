"""Would cells of width H/2 pay? A measurement before any engine change (issue 16).

The engine's 2D neighbour search was then Warp's HashGrid in "zplanes" mode with cells one
support H wide (since 2026-12-22 the default is the cell list measured here): a query visits
3 x 3 cells, 9 H^2 of area for pi H^2 of neighbours. Warp's query box is the same radius along
every axis, so with cells H/2 wide it would also visit 5 z-cells of which
one holds the replica's plane (125 cells for 25): H/2 cells need a cell list of our own. This
script times a density-like pass (rho within h, rhobar within H, the Lucy kernel) on the bench
state (`warpvdw.studies.bench.build_batch`, cohesion set) over

- the engine's HashGrid (zplanes, 3 x 3 cells of H), grid build included, against
- the same HashGrid over cells H/2 wide (replica planes 3 cells apart: 25 occupied and 100
  empty cells a query), against
- the engine's ``cells`` neighbour mode (`warpvdw.engine.neighbours`: 5 x 5 cells of H/2
  through the query cursor every pass shares), against
- a hand-written per-replica 2D cell list (the engine's cell sort, `warpvdw.engine.cell_order`,
  over cells H / k wide, cell starts, a (2k + 1)^2 stencil of cells),
  sort included, for k = 1, 2, 3,

and, to see what storing the particles in cell order would buy, the HashGrid pass with the
particles stored in cell order (replica-major, then cell by cell) instead of the bench's order
(its lattice points are shuffled, so neighbours are scattered in memory as in a fluid that has
flowed for a long time). Each replica's positions are shifted by its own offset, so a search
that strays into another replica's cells changes the sums. It checks that every variant gives
the same sums (to float32 rounding) and prints one line each:

    python benchmarks/gpu/cell_width.py --device cuda --shape 256x4096 --mean-density 0.6 9.2

(--mean-density 0.6 is the bench state, ~47 neighbours within H; 9.2 gives the ~720 neighbours
of the production slab at m = 0.25, h = 3, H = 6.)
"""

import argparse
import sys
import time

import numpy as np
import warp as wp

from warpvdw.engine.cell_order import CellOrder
from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbours import (
    NeighbourGrid,
    cell_starts,
    periodic_functions,
    search_functions,
)
from warpvdw.studies.bench import build_batch, parse_shape

vec = wp.vec2
min_image, _ = periodic_functions(2, wp.float32)
lucy_w, _ = lucy(2, wp.float32)


@wp.func
def density_pair(xi: vec, xj: vec, box: vec, h: float, H: float, s: float, t: float):
    d = min_image(xi - xj, box)
    rr = wp.dot(d, d)
    if rr < H * H:
        dist = wp.sqrt(rr)
        t += lucy_w(dist, H)
        if rr < h * h:
            s += lucy_w(dist, h)
    return s, t


@wp.kernel
def density_hash_grid(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float,
                      x: wp.array(dtype=vec), box: vec, h: float, H: float,
                      rho: wp.array(dtype=float), rhobar: wp.array(dtype=float)):
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    s = float(0.0)
    t = float(0.0)
    for j in wp.hash_grid_query(grid, points[i], qr):
        s, t = density_pair(xi, x[j], box, h, H, s, t)
    rho[i] = s
    rhobar[i] = t


cells_search = search_functions("cells")


@wp.kernel(enable_backward=False)
def density_engine_cells(grid: cells_search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                         x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), box: vec,
                         h: float, H: float, rho: wp.array(dtype=float),
                         rhobar: wp.array(dtype=float)):
    tid = wp.tid()
    i = cells_search.point_id(grid, tid)
    xi = x[i]
    s = float(0.0)
    t = float(0.0)
    query = cells_search.begin(grid, points[i], qr, replica[i])
    j = int(0)
    while cells_search.advance(grid, query, j):
        s, t = density_pair(xi, x[j], box, h, H, s, t)
    rho[i] = s
    rhobar[i] = t


@wp.kernel
def density_cell_list(order: wp.array(dtype=wp.int32), start: wp.array(dtype=wp.int32),
                      x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), inv_width: vec,
                      nx: int, ny: int, k: int, sx: int, sy: int, box: vec, h: float, H: float,
                      rho: wp.array(dtype=float), rhobar: wp.array(dtype=float)):
    tid = wp.tid()
    i = order[tid]
    xi = x[i]
    cx = wp.min(int(xi[0] * inv_width[0]), nx - 1)
    cy = wp.min(int(xi[1] * inv_width[1]), ny - 1)
    base = replica[i] * nx * ny
    s = float(0.0)
    t = float(0.0)
    for oy in range(sy):
        row = base + ((cy - k + oy + ny) % ny) * nx
        for ox in range(sx):
            c = row + (cx - k + ox + nx) % nx
            for p in range(start[c], start[c + 1]):
                s, t = density_pair(xi, x[order[p]], box, h, H, s, t)
    rho[i] = s
    rhobar[i] = t


@wp.kernel
def plane_points(x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32), inv_width: vec,
                 spacing: int, points: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    points[i] = wp.vec3(x[i][0] * inv_width[0], x[i][1] * inv_width[1],
                        float(spacing * replica[i]) + 0.5)


def cell_grid(batch, k: int):
    """(nx, ny, inv_width): the cells of a replica, at least H / k wide along each axis."""
    cells = np.floor(batch.box / (batch.physics.H / k) + 1e-9).astype(int)
    return int(cells[0]), int(cells[1]), vec(*(cells / batch.box))


def cell_sorter(batch, k: int) -> CellOrder:
    """The engine's cell sort (`warpvdw.engine.cell_order`: replica-major, row-major keys) over
    the cells of `cell_grid` (``keys`` and ``order`` hold the sorted keys and indices)."""
    nx, ny, inv_width = cell_grid(batch, k)
    return CellOrder(batch.n_replicas, (nx, ny), inv_width, batch.n_total, 2, wp.float32,
                     batch.device)


def cell_order(batch) -> np.ndarray:
    """(n,) storage order by replica, then cell (cells H wide, row-major)."""
    return cell_sorter(batch, 1).sort(batch.x, batch.replica).numpy()[:batch.n_total].copy()


def shift_replicas(batch) -> None:
    """Move replica r by r x (0.37, 0.61) of the box (periodically): the bench builds every
    replica from the same positions, which would hide a search across replicas."""
    R, N = batch.n_replicas, batch.n_per_replica
    x = batch.x.numpy().reshape(R, N, 2).astype(float)
    x += np.arange(R)[:, None, None] * np.array([0.37, 0.61]) * batch.box
    batch.set_state(positions=x)


def variants(batch):
    """name -> (callable running one build + pass, output arrays in the batch's order)."""
    dev, n, p = batch.device, batch.n_total, batch.physics
    h, H = float(p.h), float(p.H)
    out = {}
    qr = batch.grid.query_radius(H)
    orders = {"bench": None, "cell": cell_order(batch)}
    for label, perm in orders.items():
        x, replica = batch.x, batch.replica
        if perm is not None:
            x = wp.array(x.numpy()[perm], dtype=vec, device=dev)
            replica = wp.array(replica.numpy()[perm], dtype=wp.int32, device=dev)
        rho, rhobar = wp.zeros(n, dtype=float, device=dev), wp.zeros(n, dtype=float, device=dev)

        def hash_grid(x=x, replica=replica, rho=rho, rhobar=rhobar):
            batch.grid.build(x, replica)
            wp.launch(density_hash_grid, n, inputs=[batch.grid.id, batch.grid.points, qr, x,
                                                    batch.box_vec, h, H, rho, rhobar], device=dev)
        out[f"HashGrid 3x3 of H, {label} order"] = (hash_grid, rho, rhobar, perm)
    # HashGrid with cells H/2 wide: its query box is as deep in z as it is wide, so the replicas'
    # planes are 3 cells apart (a query of 2 cells never reaches the next one) and every query
    # visits 5 z-cells of which 4 are empty
    nx, ny, inv_width = cell_grid(batch, 2)
    half_grid = wp.HashGrid(nx, ny, 3 * batch.n_replicas, device=dev)
    half_points = wp.zeros(n, dtype=wp.vec3, device=dev)
    qr_half = float(H * max(inv_width[0], inv_width[1])) * (1.0 + 1e-6)
    rho_half, rhobar_half = wp.zeros_like(rho), wp.zeros_like(rho)

    def hash_grid_half(inv_width=inv_width):
        wp.launch(plane_points, n, inputs=[batch.x, batch.replica, inv_width, 3, half_points],
                  device=dev)
        half_grid.build(half_points, 1.0)
        wp.launch(density_hash_grid, n, inputs=[half_grid.id, half_points, qr_half, batch.x,
                                                batch.box_vec, h, H, rho_half, rhobar_half],
                  device=dev)
    out["HashGrid 5x5x5 of H/2, bench order"] = (hash_grid_half, rho_half, rhobar_half, None)
    # the engine's "cells" mode (warpvdw.engine.neighbours), 5 x 5 cells of H/2, its query a
    # cursor (begin / advance) that every pass shares
    cells = NeighbourGrid(batch.n_replicas, batch.box, H, n, 2, wp.float32, mode="cells",
                          device=dev)
    qr_cells = cells.query_radius(H)
    rho_cells, rhobar_cells = wp.zeros_like(rho), wp.zeros_like(rho)

    def engine_cells():
        cells.build(batch.x, batch.replica)
        wp.launch(density_engine_cells, n, inputs=[cells.id, cells.points, qr_cells, batch.x,
                                                   batch.replica, batch.box_vec, h, H, rho_cells,
                                                   rhobar_cells], device=dev)
    out["engine cells mode, 5x5 of H/2"] = (engine_cells, rho_cells, rhobar_cells, None)
    for k in (1, 2, 3):
        nx, ny, inv_width = cell_grid(batch, k)
        n_cells = batch.n_replicas * nx * ny
        sx, sy = min(2 * k + 1, nx), min(2 * k + 1, ny)
        sorter = cell_sorter(batch, k)
        start = wp.zeros(n_cells + 1, dtype=wp.int32, device=dev)
        rho_k, rhobar_k = wp.zeros_like(rho), wp.zeros_like(rho)

        def cell_list(k=k, nx=nx, ny=ny, n_cells=n_cells, inv_width=inv_width, sx=sx, sy=sy,
                      sorter=sorter, start=start, rho_k=rho_k, rhobar_k=rhobar_k):
            order = sorter.sort(batch.x, batch.replica)
            wp.launch(cell_starts, n, inputs=[sorter.keys, n, n_cells, start], device=dev)
            wp.launch(density_cell_list, n,
                      inputs=[order, start, batch.x, batch.replica, inv_width, nx, ny, k, sx, sy,
                              batch.box_vec, h, H, rho_k, rhobar_k], device=dev)
        out[f"cell list {sx}x{sy} of H/{k}, bench order"] = (cell_list, rho_k, rhobar_k, None)
    return out


def seconds(fn, repeats: int, device) -> float:
    fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / repeats


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    parser.add_argument("--shape", default="4x4096", help="replicas x particles (default 4x4096)")
    parser.add_argument("--mean-density", type=float, nargs="+", default=[0.6],
                        help="particles per unit area of the bench state (default 0.6)")
    parser.add_argument("--repeats", type=int, default=20, help="timed passes (default 20)")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    R, N = parse_shape(args.shape)
    print("command: python benchmarks/gpu/cell_width.py " + " ".join(sys.argv[1:]))
    print(f"device:  {args.device} ({wp.get_device(args.device).name}), warp {wp.__version__}, float32")
    for density in args.mean_density:
        # particles of mass <= 1 at a mass density <= 1: a valid state at any number density
        mass = min(1.0, 1.0 / density)
        batch = build_batch(R, N, "cohesion", "verlet", "float32", args.device,
                            mean_density=density * mass, mass=mass)
        shift_replicas(batch)
        nbrs = np.pi * batch.physics.H ** 2 * density
        print(f"{R} x {N}, mean density {density:g} (~{nbrs:.0f} neighbours within H):")
        runs = variants(batch)
        base = None
        for name, (fn, rho, rhobar, perm) in runs.items():
            ms = seconds(fn, args.repeats, args.device) * 1e3
            sums = [rho.numpy(), rhobar.numpy()]
            if perm is not None:       # back to the batch's order
                sums = [np.empty_like(a) for a in sums]
                sums[0][perm], sums[1][perm] = rho.numpy(), rhobar.numpy()
            if base is None:
                base, ref = ms, [a.copy() for a in sums]
            diff = max(np.abs(sums[0] - ref[0]).max() / ref[0].max(),
                       np.abs(sums[1] - ref[1]).max() / ref[1].max())
            print(f"  {name:36s} {ms:9.3f} ms  {base / ms:5.2f}x  max rel. diff {diff:.1e}")
            if diff > 1e-5:
                print("  MISMATCH: the variants do not give the same sums", file=sys.stderr)
                return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
