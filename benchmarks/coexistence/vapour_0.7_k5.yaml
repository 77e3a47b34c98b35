# vapour_0.7_k5.yaml: the vapour at T = 0.65-0.75 with lighter particles (m = 0.125, h = 3:
# floor m W(0, h) = 0.022, so the vapour counts from 0.033 up; rho_g(0.7) = 0.0367) at
# conductivity 5 (RKL2). Why: on a CPU (docs/phase_diagram.md, "The vapour at T = 0.7",
# 2026-12-17) one such slab at T = 0.7, M = 0 gave a liquid 0.21 % and a vapour 4.2 % from
# the exact binodal, both `ok`, where m = 0.25 cannot represent it (floor 0.044) and
# h = 4.2 (H = 8.4) in its own box read no_plateau. This run adds replicas (the errors) and
# M = 1 (at conductivity 0.5, three of eight m = 0.125 replicas at M = 1 froze).
# GPU-sized (24 replicas of 3230 particles, 10000 steps at dt 0.0618). On one NVIDIA H100
# 80GB (2026-12-17) its M = 0 batch took 194 s (199 s from the start): all 12 liquids ok
# (-0.17 to -0.22 %), the vapour ok at T = 0.75 (4 of 4, +1.1 %) and 0.7 (2 of 4, +0.5 %;
# the other two still rising, not_equilibrated), floor_limited at 0.65. The M = 1 batch was
# still running after 9 more minutes when the device time ran out: not measured
# (docs/phase_diagram.md, "Conductivity 5 on a GPU"). The CPU slab at T = 0.7 (2968
# particles, its own box) took 4970 s. At T = 0.8 on this project's CPU (2026-12-18,
# `--set 'temperatures=[0.8]' --set 'M=[0.0]' --set replicas=2 --device cpu`, 3194
# particles, its own box; 7590 s of stepping a replica, one a core): both ok, liquid -0.21 %,
# vapour +2.16 +- 0.15 % (docs/phase_diagram.md, "The vapour at T = 0.8 with m = 0.125").
#
#   warpvdw run benchmarks/coexistence/vapour_0.7_k5.yaml --out runs/vapour_0.7_k5 --device cuda
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: the vapour at T = 0.65-0.75, m = 0.125, conductivity 5 (RKL2), M = 0 and 1

scene:
  name: slab
  n_particles: auto         # one box for the grid, sized for a bulk plateau at T = 0.75
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.125
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 5.0
  conduction_scheme: sts
  pressure_tensor: false
  seed: 0

temperatures: [0.65, 0.7, 0.75]
M: [0.0, 1.0]
replicas: 4

equilibration_steps: 3000
steps: 7000
sample_every: 100
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
retry_unstable: 1           # a replica that freezes is run again at half the step

device: auto
