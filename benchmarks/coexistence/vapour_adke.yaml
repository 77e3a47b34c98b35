# Vapour resolution at low temperature for docs/phase_diagram.md: what resolves the vapour
# at T = 0.6 and 0.7 (rho_g = 0.0156, 0.0367), here the ADKE adaptive h (h0 = 3, h_i <= 2 h0, floor 0.011).
# The same slab set-up as benchmarks/coexistence/phase_diagram_k05.yaml (m = 0.25, h = 3: floor 0.044),
# sized for T = 0.7. GPU-sized.
#
#   warpvdw run benchmarks/coexistence/vapour_adke.yaml --out runs/vapour_adke --device cuda

description: low-temperature vapour resolution, the ADKE adaptive h (h0 = 3, h_i <= 2 h0, floor 0.011)

scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.25
  h: 3.0
  H: 6.0
  adaptive_h: true
  eta: 0.5
  conductivity: 0.5
  pressure_tensor: false
  seed: 0

temperatures: [0.6, 0.7]
M: [1.0]
replicas: 4

equilibration_steps: 1000
steps: 9000
sample_every: 225
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
device: auto
