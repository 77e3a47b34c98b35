# Vapour resolution at low temperature for docs/phase_diagram.md: what resolves the vapour
# at T = 0.6 and 0.7 (rho_g = 0.0156, 0.0367), here a longer h (h = 4.2, H = 8.4, floor 0.023).
# The same slab set-up as benchmarks/coexistence/phase_diagram_k05.yaml (m = 0.25, h = 3: floor 0.044),
# sized for T = 0.7. GPU-sized.
#
#   warpvdw run benchmarks/coexistence/vapour_h_4.2.yaml --out runs/vapour_h_4.2 --device cuda

description: low-temperature vapour resolution, a longer h (h = 4.2, H = 8.4, floor 0.023)

scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.25
  h: 4.2
  H: 8.4
  adaptive_h: false
  eta: 0.5
  conductivity: 0.5
  pressure_tensor: false
  seed: 0

temperatures: [0.6, 0.7]
M: [1.0]
replicas: 4

equilibration_steps: 500
steps: 4000
sample_every: 100
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
device: auto
