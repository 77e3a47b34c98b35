"""Checkpoints continue the same trajectory bit for bit (CPU, both integrators, thermostat on)."""

import os

import numpy as np
import pytest

from conftest import lattice_configuration
from warpvdw import Batch, Physics
from warpvdw.engine.checkpoint import load_checkpoint, read_metadata, save_checkpoint

BOX = np.array([20.0, 12.0])
PHYSICS = Physics(h=2.5, H=5.0, eta=0.1, conductivity=2.0)
N_SIDE = 11  # 121 particles per replica, mean density ~0.5


def _batch(integrator, physics=PHYSICS, M=(1.0, 2.0), precision="float32"):
    rng = np.random.default_rng(3)
    x = lattice_configuration(rng, 2, N_SIDE, BOX, jitter=0.3)
    v = rng.normal(0.0, 0.05, x.shape)
    return Batch(x, v, temperature=[1.3, 1.0], box=BOX, target_temperature=[0.8, 0.9],
                 gradient_coefficient=list(M), physics=physics, integrator=integrator, dt=0.04,
                 device="cpu", precision=precision)


def _snapshot(batch):
    s = batch.state()
    e = batch.energies()
    out = {k: s[k] for k in ("positions", "velocities", "internal_energy", "density", "temperature")}
    out.update(thermostat_work=e["thermostat_work"], capillary=e["capillary"],
               status=batch.status.numpy(),
               failed_step=batch.failed_step.numpy(), dvdt=batch.dvdt.numpy(), dudt=batch.dudt.numpy())
    out.update(step_count=np.array(batch.step_count), time=np.array(batch.time),
               device_step_counter=batch._step_counter.numpy())
    return out


def _assert_identical(a, b):
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key


@pytest.mark.parametrize("physics", [PHYSICS, PHYSICS.replace(capillary_form="energy")],
                         ids=["tensor", "capillary energy"])
@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_checkpoint_continues_bit_for_bit(tmp_path, integrator, physics):
    n = 12
    straight = _batch(integrator, physics)
    straight.step(2 * n)
    assert straight.effects.capillary_energy == (physics.capillary_form == "energy")

    first = _batch(integrator, physics)
    first.step(n)
    path = save_checkpoint(first, tmp_path / "run" / "ckpt.npz")
    assert path.exists() and not [p for p in path.parent.iterdir() if p.name != "ckpt.npz"]
    resumed = load_checkpoint(path, device="cpu")
    assert resumed.step_count == n and resumed.time == first.time
    if integrator == "verlet":
        assert resumed.integrator.rates_valid
        # the cache is the point: without it the next step would differ
        assert np.array_equal(resumed.dvdt.numpy(), first.dvdt.numpy())
    resumed.step(n)
    first.step(n)
    _assert_identical(_snapshot(straight), _snapshot(resumed))
    _assert_identical(_snapshot(first), _snapshot(resumed))


def test_checkpoint_without_cached_rates_differs_guard(tmp_path):
    """Guard for the test above: dropping the Verlet cache does change the trajectory, so the
    bit-for-bit agreement really tests the cache."""
    a = _batch("verlet")
    a.step(10)
    path = save_checkpoint(a, tmp_path / "c.npz")
    b = load_checkpoint(path)
    b.integrator.invalidate()
    a.step(5)
    b.step(5)
    assert not np.array_equal(a.state()["positions"], b.state()["positions"])


def test_checkpoint_keeps_frozen_replica_and_everything_else(tmp_path):
    """A replica frozen by the health check stays frozen with its step and reason; adaptive h,
    anti-clumping and artificial viscosity (more arrays) round-trip too."""
    physics = PHYSICS.replace(alpha=0.5, beta=0.5, core_strength=0.3, core_radius=1.0, h_max_factor=1.2,
                              adaptive_h=True)
    a = _batch("verlet", physics=physics)
    a.step(4)
    s = a.state()
    v = s["velocities"]
    v[1, 7, 0] = np.nan
    a.set_state(velocities=v)
    a.step(4)
    assert a.replica_status()[1]["reason"].startswith("non-finite")
    path = save_checkpoint(a, tmp_path / "c.npz")
    meta = read_metadata(path)
    assert meta["step_count"] == 8 and meta["effects"]["adaptive_h"] and meta["dt"] == a.dt
    b = load_checkpoint(path)
    assert b.replica_status() == a.replica_status()
    a.step(6)
    b.step(6)
    _assert_identical(_snapshot(a), _snapshot(b))
    np.testing.assert_array_equal(a.energies()["core"], b.energies()["core"])


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    """A failed write leaves the previous checkpoint intact and no temporary file behind."""
    a = _batch("verlet")
    path = save_checkpoint(a, tmp_path / "c.npz")
    before = path.read_bytes()
    a.step(2)

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError):
        save_checkpoint(a, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["c.npz"]


def test_failure_step_after_a_reload_counts_from_the_checkpoint(tmp_path):
    """A replica frozen after a reload reports the step of the whole run, not of the reload."""
    first = _batch("verlet")
    first.step(7)
    resumed = load_checkpoint(save_checkpoint(first, tmp_path / "c.npz"), device="cpu")
    u = resumed.state()["internal_energy"]
    u[1, 5] = np.nan
    resumed.set_state(internal_energy=u)
    resumed.step(2)
    info = resumed.replica_status()
    assert info[1]["code"] != 0 and info[1]["step"] == 8
    assert info[0]["code"] == 0
