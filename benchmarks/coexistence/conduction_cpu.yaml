# conduction_cpu.yaml: one slab at T = 0.9 in the box that T = 0.9 needs (1783 particles,
# 60.4 x 12; m = 0.25, h = 3 as sweeps/phase_diagram.yaml), for how the coexistence
# densities depend on the heat conductivity. CPU-sized: 3000 + 6000 steps took 589-684 s on
# one core of this project's 2-core Xeon (2026-12-17) at conductivity 0.5 and 2.
#
#   warpvdw run benchmarks/coexistence/conduction_cpu.yaml --out runs/k5 --device cpu
#   warpvdw run benchmarks/coexistence/conduction_cpu.yaml --out runs/k05 --device cpu \
#       --set scene.conductivity=0.5
#
# docs/phase_diagram.md ("Heat conduction, not resolution") gives what each gave.
# Units are reduced: a = 2, b = 0.5, k_b = 1: T_c = 32/27 ~ 1.185, rho_c = 2/3.

description: one slab at T = 0.9, conductivity 5 (RKL2); --set scene.conductivity to compare

scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.25
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 5.0
  conduction_scheme: sts    # RKL2: the step stays acoustic-sized whatever the conductivity
  pressure_tensor: false
  seed: 0

temperatures: [0.9]
M: [0.0]
replicas: 1

equilibration_steps: 3000
steps: 6000
sample_every: 100
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8

device: cpu
