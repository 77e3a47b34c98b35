# gradient_M.yaml: interface width against the gradient coefficient M (paper
# fig. 6): a planar liquid slab at T = 0.8 for M = 1, 8 and 21. Square-gradient
# theory gives a width growing as sqrt(M) and a surface tension
# ~ M drho^2 / (3 w).
#
#   warpvdw run sweeps/gradient_M.yaml --out runs/gradient_M
#   warpvdw analyze runs/gradient_M --out runs/gradient_M/report   # interface.csv, interface_width.png
#
# Measured on this project's 2-core Intel Xeon (2026-12-16, default one worker
# process per core, `warpvdw run` start to end): 1658 s. 24 replicas of 1600
# particles for 10200 steps, so a GPU (`--device cuda`) is the better device; not
# yet timed there. What it gives (docs/results/gradient_M/): the width at M = 1
# (2.07 +- 0.02) and M = 8 (1.86 +- 0.03), 8 of 8 replicas each; at M = 21 no
# flat liquid bulk (7 replicas, the deeper half 2.5-2.9 % denser than the edge), 1
# unstable, so the exponent of w = c M^p is refused (it needs widths at >= 3 M).
# The width does not grow as sqrt(M) between M = 1 and 8 here.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185.

description: slab interface width and surface tension vs M at T = 0.8

scene:
  name: slab                # liquid slab between vapour, interfaces normal to x
  n_particles: 1600
  mean_density: 0.6         # sets the box size (with aspect_ratio): 179 x 14.9 here
  aspect_ratio: 12.0        # long in x (179 x 14.9): a 72-long slab, flat inside at M = 1
                            # and 8 (at 4.0 it was not at M = 8); every box length
                            # must be >= 2H
  slab_fraction: 0.4        # share of the box length filled by liquid at the start
  h: 2.5
  H: 5.0
  eta: 0.1
  conductivity: 2.0
  vapour_floor_factor: 1.1  # vapour starts at >= 1.1 x the density floor m W(0, h)
  seed: 0

temperatures: 0.8           # a single number is a one-value axis
M: [1.0, 8.0, 21.0]         # all M > 0: one compiled effect set, batched together
replicas: 8

equilibration_steps: 200    # the slab starts at coexistence densities: short settle
steps: 10000
sample_every: 100
integrator: verlet
dt: 0.04                    # below every start's recommended step (0.046-0.053 over
                            # seeds 0-7; `dt: auto` probes seed 0 only: 0.052)
precision: float32

device: auto
