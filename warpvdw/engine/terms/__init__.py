"""The physics terms, one module each: its Warp pair and particle contributions and its
declared facts (`warpvdw.engine.terms.base.Term`). `TERMS` lists them in the order the passes add
them; `Effects`, the parameter checks, the supports and the time-step rule are derived from it.

| module | switch | pairs with | adds |
|---|---|---|---|
| repulsion | (always) | h | p_rep, its pair force; acoustic step limit |
| cohesion | cohesion | H | rhobar, -a rhobar^2, its pair force |
| capillary | capillary | H | grad and laplacian of rhobar, the capillary tensor |
| capillary_energy | capillary_energy | H | grad rhobar, the force of the capillary energy |
| viscosity | viscosity | h | velocity gradient, viscous stress |
| artificial_viscosity | artificial_viscosity | h | Monaghan Pi_ij |
| conduction | conduction | h | pairwise heat flux |
| anti_clumping | anti_clumping | core_radius | core pair potential |
| adaptive_h | adaptive_h | (stretches h, H) | ADKE h_i |
| thermostat | thermostat | (none) | per-replica scaling of T |
"""

from warpvdw.engine.terms import (
    adaptive_h,
    anti_clumping,
    artificial_viscosity,
    capillary,
    capillary_energy,
    cohesion,
    conduction,
    repulsion,
    thermostat,
    viscosity,
)
from warpvdw.engine.terms.base import Coefficient, StepState, Term

TERMS = tuple(m.TERM for m in (repulsion, cohesion, capillary, capillary_energy, viscosity,
                               artificial_viscosity, conduction, anti_clumping, adaptive_h,
                               thermostat))
#: The switchable terms by their `Effects` name.
SWITCHES = {t.name: t for t in TERMS if t.name is not None}

__all__ = ["TERMS", "SWITCHES", "Coefficient", "StepState", "Term"]
