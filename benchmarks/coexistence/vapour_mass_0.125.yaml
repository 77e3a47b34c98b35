# Vapour resolution at low temperature for docs/phase_diagram.md: what resolves the vapour
# at T = 0.6 and 0.7 (rho_g = 0.0156, 0.0367), here lighter particles (m = 0.125, floor 0.022).
# The same slab set-up as benchmarks/coexistence/phase_diagram_k05.yaml (m = 0.25, h = 3: floor 0.044),
# sized for T = 0.7. GPU-sized.
#
#   warpvdw run benchmarks/coexistence/vapour_mass_0.125.yaml --out runs/vapour_mass_0.125 --device cuda

description: low-temperature vapour resolution, lighter particles (m = 0.125, floor 0.022)

scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.125
  h: 3.0
  H: 6.0
  adaptive_h: false
  eta: 0.5
  conductivity: 0.5
  pressure_tensor: false
  seed: 0

temperatures: [0.6, 0.7]
M: [1.0]
replicas: 4

equilibration_steps: 1000
steps: 8000
sample_every: 200
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
device: auto
