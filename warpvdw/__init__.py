"""warpvdw: batched smooth-particle simulation of van der Waals liquid-vapour coexistence on
NVIDIA Warp (Charles and Daivis, "Smooth Particle Methods for Vapour Liquid Coexistence")."""

import warp as _wp

_wp.config.quiet = True
# module-load timings are noise for users; warnings and errors still show
_wp.config.log_level = max(_wp.config.log_level, getattr(_wp, "LOG_WARNING", _wp.config.log_level))

__version__ = "0.1.0"

from .params import Effects, Physics  # noqa: E402
from .simulation import Batch  # noqa: E402

__all__ = ["Batch", "Effects", "Physics", "__version__"]
