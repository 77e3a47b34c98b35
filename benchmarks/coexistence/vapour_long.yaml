# vapour_long.yaml: benchmarks/coexistence/phase_diagram_k05.yaml where its vapour was still relaxing
# (T = 0.8-1.15), run 3.7x longer (t = 345 + 690 instead of 40 + 239), 3 replicas.
# GPU-sized (estimated 8 min on one H200); never run there. Superseded by conduction_5.yaml:
# on a CPU (docs/phase_diagram.md, 2026-12-17) this file's conductivity, 0.5, biases the
# vapour at T = 0.9-1.0 by -4 to -6 % however long it runs.
#
#   warpvdw run benchmarks/coexistence/vapour_long.yaml --out runs/vapour_long --device cuda
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: direct-coexistence slabs at T = 0.8-1.15 run 3.7x longer, M = 0 and 1

scene:
  name: slab
  n_particles: auto         # one box for the grid, sized so that both phases hold
                            # a bulk plateau at T = 1.15 (8266 particles, 162 x 20)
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
  conductivity: 0.5         # evens the temperature; 0.5 keeps the step acoustic-sized
  pressure_tensor: false    # no surface tension: it would cost more than the steps
  seed: 0

temperatures: [0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15]
M: [0.0, 1.0]               # M must not move the bulk densities: a check
replicas: 3

equilibration_steps: 8000   # t = 345 at the resolved step: the vapour relaxes slowly
steps: 16000                # t = 690; the verdicts and averages use the last half
sample_every: 200           # 81 samples, 41 in the averaging window
integrator: verlet
dt: auto                    # 0.0432 for this grid (conduction-limited; the
                            # acoustic limit, 0.070 here, is set by the liquid of T >= 0.8)
precision: float32
checkpoint_every: 8         # samples between checkpoints (resume after a kill)

device: auto
