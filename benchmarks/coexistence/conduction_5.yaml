# conduction_5.yaml: phase_diagram_k05.yaml (conductivity 0.5) with heat conduction ten times faster
# (conductivity 5, RKL2 super-time-stepped so that the step stays acoustic-sized), over
# T = 0.5-1.1 in the box that T = 1.1 needs (T = 1.15 needs 162 x 20, 2.3x the particles),
# 4 replicas, t = 272 + 634. Why: on a CPU (docs/phase_diagram.md, 2026-12-17) the slab at
# T = 0.9 gave a liquid 0.47 % and a vapour 4.9-5.8 % below the exact binodal at conductivity
# 0.5, 0.17 % and 0.7 % at 2, 0.04 % and +0.3 % above at 5: the bias taken for SPH's
# resolution is slow heat transport. GPU-sized: with `--set replicas=2` (40 replicas of 3629
# particles, 20000 steps, 4 RKL2 stages) 382 s on one NVIDIA H100 80GB (2026-12-17); that run
# is sweeps/phase_diagram.yaml now (docs/phase_diagram.md, "Conductivity 5 on a GPU"). With
# 4 replicas as written: not yet run (est. 6-13 min: the GPU was far from full at 2).
#
#   warpvdw run benchmarks/coexistence/conduction_5.yaml --out runs/conduction_5 --device cuda
#   warpvdw analyze runs/conduction_5 --out runs/conduction_5/report
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: direct-coexistence slabs from T = 0.5 to 1.1 with conductivity 5 (RKL2), M = 0 and 1

scene:
  name: slab
  n_particles: auto         # one box for the grid, sized so that both phases hold
                            # a bulk plateau at T = 1.1 (3629 particles, 108.5 x 13.6)
  aspect_ratio: 8.0         # long in x; the short side stays >= 2H
  slab_fraction: 0.4
  # Resolution: the vapour counts only above 1.5 x the density floor
  # m W(0, h) = 5 m / (pi h^2) = 0.044 here, i.e. from T = 0.8 up (rho_g =
  # 0.072); below, its vapour_status is floor_limited. docs/phase_diagram.md
  # measures lighter particles, a longer h and ADKE for T = 0.6-0.7.
  mass: 0.25
  h: 3.0
  H: 6.0                    # H = 2h (Nugent and Posch)
  eta: 0.5                  # damps the sound modes of the slab
  conductivity: 5.0         # fast heat transport: at 0.5 the liquid ran 0.45 % and the vapour 5 % low
  conduction_scheme: sts    # RKL2 super-time-stepping: the step stays acoustic-sized
  pressure_tensor: false    # no surface tension: it would cost more than the steps
  seed: 0

temperatures: [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1]
M: [0.0, 1.0]               # M must not move the bulk densities: a check
replicas: 4

equilibration_steps: 6000   # t = 272 at the resolved step
steps: 14000                # t = 634; the verdicts and averages use the last half
sample_every: 200           # 71 samples, 36 in the averaging window
integrator: verlet
dt: auto                    # 0.0453 for this grid (acoustic-limited: the liquid of T = 0.5)
precision: float32
checkpoint_every: 8         # samples between checkpoints (resume after a kill)

device: auto
