"""The NumPy/cKDTree baseline used in the benchmarks computes what the Warp engine computes
(so the speed comparison is like for like)."""

import numpy as np
import pytest

from conftest import random_configuration
from warpvdw import Batch, Effects, Physics
from warpvdw.studies.baseline import NumpyReplica
from warpvdw.studies.bench import EFFECT_SETS


BASELINE_SETS = [name for name, (eff, _) in EFFECT_SETS.items()
                 if not NumpyReplica.unsupported(Effects(**eff))]


def test_baseline_covers_the_tensor_sets_and_refuses_the_rest():
    """The energy-derived capillary force is not in the baseline: it is refused, not run as
    something else (and `warpvdw bench --baseline` leaves its rows out)."""
    assert {"full", "isothermal", "capillary", "cohesion"} <= set(BASELINE_SETS)
    assert "full_energy" not in BASELINE_SETS
    eff, phys = EFFECT_SETS["full_energy"]
    with pytest.raises(ValueError, match=r"\['capillary_energy'\] not in the NumPy baseline"):
        NumpyReplica(np.zeros((4, 2)), np.zeros((4, 2)), np.ones(4), 1.0, np.array([15.0, 13.0]),
                     Physics(**phys), Effects(**eff))


@pytest.mark.parametrize("effect_set", BASELINE_SETS)
def test_baseline_rates_and_steps_match_engine(effect_set):
    eff_over, phys_over = EFFECT_SETS[effect_set]
    physics = Physics(h=2.5, H=5.0, **phys_over)
    effects = Effects(**eff_over)
    rng = np.random.default_rng(3)
    box = np.array([15.0, 13.0])
    x, v, u = random_configuration(rng, 1, 150, box)
    batch = Batch(x, v, u, box=box, target_temperature=0.9, gradient_coefficient=1.0,
                  physics=physics, effects=effects, dt=0.02, device="cpu", precision="float64")
    base = NumpyReplica(x[0], v[0], u[0], 1.0, box, physics, effects, target_temperature=0.9, M=1.0)
    base.dt = 0.02
    got = batch.evaluate_rates()
    a, du, T = base.rates(base.x, base.v, base.u)
    np.testing.assert_allclose(a, got["dvdt"][0], rtol=1e-9, atol=1e-9 * np.abs(a).max())
    np.testing.assert_allclose(du, got["dudt"][0], rtol=1e-9, atol=1e-9 * np.abs(du).max())
    batch.step(5)
    for _ in range(5):
        base.step()
    s = batch.state()
    np.testing.assert_allclose(base.v, s["velocities"][0], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(base.u, s["internal_energy"][0], rtol=1e-8, atol=1e-10)
