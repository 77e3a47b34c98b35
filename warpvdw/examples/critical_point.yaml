# critical_point.yaml: the coexistence curve near T_c and the critical point, on a CPU.
# Five temperatures from 0.9 to 1.1, two replicas each, all in one box (the one
# `n_particles: auto` sizes for T = 1.1: 3206 particles, 102 x 12.75), heat conductivity 5
# integrated with RKL2 super-time-stepping (the step stays acoustic-sized).
#
#   warpvdw validate sweeps/critical_point.yaml
#   warpvdw run sweeps/critical_point.yaml --out runs/critical_point
#   warpvdw analyze runs/critical_point --out runs/critical_point/report
#
# Measured on this project's 2-core Intel Xeon (2026-12-17, the default one worker process
# per core, two batches of five replicas): 8094.5 s wall (two CI runs shared the cores for
# 13 min of it), 3.6e4 particle-steps/s for the whole run. What it gave
# (docs/phase_diagram.md, "Near T_c with two replicas"; docs/results/phase_diagram/cpu_near_tc/):
# all ten replicas ok in both phases, the liquid within 0.08 % and the vapour within 2.2 %
# of the exact binodal, and the corrected critical fit accepted at T_c = 1.1891 +- 0.0018
# (+0.33 %) and rho_c = 0.6604 +- 0.0032 (-0.94 %). With five temperatures the fit's
# leave-one-out check cannot be made (it says so). A run that is interrupted resumes from
# its checkpoints: run the same command again. Not timed on a GPU.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: slabs at T = 0.9-1.1, conductivity 5 (RKL2), two replicas, for the critical fit

scene:
  name: slab                # liquid slab between vapour, interfaces normal to x
  n_particles: auto         # the box the hottest temperature needs, for every temperature
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.25                # density floor m W(0, h) resolves every vapour here
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 5.0         # at 0.5 the liquid is 0.46 % and the vapour 4-6 % light
  conduction_scheme: sts    # RKL2
  pressure_tensor: false
  seed: 0

temperatures: [0.9, 0.95, 1.0, 1.05, 1.1]
M: [0.0]
replicas: 2

equilibration_steps: 3000
steps: 6000
sample_every: 100
integrator: verlet
dt: auto                    # 0.0870 here: the acoustic limit at safety 0.5
precision: float32
checkpoint_every: 8

device: cpu
