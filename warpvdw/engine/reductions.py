"""Deterministic per-replica sums.

Particles of replica r occupy the contiguous index range [r N, (r + 1) N). A sum over a replica is
taken in fixed chunks of `CHUNK` particles counted from the replica's start, then over the chunks,
in float64 and always in the same order: a replica's sums do not depend on how many other
replicas share the batch (a requirement for batch-equals-alone trajectories), nor on thread
scheduling (no floating-point atomics).
"""


import functools

import numpy as np
import warp as wp

CHUNK = 256


@functools.lru_cache(maxsize=None)
def _kernels(scalar):
    @wp.kernel(enable_backward=False, module="unique")
    def chunk_sums(values: wp.array(dtype=scalar), weights: wp.array(dtype=scalar),
                   n_per_replica: int, n_chunks: int, partial: wp.array(dtype=wp.float64)):
        t = wp.tid()
        r = t // n_chunks
        c = t - r * n_chunks
        start = r * n_per_replica + c * CHUNK
        end = wp.min(start + CHUNK, (r + 1) * n_per_replica)
        s = wp.float64(0.0)
        for k in range(start, end):
            s += wp.float64(values[k]) * wp.float64(weights[k])
        partial[t] = s

    @wp.kernel(enable_backward=False, module="unique")
    def replica_sums(partial: wp.array(dtype=wp.float64), n_chunks: int,
                     out: wp.array(dtype=wp.float64)):
        r = wp.tid()
        s = wp.float64(0.0)
        for c in range(n_chunks):
            s += partial[r * n_chunks + c]
        out[r] = s

    return chunk_sums, replica_sums


class ReplicaSum:
    """Reusable workspace for sums of ``values * weights`` over each replica.

    Args:
        n_replicas, n_per_replica: batch shape R x N.
        scalar: float type of the summed arrays.
        device: Warp device.
    """

    def __init__(self, n_replicas: int, n_per_replica: int, scalar, device: str):
        self.n_replicas = n_replicas
        self.n_per_replica = n_per_replica
        self.n_chunks = max(1, -(-n_per_replica // CHUNK))
        self.device = device
        self.partial = wp.zeros(n_replicas * self.n_chunks, dtype=wp.float64, device=device)
        self.ones = wp.array(np.ones(n_replicas * n_per_replica), dtype=scalar, device=device)
        self._chunk_sums, self._replica_sums = _kernels(scalar)

    def __call__(self, values: wp.array, out: wp.array, weights: wp.array | None = None) -> wp.array:
        """Write sum_i values_i weights_i for each replica into ``out`` ((R,) float64)."""
        wp.launch(self._chunk_sums, dim=self.partial.shape[0],
                  inputs=[values, self.ones if weights is None else weights, self.n_per_replica,
                          self.n_chunks, self.partial], device=self.device)
        wp.launch(self._replica_sums, dim=self.n_replicas,
                  inputs=[self.partial, self.n_chunks, out], device=self.device)
        return out
