"""Particles stored in cell order (`warpvdw.engine.cell_order`): the sort is a permutation
within each replica into nondecreasing cell keys, and nothing a user sees changes but for the
order of the sums: rates, trajectories (Verlet's cached rates at the predicted velocities
included), the split conduction, ADKE, checkpoints and set_state/state."""

import numpy as np
import pytest
from conftest import lattice_configuration

from warpvdw import Batch, Physics
from warpvdw.engine.checkpoint import load_checkpoint, save_checkpoint
from warpvdw.engine.physics import Effects

BOX = np.array([21.0, 16.0])
N_SIDE = 12
R, N = 3, N_SIDE ** 2


def _batch(cell_order_every, physics=None, effects=None, seed=5, integrator="verlet",
           mode="zplanes"):
    """``mode``: the neighbour mode, by default Warp's HashGrid in 2D (whose storage sort is a
    `CellOrder`; the cell list, the default mode, sorts by its own order, tested where
    ``mode="cells"``)."""
    rng = np.random.default_rng(seed)
    # a jittered lattice in random order: a particle's neighbours are scattered in memory, and
    # the lattice's edge rows meet across every periodic boundary
    x = lattice_configuration(rng, R, N_SIDE, BOX, jitter=0.3)
    x = np.stack([xr[rng.permutation(N)] for xr in x])
    v = rng.normal(0.0, 0.3, x.shape)
    masses = rng.uniform(0.8, 1.2, (R, N))  # the sort must carry each particle's own mass
    temperature = rng.uniform(0.7, 1.3, (R, N))  # uneven, so that heat is conducted
    physics = physics or Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0)
    return Batch(x, v, temperature=temperature, masses=masses, box=BOX,
                 target_temperature=[0.8, 1.0, 1.2], gradient_coefficient=[0.0, 1.0, 2.0],
                 physics=physics, effects=effects, integrator=integrator, dt=0.02,
                 device="cpu", precision="float64", cell_order_every=cell_order_every,
                 neighbour_mode=mode)


def _cell_keys(batch):
    x = batch.x.numpy().reshape(R, N, 2)
    c = np.minimum((x / batch.grid.cell_width).astype(int), batch.grid.cells - 1)
    return c[..., 1] * batch.grid.cells[0] + c[..., 0]


@pytest.mark.parametrize("mode", ["zplanes", "cells"])
def test_a_sort_permutes_each_replica_into_cell_order(mode):
    batch = _batch(0, mode=mode)
    # moved since the last rate evaluation (and grid build): the sort must use these positions
    batch.set_state(positions=batch.state()["positions"] + np.array([0.37, 0.0]) * BOX)
    before = batch.state()
    assert np.any(np.diff(_cell_keys(batch), axis=1) < 0)  # the configuration starts unsorted
    batch.sort_by_cell()
    keys = _cell_keys(batch)
    assert np.all(np.diff(keys, axis=1) >= 0)
    pid = batch.particle_id.numpy()
    assert sorted(pid) == list(range(R * N))
    assert np.array_equal(pid // N, np.arange(R * N) // N)  # no particle leaves its replica
    stored = batch.x.numpy().reshape(R * N, 2)
    assert np.array_equal(stored, before["positions"].reshape(R * N, 2)[pid])
    assert not np.array_equal(pid, np.arange(R * N))
    after = batch.state()
    for key in before:  # the state and the fields of the last evaluation
        assert np.array_equal(after[key], before[key]), key


def test_a_frozen_replica_keeps_every_field_through_a_reorder():
    """A frozen replica's fields are never evaluated again: the reorder alone must carry them
    (its particles do not move, so a sort would leave them where they are: a random order)."""
    effects = Effects(cohesion=True, capillary=True, viscosity=True, conduction=True,
                      thermostat=True)
    batch = _batch(0, effects=effects)
    batch.step(2)
    frozen = batch.status.numpy().copy()
    frozen[1] = 3
    batch.status.assign(frozen)
    fields = ["x", "v", "u", "mass", "rho", "rhobar", "temperature", "sound_speed", "stress_h",
              "stress_H", "velocity_gradient", "grad_rhobar", "lap_rhobar", "dvdt", "dudt"]
    assert all(getattr(batch, name).shape[0] == R * N for name in fields)
    before = {name: batch.particle_array(getattr(batch, name))[1] for name in fields}
    rng = np.random.default_rng(2)
    batch.permute_particles(np.concatenate([r * N + rng.permutation(N) for r in range(R)]))
    batch.step(2)
    assert batch.running.tolist() == [True, False, True]
    for name in fields:
        assert np.array_equal(batch.particle_array(getattr(batch, name))[1], before[name]), name


def test_rates_after_a_sort_are_the_rates_before_it():
    effects = Effects(cohesion=True, capillary=True, viscosity=True, conduction=True,
                      thermostat=True)
    plain, sorted_ = _batch(0, effects=effects), _batch(0, effects=effects)
    sorted_.sort_by_cell()
    a, b = plain.evaluate_rates(), sorted_.evaluate_rates()
    assert set(a) == set(b)
    for key in a:
        scale = max(1.0, float(np.abs(a[key]).max()))
        assert np.allclose(a[key], b[key], rtol=0, atol=1e-12 * scale), key


PHYSICS = [
    Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0),
    Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0, conduction_scheme="sts"),
    Physics(h=2.5, H=5.0, eta=0.1, adaptive_h=True, h_max_factor=1.5),
    Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0, conduction_scheme="sts", adaptive_h=True,
            h_max_factor=1.5),
    Physics(h=2.5, H=5.0, conductivity=2.0, capillary_form="energy"),
]
PHYSICS_IDS = ["verlet", "split conduction", "adke", "adke and split conduction",
               "capillary energy"]


def _assert_same_run(plain, other):
    assert plain.running.all() and other.running.all()
    a, b = plain.state(), other.state()
    for key in a:
        assert np.allclose(a[key], b[key], rtol=0, atol=1e-10), key
    assert np.allclose(plain.energies()["total"], other.energies()["total"], rtol=1e-12)


@pytest.mark.parametrize("mode", ["zplanes", "cells"])
@pytest.mark.parametrize("physics", PHYSICS, ids=PHYSICS_IDS)
@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_sorting_every_few_steps_keeps_the_trajectory(physics, integrator, mode):
    plain = _batch(0, physics, integrator=integrator, mode=mode)
    sorted_ = _batch(3, physics, integrator=integrator, mode=mode)
    plain.step(10)
    sorted_.step(10)
    assert not np.array_equal(sorted_.particle_id.numpy(), np.arange(R * N))
    _assert_same_run(plain, sorted_)


@pytest.mark.parametrize("physics", PHYSICS, ids=PHYSICS_IDS)
@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_a_reorder_between_steps_keeps_the_trajectory(physics, integrator):
    """Mid-run, with Verlet's rates cached: a random order within each replica moves every
    particle (a sort a few steps after the last one moves few)."""
    plain, moved = _batch(0, physics, integrator=integrator), _batch(0, physics, integrator=integrator)
    plain.step(3)
    moved.step(3)
    rng = np.random.default_rng(1)
    order = np.concatenate([r * N + rng.permutation(N) for r in range(R)])
    moved.permute_particles(order)
    assert np.array_equal(moved.particle_id.numpy(), order)
    plain.step(3)
    moved.step(3)
    _assert_same_run(plain, moved)


def test_a_bad_order_is_refused():
    batch = _batch(0)
    swap_across_replicas = np.arange(R * N)
    swap_across_replicas[[0, N]] = [N, 0]
    for bad in (np.arange(R * N - 1), np.zeros(R * N, int), swap_across_replicas):
        with pytest.raises(ValueError, match="order: .*allowed: a permutation"):
            batch.permute_particles(bad)


@pytest.mark.parametrize("physics, integrator", [(PHYSICS[0], "verlet"), (PHYSICS[3], "verlet"),
                                                 (PHYSICS[1], "rk4")],
                         ids=["verlet", "adke and split conduction", "rk4 split conduction"])
def test_a_checkpoint_of_a_sorted_batch_continues_bit_for_bit(tmp_path, physics, integrator):
    straight = _batch(3, physics, integrator=integrator)
    straight.step(10)
    assert straight.running.all()
    first = _batch(3, physics, integrator=integrator)
    first.step(5)   # sorted at steps 0 and 3; the next sort is at 6, after the resume
    resumed = load_checkpoint(save_checkpoint(first, tmp_path / "ckpt.npz"), device="cpu")
    assert resumed.cell_order_every == 3
    assert np.array_equal(resumed.particle_id.numpy(), first.particle_id.numpy())
    resumed.step(5)
    a, b = straight.state(), resumed.state()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_set_state_takes_the_original_order_after_a_sort():
    batch = _batch(1)
    batch.step(2)
    rng = np.random.default_rng(9)
    positions = rng.uniform(0.0, 1.0, (R, N, 2)) * BOX
    u = rng.uniform(0.5, 1.0, (R, N))
    batch.set_state(positions=positions, internal_energy=u)
    s = batch.state()
    assert np.allclose(s["positions"], positions, rtol=0, atol=1e-12)
    assert np.array_equal(s["internal_energy"], u)


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_a_bad_cell_order_interval_is_refused(bad):
    with pytest.raises(ValueError, match="cell_order_every: got .*allowed: an integer >= 0"):
        _batch(bad)


@pytest.mark.filterwarnings("ignore:quench. steps / sample_every")  # a short run on purpose
def test_a_scene_run_sorts_at_its_cell_order_interval(monkeypatch):
    from warpvdw.engine.batch import Batch
    from warpvdw.scenes.parameters import SceneParameters
    from warpvdw.scenes.runner import run_scene

    sorts = []
    original = Batch.sort_by_cell
    monkeypatch.setattr(Batch, "sort_by_cell", lambda self: (sorts.append(self.step_count),
                                                             original(self))[1])
    params = SceneParameters(n_particles=100, mean_density=0.6, aspect_ratio=1.0, steps=40,
                             sample_every=10, equilibration_steps=10, cell_order_every=20)
    run_scene("quench", params, n_replicas=1, device="cpu")
    assert sorts == [0, 20, 40]


@pytest.mark.filterwarnings("ignore:quench. steps / sample_every")  # a short run on purpose
def test_a_scene_run_uses_its_neighbour_mode(monkeypatch):
    """The scene key reaches the batch ("auto" is the cell list on a CPU), and the cell list's
    run is the HashGrid's but for the order of the sums."""
    from warpvdw.engine.batch import Batch
    from warpvdw.scenes.parameters import SceneParameters
    from warpvdw.scenes.runner import run_scene

    modes = []
    original = Batch.__init__
    monkeypatch.setattr(Batch, "__init__", lambda self, *a, **k: (
        original(self, *a, **k), modes.append(self.neighbour_mode))[0])
    results = {}
    for mode in ("auto", "zplanes", "cells"):
        params = SceneParameters(n_particles=100, mean_density=0.6, aspect_ratio=1.0, steps=40,
                                 sample_every=10, equilibration_steps=10, neighbour_mode=mode,
                                 precision="float64")
        results[mode] = run_scene("quench", params, n_replicas=1, device="cpu")
    assert modes == ["cells", "zplanes", "cells"]
    a, b = (results[m].density_histogram for m in ("zplanes", "cells"))
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_a_batch_checks_its_cell_keys_at_start_where_it_sorts_with_a_cell_order(monkeypatch):
    """With ``cell_order_every`` the HashGrid modes' `CellOrder` (and its 32-bit key range) is
    made when the batch is; the cell list, which is that order already, needs none."""
    import warpvdw.engine.cell_order as cell_order
    monkeypatch.setattr(cell_order, "_INT32_KEYS", 1)
    with pytest.raises(ValueError, match="cell order: 3 replicas x .* overflow"):
        _batch(100, mode="zplanes")
    assert _batch(0, mode="zplanes").grid._cell_order is None
    assert _batch(100, mode="cells").grid._cell_order is None


def test_in_original_order_is_the_host_scatter_of_every_array_kind():
    """out[particle_id[i]] = a[i] on the device, for scalars, vectors and matrices."""
    import warp as wp

    from warpvdw.engine.cell_order import in_original_order

    rng = np.random.default_rng(7)
    n = 257
    pid = rng.permutation(n).astype(np.int32)
    for dtype, shape in ((wp.float32, (n,)), (wp.vec2, (n, 2)), (wp.mat22d, (n, 2, 2))):
        values = rng.random(shape)
        a = wp.array(values, dtype=dtype, device="cpu")
        want = np.empty_like(values)
        want[pid] = values
        got = in_original_order(a, wp.array(pid, dtype=wp.int32, device="cpu")).numpy()
        np.testing.assert_array_equal(got, want.astype(got.dtype))
        assert not np.array_equal(got, values.astype(got.dtype))   # it did reorder


def test_in_original_order_refuses_an_array_that_is_not_one_entry_a_particle():
    """An effect's one-element placeholder array would be scattered out of bounds."""
    import warp as wp

    from warpvdw.engine.cell_order import in_original_order

    pid = wp.array(np.arange(64, dtype=np.int32), dtype=wp.int32, device="cpu")
    for n in (1, 65):
        with pytest.raises(ValueError, match=f"got {n} entries for 64 particles"):
            in_original_order(wp.zeros(n, dtype=wp.float32, device="cpu"), pid)
