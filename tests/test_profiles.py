"""The device slab profiles (`warpvdw.scenes.profiles`) against their NumPy float64 reference
`warpvdw.scenes.measurements.density_profile`, replica by replica: random particles and masses,
a band across the periodic boundary, centres that move it, both precisions, 2D and 3D, and the
stored order of particles sorted by cell."""

import numpy as np
import pytest

from warpvdw import Batch, Physics
from warpvdw.scenes.measurements import (
    SlabObserver,
    density_profile,
    periodic_centre,
    projected_kernel_table,
)
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.profiles import DensityProfiles

H = 2.5


def _batch(dim, precision, rng, cell_order_every=0):
    box = np.array([40.0, 12.0] + ([11.0] if dim == 3 else []))
    R, N = 3, 400
    x = rng.random((R, N, dim)) * box
    # a dense band across x = 0 in every replica, at a different place in each
    x[:, :250, 0] = np.mod(rng.uniform(-4.0, 4.0, (R, 250)) + np.array([[0.0], [13.0], [27.0]]),
                           box[0])
    masses = rng.uniform(0.4, 0.9, (R, N))
    return Batch(x, None, temperature=1.0, masses=masses, box=box,
                 physics=Physics(h=H, H=2 * H, eta=0.0, conductivity=0.0, dim=dim), device="cpu",
                 precision=precision, cell_order_every=cell_order_every,
                 neighbour_mode="zplanes" if dim == 2 else "groups")


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_device_profiles_are_the_numpy_profiles(dim, precision):
    rng = np.random.default_rng(dim)
    batch = _batch(dim, precision, rng)
    st = batch.state()
    centres = np.array([periodic_centre(st["positions"][r, :, 0], batch.box[0], st["masses"][r])
                        for r in range(batch.n_replicas)])
    profiles = DensityProfiles(batch, 96, projected_kernel_table(H, dim)[1])
    for shift in (centres, np.zeros(batch.n_replicas)):
        got = profiles(batch, shift)
        for r in range(batch.n_replicas):
            _, want = density_profile(st["positions"][r], st["masses"][r], batch.box, H, 96,
                                      centre=shift[r])
            assert np.allclose(got[r], want, rtol=1e-12, atol=1e-14 * want.max())
    # recentred, every band sits in the middle of the 96 points (not where it started)
    assert np.all(np.abs(np.argmax(profiles(batch, centres), axis=1) - 48) <= 8)
    assert np.abs(np.argmax(profiles(batch, np.zeros(3)), axis=1) - 48).max() > 8


def test_device_profiles_read_the_stored_order_of_a_sorted_batch():
    rng = np.random.default_rng(7)
    batch = _batch(2, "float64", rng)
    table = projected_kernel_table(H, 2)[1]
    centres = np.array([3.0, 17.0, 29.0])
    before = DensityProfiles(batch, 64, table)(batch, centres)
    batch.sort_by_cell()
    assert not np.array_equal(batch.particle_id.numpy(), np.arange(batch.n_total))
    assert np.allclose(DensityProfiles(batch, 64, table)(batch, centres), before, rtol=1e-12)


def test_profiles_refuse_a_batch_of_another_geometry():
    rng = np.random.default_rng(8)
    batch = _batch(2, "float32", rng)
    profiles = DensityProfiles(batch, 32, projected_kernel_table(H, 2)[1])
    other = Batch(rng.random((2, 400, 2)) * batch.box, None, temperature=1.0, box=batch.box,
                  physics=batch.physics, device="cpu")
    with pytest.raises(ValueError, match="DensityProfiles: made for"):
        profiles(other, np.zeros(2))


def test_the_slab_observer_gives_a_frozen_replica_no_profile():
    rng = np.random.default_rng(9)
    batch = _batch(2, "float64", rng)
    status = batch.status.numpy().copy()
    status[1] = 3
    batch.status.assign(status)
    obs = SlabObserver(SceneParameters(h=H, H=2 * H, pressure_tensor=False))
    obs.start = 0
    obs.sample(batch, 0, 0.0)
    profile = obs.profiles[-1]
    assert np.isnan(profile[1]).all()
    assert np.isfinite(profile[[0, 2]]).all() and (profile[[0, 2]] > 0).all()
