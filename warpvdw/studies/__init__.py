"""Studies of the engine itself: bench (throughput), accuracy (what accuracy costs), validation
(physics against the exact theory, `warpvdw verify`), baseline (the plain NumPy step)."""
