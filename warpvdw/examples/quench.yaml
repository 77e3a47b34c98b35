# quench.yaml: the paper's experiment. Homogeneous fluid at T = 1.5 quenched
# into the two-phase region; the spinodal decomposition is followed by the
# particle-density histogram, whose two peaks move toward the coexisting
# densities as the domains coarsen. Sized for a CPU: measured on this
# project's 2-core Intel Xeon (2026-12-16, the cell list), 26 s with the
# default one worker process per core, 43 s with --workers 1.
#
#   warpvdw validate sweeps/quench.yaml
#   warpvdw run sweeps/quench.yaml --out runs/quench
#   warpvdw analyze runs/quench --out runs/quench/report   # density_histograms.png
#
# A quench gives histograms, not coexistence numbers: its domains are still
# coarsening when the run ends, so its replicas are judged (status
# coarsening / not_separated / ...) and the coexistence curve itself comes
# from the slab (sweeps/phase_diagram.yaml, docs/phase_diagram.md).
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: quenches from T = 1.5 to three temperatures, density histograms

scene:
  name: quench
  n_particles: auto         # 400 per replica
  mean_density: 0.6         # inside the spinodal at every T below
  aspect_ratio: 2.0         # a long box gives planar interfaces
  eta: 0.1                  # low viscosity: faster spinodal growth
  conductivity: 2.0         # the quench needs heat conduction to phase separate
  initial_temperature: 1.5
  histogram_bins: 60
  seed: 0

temperatures: [0.6, 0.8, 1.0]
M: [1.0]
replicas: 2

equilibration_steps: 200
steps: 4000
sample_every: 100           # the density histogram averages the last quarter
integrator: verlet
dt: auto
precision: float32

device: auto
