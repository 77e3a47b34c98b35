"""warpvdw: batched smooth-particle simulation of van der Waals liquid-vapour coexistence on
NVIDIA Warp (Charles and Daivis, "Smooth Particle Methods for Vapour Liquid Coexistence")."""

import warp as _wp

_wp.config.quiet = True
# module-load timings are noise for users; warnings and errors still show
_wp.config.log_level = max(_wp.config.log_level, getattr(_wp, "LOG_WARNING", _wp.config.log_level))

__version__ = "0.1.0"

from warpvdw.engine.batch import Batch  # noqa: E402
from warpvdw.engine.physics import Effects, Physics  # noqa: E402

__all__ = ["Batch", "Effects", "Physics", "__version__", "open_sweep", "run_scene"]

# the sweep and run entry points are imported when first used (they pull in xarray, dask,
# pydantic): `import warpvdw` alone is enough for `warpvdw.open_sweep(...)`
_LAZY = {"open_sweep": "warpvdw.sweep", "run_scene": "warpvdw.scenes.runner"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'warpvdw' has no attribute {name!r}")
