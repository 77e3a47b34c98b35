"""A small quench phase-separates: two peaks in the particle-density distribution."""

import numpy as np

from warpvdw.eos import coexistence
from warpvdw.scenes.runner import run_scene
from warpvdw.scenes.parameters import SceneParameters


def test_small_quench_develops_two_peaks():
    """400 particles at mean density 0.6, equilibrated at T = 1.5 and quenched to T = 0.8."""
    params = SceneParameters(n_particles=400, mean_density=0.6, initial_temperature=1.5,
                             temperature=0.8, equilibration_steps=100, steps=3000,
                             sample_every=100, histogram_bins=40, seed=1)
    ds = run_scene("quench", params, n_replicas=1, device="cpu")
    exact = coexistence(0.8)
    floor = float(ds.density_floor)
    # the histogram peaks: liquid near the exact binodal; vapour at the resolution floor
    # m W(0, h) (DESIGN.md)
    assert abs(ds.rho_liquid_peak.item() - exact.rho_liquid) < 0.15
    assert floor <= ds.rho_gas_peak.item() < floor + 0.15
    # ... but 400 particles hold no bulk liquid (a 36 x 18 box, interfaces ~ 2.3 wide): the
    # verdict says so and gives no number; the vapour is below the floor's resolution limit
    assert ds.status.item() in ("no_plateau", "coarsening"), ds.status_reason.item()
    assert np.isnan(ds.rho_liquid.item()) and np.isnan(ds.rho_gas.item())
    assert "plateau" in ds.status_reason.item()
    hist = ds.density_histogram.values.ravel()
    centres = ds.density_bin.values
    # the mean density itself is now a minimum between the peaks
    mid = np.argmin(np.abs(centres - 0.6))
    assert hist[mid] < 0.5 * hist.max()
    # the thermostat held the target
    assert abs(ds.mean_temperature.isel(time=-1).item() - 0.8) < 0.01


def test_homogeneous_above_critical_point_is_not_separated():
    """Guard: the coexistence estimate does not invent two peaks in a supercritical fluid."""
    params = SceneParameters(n_particles=400, mean_density=0.6, initial_temperature=1.5,
                             temperature=1.5, equilibration_steps=0, steps=300, sample_every=100,
                             histogram_bins=40, seed=1)
    ds = run_scene("quench", params, n_replicas=1, device="cpu")
    assert ds.status.item() == "not_separated"
    assert np.isnan(ds.rho_liquid.item()) and np.isnan(ds.rho_gas.item())
