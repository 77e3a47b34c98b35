"""warpvdw: batched smooth-particle simulation of van der Waals liquid-vapour coexistence on
NVIDIA Warp (Charles and Daivis, "Smooth Particle Methods for Vapour Liquid Coexistence")."""

import warp as _wp

_wp.config.quiet = True

__version__ = "0.1.0"

from .params import Effects, Physics  # noqa: E402
from .simulation import Batch  # noqa: E402

__all__ = ["Batch", "Effects", "Physics", "__version__"]
