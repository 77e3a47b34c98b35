"""Scenes: initial conditions, the measurements of a run and its verdicts, into a Dataset.

    parameters    SceneParameters (by name, validated) and the effects a scene needs
    geometry      boxes sized so the phases hold bulk plateaus at the run's temperatures
    initial       the replicas' starting arrays (from seed and temperature only)
    time_step     the stable step of a scene's grid, from its configuration
    histograms    particle-density histograms on the device, and their peaks
    measurements  slab profile and tension, droplet pressures, quench domain size (observers)
    coexistence   the bulk densities of the SPH field and the verdicts that make them results
    runner        run_scene: one batch of (T x M x replica) points into a Dataset
    render        pictures and frames of a run
"""

from warpvdw.scenes.parameters import SCENES, SceneParameters, needed_effects

__all__ = ["SCENES", "SceneParameters", "needed_effects", "run_scene"]


def __getattr__(name):
    if name == "run_scene":   # imported on first use: it pulls in xarray and the observers
        from warpvdw.scenes.runner import run_scene

        return run_scene
    raise AttributeError(f"module 'warpvdw.scenes' has no attribute {name!r}")
