# quick.yaml: the smallest sweep that shows liquid-vapour separation.
#
#   warpvdw validate sweeps/quick.yaml          # check it, run nothing
#   warpvdw run sweeps/quick.yaml --out runs/quick
#   warpvdw status runs/quick
#   warpvdw analyze runs/quick --out runs/quick/report
#
# Sized for a laptop: about 30 s on one CPU core (Warp's CPU device is
# single-threaded). Copy this file and edit it; `warpvdw validate` lists every
# problem (key, value and what is allowed) before anything runs.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1, particle mass 1, so the critical
# point is T_c = 32/27 ~ 1.185, rho_c = 2/3, and close packing is rho = 1/b = 2.

description: quench of a homogeneous van der Waals fluid to two temperatures

# The scene and its parameters (any field of warpvdw.scenes.SceneParameters,
# except temperature / M, which come from the grid below, and the run
# settings, which are top-level keys further down).
scene:
  name: quench              # quench | slab | droplet | bubble
  n_particles: 300          # particles per replica
  mean_density: 0.6         # mass density of the box; must satisfy rho b < 1 (< 2)
  aspect_ratio: 2.0         # box length along x / the other lengths: 31.6 x 15.8 here
                            # (every box length must be >= 2H)
  h: 2.5                    # support radius of the repulsive kernel
  H: 5.0                    # support radius of the cohesive kernel (H >= h; typically 2h)
  eta: 0.1                  # shear viscosity (more damps the spinodal growth: slower)
  conductivity: 2.0         # heat conduction; the quench needs it (> 0) to phase separate
  initial_temperature: 1.5  # the fluid is first equilibrated above T_c, then quenched
  seed: 0                   # replica k uses seed + k, whatever batch it runs in

# The grid: every temperature x every M x `replicas` independent replicas.
# Each axis is a list, a single number, {start, stop, num} (evenly spaced,
# both ends included) or {start, stop, step}.
temperatures: [0.75, 0.8]   # thermostat targets (> 0; T >= T_c is allowed: no coexistence)
M: [1.0]                    # gradient coefficient of the capillary tensor (>= 0; 0 = off)
replicas: 2

# Run settings.
equilibration_steps: 100    # steps at initial_temperature before the quench
steps: 2000                 # production steps at the target temperature
sample_every: 50            # steps between time-series samples (<= steps)
integrator: verlet          # verlet (2nd order, symplectic) | rk4 (the paper's)
dt: 0.05                    # time step
precision: float32          # float32 | float64

device: auto                # auto (CUDA if present, else cpu) | cpu | cuda | cuda:N
# batch_size: 64            # most replicas per batch; default: 64 on CPU, about
                            # 4 million particles' worth on a GPU
