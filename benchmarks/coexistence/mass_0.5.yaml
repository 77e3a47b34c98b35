# Resolution study for docs/phase_diagram.md: benchmarks/coexistence/phase_diagram_k05.yaml at twice the
# particle mass (m = 0.5: half the particles, half the neighbours, density floor 0.088),
# 4 replicas. GPU-sized.
#
#   warpvdw run benchmarks/coexistence/mass_0.5.yaml --out runs/mass_0.5 --device cuda

description: resolution study, direct-coexistence slabs at particle mass 0.5

scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.5
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 0.5
  pressure_tensor: false
  seed: 0

temperatures: [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15]
M: [0.0, 1.0]
replicas: 4

equilibration_steps: 1000
steps: 6000
sample_every: 150
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
device: auto
