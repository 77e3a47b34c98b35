"""The scaling thermostat (paper section 6), on by default: each replica's mass-weighted mean
temperature is scaled to its own target after every step by shifting the specific internal
energies,

    s_r = 1 + (dt / tau) (T_target,r / Tbar_r - 1)    (tau <= dt: s_r = T_target,r / Tbar_r)
    u_i <- u_i + (s_r - 1) k_b T_i,

so that every T_i = (u_i + a rhobar_i) / k_b is multiplied by s_r. The energy this adds,
sum_i m_i (s_r - 1) k_b T_i, is accumulated per replica as the thermostat work.
"""

import functools

import warp as wp

from warpvdw.engine.terms.base import Coefficient, Term

TERM = Term(
    name="thermostat",
    summary="scaling thermostat to each replica's target temperature, its work recorded",
    coefficients=(Coefficient("thermostat_tau"),),
    default_on=lambda physics, M: True,
)


@functools.lru_cache(maxsize=None)
def thermostat_kernels(scalar):
    """``(scale_factors, apply)``: per-replica factors s_r (and the work), then the shift of u."""
    @wp.kernel(enable_backward=False, module="unique")
    def scale_factors(sum_mT: wp.array(dtype=wp.float64), total_mass: wp.array(dtype=wp.float64),
                      target: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
                      relax: wp.float64, kb: wp.float64, scale: wp.array(dtype=scalar),
                      work: wp.array(dtype=wp.float64)):
        r = wp.tid()
        if status[r] != 0:
            scale[r] = scalar(1.0)
            return
        mean_T = sum_mT[r] / total_mass[r]
        s = wp.float64(1.0) + relax * (target[r] / mean_T - wp.float64(1.0))
        scale[r] = scalar(s)
        work[r] = work[r] + (s - wp.float64(1.0)) * kb * sum_mT[r]

    @wp.kernel(enable_backward=False, module="unique")
    def apply(u: wp.array(dtype=scalar), temperature: wp.array(dtype=scalar),
              replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
              scale: wp.array(dtype=scalar), kb: scalar):
        i = wp.tid()
        r = replica[i]
        if status[r] != 0:
            return
        u[i] = u[i] + (scale[r] - scalar(1.0)) * kb * temperature[i]

    return scale_factors, apply
