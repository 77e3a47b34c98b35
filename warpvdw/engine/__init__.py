"""The engine: a batch of replicas advanced by Warp kernels.

    physics      Physics (coefficients) and Effects (the compiled terms), derived from terms/
    terms/       one module per physics term: its Warp pair/particle contributions and facts
    passes       the three neighbour passes composed from the terms (generated per effect set)
    kernels      the Lucy kernel; neighbours: one HashGrid over a batch; reductions: sums
    integrators  velocity Verlet and RK4; health: freezing a replica that goes bad
    batch        Batch: the state of R replicas and its step; checkpoint: save and restore it
    timestep     the stable step from every active term's limit; device: cpu / cuda
"""

from warpvdw.engine.batch import Batch
from warpvdw.engine.physics import Effects, Physics

__all__ = ["Batch", "Effects", "Physics"]
