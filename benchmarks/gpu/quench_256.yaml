# quench_256.yaml: a GPU batch of 256 quench replicas of 4096 particles, the bench's shape,
# for issue 16's "whole run >= 85 % of the step": its 21 samples analyse 256 density
# fields each (~10-15 ms a replica on a CPU core), against ~0.4 s of stepping between two
# samples on an H100. Run by benchmarks/gpu/whole_run.sh with the field analyses in the
# runner's process and on worker processes (scene.analysis_workers=0 / auto). Measured on an
# H100 (2026-12-22, BENCHMARKS.md): 16.3 s whole, 6.8 s of it stepping; with --set steps=20000,
# 90.7 s, 87 % of it stepping.
#
#   warpvdw run benchmarks/gpu/quench_256.yaml --out runs/quench_256 --device cuda
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: 256 quench replicas of 4096 particles, one GPU batch, for the whole-run profile

scene:
  name: quench
  n_particles: 4096
  mean_density: 0.6         # the bench's state
  aspect_ratio: 2.0
  eta: 0.1
  conductivity: 2.0
  initial_temperature: 1.5
  histogram_bins: 60
  seed: 0

temperatures: [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.05, 1.1]
M: [1.0]
replicas: 32                # 8 x 32 = 256 replicas, one batch
batch_size: 256

equilibration_steps: 200
steps: 2000
sample_every: 100           # 21 samples
integrator: verlet
dt: auto
precision: float32

device: cuda
