"""Every neighbour search (Warp's hash grid in two modes, the cell list of cells H/2) finds
exactly the minimum-image pairs of a brute-force search."""

import numpy as np
import pytest
import warp as wp
from conftest import load_script

from warpvdw.engine.neighbours import NeighbourGrid, find_pairs, search_functions


def brute_force_pairs(x, box, radius):
    """(P, 2) ordered pairs of one flat (n, d) replica set, per replica block handled by caller."""
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.round(d / box)
    r2 = np.sum(d * d, axis=-1)
    np.fill_diagonal(r2, np.inf)
    i, j = np.nonzero(r2 < radius * radius)
    return np.stack([i, j], axis=1)


def all_brute_force(x, box, radius):
    R, N, _ = x.shape
    pairs = [brute_force_pairs(x[r], box, radius) + r * N for r in range(R)]
    out = np.concatenate(pairs)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def grid_pairs(x, box, radius, mode, max_radius=None, precision=wp.float64):
    R, N, d = x.shape
    vec = wp.types.vector(d, precision)
    xs = wp.array(x.reshape(-1, d), dtype=vec, device="cpu")
    rep = wp.array(np.repeat(np.arange(R, dtype=np.int32), N), dtype=wp.int32, device="cpu")
    grid = NeighbourGrid(R, box, max_radius or radius, R * N, d, precision, mode=mode, device="cpu")
    return find_pairs(grid, xs, rep, box, radius)


@pytest.mark.parametrize("mode", ["groups", "zplanes", "cells"])
@pytest.mark.parametrize("box", [(12.0, 12.0), (23.0, 7.3), (10.0, 10.5), (6.5, 31.0)])
def test_pairs_match_brute_force_2d(mode, box):
    rng = np.random.default_rng(1)
    box = np.array(box)
    x = rng.random((3, 150, 2)) * box
    radius = 3.2
    expected = all_brute_force(x, box, radius)
    found = grid_pairs(x, box, radius, mode)
    assert len(expected) > 500
    np.testing.assert_array_equal(found, expected)


def test_edges_corners_and_shared_coordinates():
    """Particles sitting on faces and corners, and replicas with identical coordinates."""
    rng = np.random.default_rng(2)
    box = np.array([9.0, 9.0])
    special = np.array([[0.0, 0.0], [8.999, 8.999], [0.0, 8.999], [8.999, 0.0], [0.001, 4.5],
                        [8.99, 4.5], [4.5, 0.0], [4.5, 8.999999], [9.0 - 1e-12, 9.0 - 1e-12]])
    one = np.concatenate([special, rng.random((60, 2)) * box])
    x = np.stack([one, one, one])  # three replicas sharing every coordinate
    radius = 3.0
    for mode in ("groups", "zplanes", "cells"):
        found = grid_pairs(x, box, radius, mode)
        np.testing.assert_array_equal(found, all_brute_force(x, box, radius))
    # the corner particles are neighbours of each other across the periodic faces
    found = set(map(tuple, grid_pairs(x, box, radius, "groups")))
    assert (0, 1) in found and (2, 3) in found and (0, 8) in found
    # and never of the copy in another replica
    n = one.shape[0]
    assert not any((i // n) != (j // n) for i, j in found)


@pytest.mark.parametrize("mode", ["groups", "cells"])
def test_pairs_3d_and_smaller_query_radius(mode):
    rng = np.random.default_rng(3)
    box = np.array([8.0, 9.5, 11.0])
    x = rng.random((2, 120, 3)) * box
    for radius, max_radius in ((2.1, 3.9), (3.9, 3.9)):
        found = grid_pairs(x, box, radius, mode, max_radius=max_radius)
        np.testing.assert_array_equal(found, all_brute_force(x, box, radius))


def test_cells_mode_visits_5_by_5_cells_of_half_the_support():
    """The cell list's cells are H/2 wide, so a query of radius H visits 5 x 5 of them: the
    candidates are the particles of those cells (checked by counting them, with a box where
    the stencil fits 6 times along x, so it is not the whole row)."""
    from warpvdw.engine.neighbours import CELLS_PER_SUPPORT

    rng = np.random.default_rng(5)
    box, H = np.array([30.0, 12.5]), 2.5
    grid = NeighbourGrid(1, box, H, 400, 2, wp.float64, mode="cells", device="cpu")
    assert CELLS_PER_SUPPORT == 2 and grid.cells.tolist() == [24, 10]
    x = rng.random((400, 2)) * box
    xs = wp.array(x, dtype=wp.vec2d, device="cpu")
    grid.build(xs, wp.zeros(400, dtype=wp.int32, device="cpu"))
    cell = np.floor(x / grid.cell_width).astype(int)
    start = grid.cell_list.start.numpy()
    order = grid.cell_list.order.numpy()[:400]
    for c in range(24 * 10):        # each cell's range holds exactly its particles
        members = set(order[start[c]:start[c + 1]])
        assert members == set(np.nonzero(cell[:, 1] * 24 + cell[:, 0] == c)[0])
    counts = wp.zeros(400, dtype=wp.int32, device="cpu")
    wp.launch(_count_candidates, 400, inputs=[grid.id, grid.points, grid.query_radius(H), counts],
              device="cpu")
    got = counts.numpy()
    for i in range(400):
        p = grid.points.numpy()[i]
        cx = np.arange(np.floor(p[0] - 2.0), np.floor(p[0] + 2.0) + 1).astype(int) % 24
        cy = np.arange(np.floor(p[1] - 2.0), np.floor(p[1] + 2.0) + 1).astype(int) % 10
        assert len(cx) == 5 and len(cy) == 5
        assert got[i] == np.sum(np.isin(cell[:, 0], cx) & np.isin(cell[:, 1], cy)), i
    # 25 cells of (H/2)^2 hold about 25/36 of the 3 x 3 cells of H a HashGrid query visits
    assert 0.6 < got.mean() / (9 * H * H * 400 / box.prod()) < 0.8


_cells = search_functions("cells")


@wp.kernel(enable_backward=False)
def _count_candidates(grid: _cells.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                      counts: wp.array(dtype=wp.int32)):
    i = wp.tid()
    query = _cells.begin(grid, points[i], qr, 0)
    j = int(0)
    c = int(0)
    while _cells.advance(grid, query, j):
        c += 1
    counts[i] = c


def test_box_too_small_is_rejected():
    with pytest.raises(ValueError, match="box"):
        NeighbourGrid(1, [9.0, 20.0], 5.0, 10, 2, wp.float32, device="cpu")
    with pytest.raises(ValueError, match="zplanes"):
        NeighbourGrid(1, [20.0, 20.0, 20.0], 5.0, 10, 3, wp.float32, mode="zplanes", device="cpu")


def test_cell_width_benchmark_variants_give_the_grid_sums(capsys):
    """benchmarks/gpu/cell_width.py times the HashGrid against a hand-written cell list of
    cells H/k wide; its timings mean something only if every variant sums the same pairs.
    In a box of 10.3 = 2.07 H a side there are fewer cells than the stencil is wide (2 of H,
    4 of H/2, 6 of H/3), so every cell is visited once, across the periodic wrap; in one of
    41 a side (8, 16, 24 cells) the stencil's centre and width matter; the replicas sit at
    different offsets, so a search in another replica's cells changes the sums."""
    cell_width = load_script("benchmarks/gpu/cell_width.py")
    for shape in ("2x64", "2x1024"):
        assert cell_width.main(["--shape", shape, "--repeats", "1", "--mean-density", "0.6"]) == 0
        out = capsys.readouterr().out
        assert out.count("max rel. diff") == 7 and "MISMATCH" not in out
