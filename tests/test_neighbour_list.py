"""The density pass's neighbour list (`warpvdw.engine.neighbour_list`): it holds exactly the
pairs within the largest support (against a brute-force NumPy search with the minimum image),
the rates and a trajectory are bit for bit the same with and without it, also when particles
overflow its capacity, and its capacity covers a fluid at close packing."""

import numpy as np
import pytest
from conftest import hashgrid_mode, load_script
from test_rates_vs_reference import CASES, configuration

from warpvdw import Batch, Effects, Physics
from warpvdw.engine.neighbour_list import NeighbourList, list_capacity
from warpvdw.engine.neighbours import search_functions

# tensor stress (the list reaches the largest support) and fused cohesion (it reaches h)
TENSOR_CASES = ["repulsive", "capillary", "viscosity", "all", "all_adaptive"]
FUSED_CASES = ["cohesion", "isotropic", "isotropic_adaptive"]


def make_batch(dim, case, precision="float32", listed=True, **kw):
    phys_over, eff_over, _ = CASES[case]
    h, H = (2.5, 5.0) if dim == 2 else (2.0, 4.0)
    if "adaptive" in case:
        h, H = (2.5, 5.0) if dim == 2 else (1.0, 2.0)
        phys_over = {**phys_over, "core_radius": min(phys_over.get("core_radius", h), h)}
    physics = Physics(dim=dim, h=h, H=H, **phys_over)
    effects = Effects(**{**Effects(cohesion=True).as_dict(), **eff_over})
    x, v, u, m, box = configuration(dim)
    return Batch(x, v, u, masses=m, box=box, target_temperature=1.0,
                 gradient_coefficient=[1.5, 0.7], physics=physics, effects=effects, device="cpu",
                 precision=precision, neighbour_list=listed, **kw), (x, box)


def assert_same_rates(a, b):
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.parametrize("mode", ["hashgrid", "cells"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("case", ["all", "isotropic"])
def test_list_holds_exactly_the_pairs_within_the_support(dim, case, mode):
    batch, (x, box) = make_batch(dim, case, neighbour_mode=grid_mode(mode, dim))
    batch.evaluate_rates()
    nl = batch.neighbour_list
    n, N = batch.n_total, batch.n_per_replica
    counts = nl.counts.numpy()
    table = nl.neighbours.numpy().reshape(nl.capacity, n)
    owner = _thread_particles(batch)
    assert sorted(owner) == list(range(n)), "every particle is visited by one thread"
    assert counts.max() <= nl.capacity
    flat = x.reshape(n, dim)
    for tid, i in enumerate(owner):
        r = i // N
        d = flat[r * N:(r + 1) * N] - flat[i]
        d -= box * np.round(d / box)
        within = r * N + np.flatnonzero((d * d).sum(axis=1) < nl.radius**2)
        listed = table[: counts[tid], tid]
        assert len(set(listed.tolist())) == len(listed), f"particle {i} listed a pair twice"
        assert set(listed.tolist()) == set(within.tolist()), f"particle {i}"


def grid_mode(mode, dim):
    """"hashgrid": Warp's HashGrid, else the mode itself."""
    return hashgrid_mode(dim) if mode == "hashgrid" else mode


def _thread_particles(batch):
    """The particle of every thread (the search's point_id), through a one-line kernel."""
    import warp as wp

    search = search_functions(batch.neighbour_mode)

    @wp.kernel(module="unique")
    def ids(grid: search.grid_t, out: wp.array(dtype=wp.int32)):
        tid = wp.tid()
        out[tid] = search.point_id(grid, tid)

    out = wp.zeros(batch.n_total, dtype=wp.int32, device=batch.device)
    wp.launch(ids, dim=batch.n_total, inputs=[batch.grid.id, out], device=batch.device)
    return out.numpy()


@pytest.mark.parametrize("mode", ["hashgrid", "cells"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("case", TENSOR_CASES + FUSED_CASES)
def test_rates_are_bit_for_bit_those_without_the_list(dim, case, mode):
    listed, _ = make_batch(dim, case, listed=True, neighbour_mode=grid_mode(mode, dim))
    plain, _ = make_batch(dim, case, listed=False, neighbour_mode=grid_mode(mode, dim))
    assert listed.neighbour_list.capacity > 0 and plain.neighbour_list.capacity == 0
    got, want = listed.evaluate_rates(), plain.evaluate_rates()
    if case in FUSED_CASES and min(listed.grid.cells) < 3:
        # under 3 grid cells a side Warp wraps the force pass's own (smaller) search, so the
        # same pairs come in another order (neighbour_list's docstring): equal to rounding
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=2e-5, atol=2e-6 * np.abs(
                want[key]).max(), err_msg=key)
        return
    assert_same_rates(got, want)


def test_overflowing_particles_search_the_grid_and_give_the_same_rates():
    plain, _ = make_batch(2, "all", precision="float64", listed=False)
    listed, _ = make_batch(2, "all", precision="float64", listed=True)
    full = listed.neighbour_list
    listed.evaluate_rates()
    counts = full.counts.numpy()
    small = int(np.median(counts))               # about half the particles overflow
    listed.neighbour_list = NeighbourList(listed.n_total, small, full.radius, listed.device)
    got = listed.evaluate_rates()
    over = listed.neighbour_list.overflowed()
    assert 0.2 * listed.n_total < over < 0.8 * listed.n_total
    assert_same_rates(got, plain.evaluate_rates())


def test_trajectory_is_the_same_with_and_without_the_list():
    runs = []
    for listed in (True, False):
        batch, _ = make_batch(2, "all", listed=listed, dt=0.01)
        batch.step(15)
        runs.append(batch.state())
    for key in ("positions", "velocities", "internal_energy"):
        np.testing.assert_array_equal(runs[0][key], runs[1][key], err_msg=key)


def test_the_list_reaches_the_force_pass_support():
    """Fused cohesion: the force pass needs only h, and so does its list; a tensor stress
    lists to the largest support H."""
    fused, _ = make_batch(2, "cohesion")
    tensor, _ = make_batch(2, "capillary")
    assert fused.physics.H == tensor.physics.H == 2 * fused.physics.h
    assert fused.neighbour_list.radius == pytest.approx(fused.physics.h, rel=1e-4)
    assert tensor.neighbour_list.radius == pytest.approx(tensor.physics.H, rel=1e-4)
    assert 3.5 < tensor.neighbour_list.capacity / fused.neighbour_list.capacity < 4.5


@pytest.mark.parametrize("dim", [2, 3])
def test_capacity_covers_a_lattice_at_close_packing(dim):
    """A square/cubic lattice at number density 1 / (b m) (rho b = 1, where a replica is
    frozen): the densest state a running replica can reach has fewer neighbours within the
    support than the capacity, and no more than it by the margin."""
    physics = Physics(dim=dim, h=2.0, H=4.0)
    mass = 0.25
    spacing = (physics.b * mass) ** (1.0 / dim)
    radius = physics.H
    k = np.arange(-int(radius / spacing) - 2, int(radius / spacing) + 3)
    grid = np.stack(np.meshgrid(*[k] * dim), axis=-1).reshape(-1, dim) * spacing
    neighbours = int(((grid**2).sum(axis=1) < radius**2).sum())    # includes the particle
    capacity = list_capacity(physics, radius, mass, 0.0, dim)
    assert neighbours <= capacity <= 1.35 * neighbours


@pytest.mark.parametrize("mass,h,H", [(1.0, 2.5, 5.0), (0.25, 3.0, 6.0)])
def test_planner_memory_estimate_covers_the_arrays_a_batch_holds(mass, h, H):
    """`device_bytes_per_particle` (what the sweep planner sizes GPU batches by) is at least
    what a batch allocates, the neighbour list included, for every bench effect set
    (benchmarks/memory.py counts the arrays and the hash grid's buffers)."""
    memory = load_script("benchmarks/memory.py")
    from warpvdw.sweep.resources import device_bytes_per_particle

    R, N = 2, 512
    for effects in ("full", "capillary", "cohesion"):
        for mode in ("auto", "cells"):
            used, capacity, params = memory.used_bytes(R, N, effects, "cpu", mass, h, H, "on", mode)
            assert capacity > 0
            per = used / (R * N)
            assert 4 * capacity < per <= device_bytes_per_particle(params), (effects, mode)


def test_a_huge_batch_gets_fewer_entries_not_a_wrapped_index(monkeypatch):
    """The kernels index the list with 32-bit integers: capacity x n stays within
    MAX_ENTRIES (scaled down here), and the rates stay those without the list."""
    from warpvdw.engine import neighbour_list

    plain, _ = make_batch(2, "all", listed=False)
    full, _ = make_batch(2, "all", listed=True)
    n = full.n_total
    monkeypatch.setattr(neighbour_list, "MAX_ENTRIES", 20 * n + 5)
    small, _ = make_batch(2, "all", listed=True)
    assert full.neighbour_list.capacity > 20 and small.neighbour_list.capacity == 20
    assert_same_rates(small.evaluate_rates(), plain.evaluate_rates())
    assert small.neighbour_list.overflowed() > 0
