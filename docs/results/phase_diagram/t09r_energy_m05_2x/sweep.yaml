# benchmarks/coexistence/conduction_cpu.yaml with --set M=[0.0, 1.0] scene.capillary_form=energy scene.mass=0.5 scene.box=[127.6496, 12.0] replicas=4
description: one slab at T = 0.9, conductivity 5 (RKL2); --set scene.conductivity
  to compare
scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.5
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 5.0
  conduction_scheme: sts
  pressure_tensor: false
  seed: 0
  capillary_form: energy
  box:
  - 127.6496
  - 12.0
temperatures:
- 0.9
M:
- 0.0
- 1.0
replicas: 4
equilibration_steps: 3000
steps: 6000
sample_every: 100
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
device: cpu
