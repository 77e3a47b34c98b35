# quick.yaml: the smallest sweep that gives a coexistence curve you can trust.
#
#   warpvdw validate sweeps/quick.yaml          # check it, run nothing
#   warpvdw run sweeps/quick.yaml --out runs/quick
#   warpvdw status runs/quick
#   warpvdw analyze runs/quick --out runs/quick/report
#
# Direct coexistence in slab geometry (the standard way in molecular
# simulation): a liquid slab between two vapour layers, started at the exact
# coexistence densities, held at each temperature. Sized for a laptop.
# Measured on this project's 2-core Intel Xeon (2026-12-16, the cell list): 19 s
# with the default one worker process per core, 33 s with --workers 1
# (python benchmarks/cpu_workers.py sweeps/quick.yaml).
#
# What it shows: the liquid branch of the binodal, within about 1 % of the
# exact van der Waals densities. What it does not: the vapour. With particle
# mass 1 and h = 2.5 a vapour particle has no neighbours (the density floor
# m W(0, h) = 0.25 is above every vapour density here), so the vapour
# condenses and its density is reported as not resolved (vapour_status
# floor_limited), never as a number. sweeps/phase_diagram.yaml resolves it
# (GPU-sized). With both branches missing the critical point is refused,
# with the reason.
#
# Units are reduced: a = 2, b = 0.5, k_b = 1, particle mass 1, so the critical
# point is T_c = 32/27 ~ 1.185, rho_c = 2/3, and close packing is rho = 1/b = 2.

description: liquid-vapour coexistence of a slab at three temperatures

scene:
  name: slab                # quench | slab | droplet | bubble
  n_particles: auto         # sized so both phases hold a bulk plateau at the
                            # hottest temperature (here 366 particles, 43 x 10.8)
  aspect_ratio: 4.0         # box length along x / the other lengths
  slab_fraction: 0.4        # share of the box length filled by liquid at the start
  vapour_floor_factor: 0.0  # start the vapour at its exact density: at m = 1 it is a few
                            # lone particles that condense, the fewer the sooner
  h: 2.5                    # support radius of the repulsive kernel
  H: 5.0                    # support radius of the cohesive kernel (H >= h; typically 2h)
  eta: 0.5                  # shear viscosity: damps the sound modes of the slab
  conductivity: 2.0         # heat conduction
  seed: 0                   # replica k uses seed + k, whatever batch it runs in

# The grid: every temperature x every M x `replicas` independent replicas.
# Each axis is a list, a single number, {start, stop, num} (evenly spaced,
# both ends included) or {start, stop, step}.
temperatures: [0.6, 0.65, 0.7]
M: [1.0]                    # gradient coefficient of the capillary tensor (>= 0; 0 = off)
replicas: 2

# Run settings. Every time average (and the equilibrium verdict) is over the
# second half of the samples: here 21 samples of the last 1000 steps.
equilibration_steps: 1000   # the slab starts at coexistence; its vapour condenses
steps: 1600                 # production steps at the target temperature
sample_every: 40            # steps between samples (the verdicts need >= 8 in the window)
integrator: verlet          # verlet (2nd order, symplectic) | rk4 (the paper's)
dt: auto                    # the stable step of every active effect (here acoustic, 0.033)
precision: float32          # float32 | float64

device: auto                # auto (CUDA if present, else cpu) | cpu | cuda | cuda:N
