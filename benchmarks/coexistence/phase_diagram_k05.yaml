# phase_diagram_k05.yaml: sweeps/phase_diagram.yaml as it ran on 2026-12-15, at heat
# conductivity 0.5 (superseded by conductivity 5 on 2026-12-17, see docs/phase_diagram.md):
# the coexistence curve of the 2D van der Waals fluid by
# direct coexistence in slab geometry, from T = 0.5 to 0.97 T_c. GPU-sized.
#
#   warpvdw validate benchmarks/coexistence/phase_diagram_k05.yaml
#   warpvdw run benchmarks/coexistence/phase_diagram_k05.yaml --out runs/phase_diagram_k05 --device cuda
#   warpvdw analyze runs/phase_diagram_k05 --out runs/phase_diagram_k05/report
#
# Measured (docs/phase_diagram.md): 388 s wall on one NVIDIA H200 (2026-12-15,
# warp-lang 1.19.0), 132 replicas of 8266 particles, 7000 steps. The liquid
# branch is within 0.7 % of the exact binodal at every T; the vapour is
# resolved only at T = 0.8 and 1.15 (below 0.8 it is floor_limited, at
# 0.85-1.1 still relaxing after t = 280: not_equilibrated), so the critical
# point is refused. A longer run (`steps`) is what the vapour needs.
# A run that is interrupted resumes from its checkpoints: run the same command
# again. Several GPUs: start a Dask cluster with one worker per GPU, each
# offering one unit of the GPU resource, and pass its address:
#
#   dask scheduler &
#   CUDA_VISIBLE_DEVICES=0 dask worker tcp://HOST:8786 --nthreads 1 --resources GPU=1 &
#   CUDA_VISIBLE_DEVICES=1 dask worker tcp://HOST:8786 --nthreads 1 --resources GPU=1 &
#   warpvdw run benchmarks/coexistence/phase_diagram_k05.yaml --out runs/pd --scheduler tcp://HOST:8786
#
# (or `--workers N` for a local cluster of N processes, one GPU each).
#
# Direct coexistence: a liquid slab between two vapour layers, started at the
# exact coexistence densities of each temperature and held there by the
# thermostat; the densities are the bulk plateaus of the SPH density field
# (warpvdw.scenes.coexistence), judged per replica before they count.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: direct-coexistence slabs from T = 0.5 to 1.15, M = 0 and 1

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

temperatures: [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15]
M: [0.0, 1.0]               # M must not move the bulk densities: a check
replicas: 6

equilibration_steps: 1000   # t = 40 at the resolved step
steps: 6000                 # t = 239; the verdicts and averages use the last half
sample_every: 150           # 41 samples, 21 in the averaging window
integrator: verlet
dt: auto                    # 0.0399 for this grid (acoustic-limited)
precision: float32
checkpoint_every: 8         # samples between checkpoints (resume after a kill)

device: auto
