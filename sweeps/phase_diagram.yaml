# phase_diagram.yaml: the coexistence curve of the 2D van der Waals fluid,
# GPU-sized: 11 temperatures x 3 M x 16 replicas = 528 replicas of 6400
# particles (3.4 million particles; on an 80 GB GPU each effect set - M = 0
# and M > 0 - runs as one batch).
#
#   warpvdw validate sweeps/phase_diagram.yaml
#   warpvdw run sweeps/phase_diagram.yaml --out runs/phase_diagram
#   warpvdw analyze runs/phase_diagram --out runs/phase_diagram/report
#
# A run that is interrupted resumes where it stopped: run the same command
# again. Several GPUs: start a Dask cluster with one worker per GPU, each
# offering one unit of the GPU resource, and pass its address:
#
#   dask scheduler &
#   CUDA_VISIBLE_DEVICES=0 dask worker tcp://HOST:8786 --nthreads 1 --resources GPU=1 &
#   CUDA_VISIBLE_DEVICES=1 dask worker tcp://HOST:8786 --nthreads 1 --resources GPU=1 &
#   warpvdw run sweeps/phase_diagram.yaml --out runs/pd --scheduler tcp://HOST:8786
#
# (or `--workers N` for a local cluster of N processes, one GPU each).
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: liquid-vapour coexistence densities from 0.5 T to near T_c, three M

scene:
  name: quench
  # The vapour density floor (DESIGN.md): a particle's density includes its own
  # kernel weight m W(0, h) = 5 m / (pi h^2), so no vapour thinner than that can
  # be seen. Light particles and a longer h lower it: m = 0.25, h = 3 give
  # 0.044, below the exact vapour density at T >= 0.75 (0.052 there; 0.016 at
  # T = 0.6, which stays floor-limited: report it as such, or use adaptive_h).
  n_particles: 6400         # per replica
  mass: 0.25
  mean_density: 0.6         # inside the spinodal at every T below (0.54..0.80 at 1.15)
  aspect_ratio: 2.0         # box 73 x 36.5: a long box gives planar interfaces
  h: 3.0
  H: 6.0                    # H = 2h (Nugent and Posch)
  eta: 0.1                  # low viscosity: faster spinodal growth
  conductivity: 2.0         # the quench needs heat conduction to phase separate
  initial_temperature: 1.5
  histogram_bins: 100
  seed: 0

# Denser near T_c, where the curve is steepest. T >= T_c is legal (the points
# then stay homogeneous, status "not_separated").
temperatures: [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15]
# M = 0 runs without the capillary term (a separate compiled effect set, so a
# separate batch); M > 0 sharpens the interfaces without moving the bulk
# densities (it should not change the coexistence curve: a check).
M: [0.0, 1.0, 4.0]
replicas: 16                # per (T, M): error bars from the replica spread

equilibration_steps: 500
steps: 40000                # t = 1000: long enough to coarsen into slabs
sample_every: 400           # the density histogram averages the last quarter
integrator: verlet
dt: 0.025                   # measured on an H100 (2026-12-13): at dt 0.05 every T = 0.5
                            # replica of this resolution (m = 0.25) froze near step 530;
                            # at 0.025 all 700 steps of that test ran clean. `dt: auto`
                            # picks 0.0475 here: too close (docs/stability.md).
precision: float32

device: auto
# batch_size: 4096          # default: about 4 million particles per batch,
                            # capped to half the free GPU memory
# cluster:                  # or pass --scheduler / --workers on the command line
#   scheduler: tcp://HOST:8786
#   gpu_resource: GPU       # each batch asks one unit of this worker resource
