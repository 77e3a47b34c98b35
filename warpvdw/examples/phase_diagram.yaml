# phase_diagram.yaml: the coexistence curve of the 2D van der Waals fluid by direct
# coexistence in slab geometry, from T = 0.5 to 1.1 (0.93 T_c), M = 0 and 1. GPU-sized.
#
#   warpvdw validate sweeps/phase_diagram.yaml
#   warpvdw run sweeps/phase_diagram.yaml --out runs/phase_diagram --device cuda
#   warpvdw analyze runs/phase_diagram --out runs/phase_diagram/report
#
# Measured (docs/phase_diagram.md, "Conductivity 5 on a GPU"): 382 s wall on one NVIDIA
# H100 80GB (2026-12-17, warp-lang 1.19.0), 40 replicas of 3629 particles, 20000 steps
# (the batches 186 s and 184 s). All 40 replicas ok; the liquid within 0.26 % of the exact
# binodal at every T and M; the vapour resolved at T = 0.85-1.1 (within 2.9 %), not below
# (floor_limited: at m = 0.25 the vapour needs rho_g >= 0.066); the critical point accepted
# for M = 1 (T_c 1.1864 +- 0.0015, rho_c 0.6582 +- 0.0019), refused for M = 0 (unstable
# when T = 1.1 is left out). M = 1 lowers the liquid by 0.02-0.27 % (all T; at T = 0.9-1.1
# within 2.2 errors of this box's continuum limit, -0.04 to -0.12 %) and the vapour by
# up to 3.4 % (T = 0.85-1.0); `warpvdw analyze`'s test (shift_with_M.csv) finds that beyond
# the errors at 3 of 16 points, at none family-wise: two replicas test it weakly. The vapour's shift is
# the discrete capillary term's own (benchmarks/coexistence/mean_field.py gives it in the
# continuum limit), so read coexistence densities at M = 0 (docs/phase_diagram.md).
# `--set scene.capillary_form=energy` uses the force of the capillary energy instead (at
# T = 0.9 on a CPU: vapour +0.5 % at M = 1 against the tensor's -2.7 %; at 1.0 -0.35 %
# against -1.35 %, both at m = 0.25); not yet run on this grid on a GPU, so its time here is
# not measured.
# The lower vapour needs lighter particles: benchmarks/coexistence/vapour_0.7_k5.yaml
# (m = 0.125) resolves it at T = 0.7 and 0.75. T = 1.15 needs a box 2.3x larger
# (benchmarks/coexistence/phase_diagram_k05.yaml ran it at conductivity 0.5).
#
# A run that is interrupted resumes from its checkpoints: run the same command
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
# Direct coexistence: a liquid slab between two vapour layers, started at the
# exact coexistence densities of each temperature and held there by the
# thermostat; the densities are the bulk plateaus of the SPH density field
# (warpvdw.scenes.coexistence), judged per replica before they count.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: direct-coexistence slabs from T = 0.5 to 1.1, conductivity 5 (RKL2), M = 0 and 1

scene:
  name: slab
  n_particles: auto         # one box for the grid, sized so that both phases hold
                            # a bulk plateau at T = 1.1 (3629 particles, 108.5 x 13.6)
  aspect_ratio: 8.0         # long in x; the short side stays >= 2H
  slab_fraction: 0.4
  # Resolution: the vapour counts only above 1.5 x the density floor
  # m W(0, h) = 5 m / (pi h^2) = 0.044 here, i.e. from T = 0.85 up (rho_g =
  # 0.096); below, its vapour_status is floor_limited.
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
replicas: 2

equilibration_steps: 6000   # t = 272 at the resolved step
steps: 14000                # t = 634; the verdicts and averages use the last half
sample_every: 200           # 71 samples, 36 in the averaging window
integrator: verlet
dt: auto                    # 0.0453 for this grid (acoustic-limited: the liquid of T = 0.5)
precision: float32
checkpoint_every: 8         # samples between checkpoints (resume after a kill)

device: auto
