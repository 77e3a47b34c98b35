"""Replica health: a replica that goes bad is frozen with the step and the reason.

After every step one pass over the particles checks, for running replicas only:
non-finite position, velocity, internal energy or density; rho b >= 1 (beyond close packing,
where the repulsive pressure diverges); negative temperature; speed above ``speed_limit``.
The first failing step and the largest failure code are written on the device with integer
atomics (deterministic), so every later kernel skips that replica at once, without a host
round trip; the other replicas of the batch run on untouched.
"""


import functools

import warp as wp

from warpvdw.engine.passes import (
    STATUS_CLOSE_PACKING,
    STATUS_NEGATIVE_TEMPERATURE,
    STATUS_NOT_FINITE,
    STATUS_SPEED,
)


@functools.lru_cache(maxsize=None)
def health_kernel(dim: int, scalar):
    vec = wp.types.vector(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def check(x: wp.array(dtype=vec), v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
              rho: wp.array(dtype=scalar), temperature: wp.array(dtype=scalar),
              replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
              b: scalar, speed_limit: scalar, step_counter: wp.array(dtype=wp.int32),
              failed_step: wp.array(dtype=wp.int32), pending: wp.array(dtype=wp.int32)):
        i = wp.tid()
        r = replica[i]
        if status[r] != 0:
            return
        step = step_counter[0] + 1
        code = int(0)
        vi = v[i]
        finite = wp.isfinite(u[i]) and wp.isfinite(rho[i]) and wp.isfinite(temperature[i])
        for a in range(wp.static(dim)):
            finite = finite and wp.isfinite(x[i][a]) and wp.isfinite(vi[a])
        if not finite:
            code = wp.static(STATUS_NOT_FINITE)
        elif rho[i] * b >= scalar(1.0):
            code = wp.static(STATUS_CLOSE_PACKING)
        elif temperature[i] < scalar(0.0):
            code = wp.static(STATUS_NEGATIVE_TEMPERATURE)
        elif wp.dot(vi, vi) > speed_limit * speed_limit:
            code = wp.static(STATUS_SPEED)
        if code != 0:
            wp.atomic_max(pending, r, code)
            wp.atomic_min(failed_step, r, step)

    @wp.kernel(enable_backward=False, module="unique")
    def commit(pending: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               step_counter: wp.array(dtype=wp.int32)):
        # Separate launch so that every particle of a failing replica is checked in the same step.
        # The step counter lives on the device so that a captured step graph stays valid.
        r = wp.tid()
        if status[r] == 0 and pending[r] != 0:
            status[r] = pending[r]
        if r == 0:
            step_counter[0] = step_counter[0] + 1

    return check, commit
