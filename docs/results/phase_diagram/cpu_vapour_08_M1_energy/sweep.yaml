# benchmarks/coexistence/vapour_0.7_k5.yaml with --set temperatures=[0.8] M=[1.0] replicas=2 scene.capillary_form=energy
description: the vapour at T = 0.65-0.75, m = 0.125, conductivity 5 (RKL2), M = 0
  and 1
scene:
  name: slab
  n_particles: auto
  aspect_ratio: 8.0
  slab_fraction: 0.4
  mass: 0.125
  h: 3.0
  H: 6.0
  eta: 0.5
  conductivity: 5.0
  conduction_scheme: sts
  pressure_tensor: false
  seed: 0
  capillary_form: energy
temperatures:
- 0.8
M:
- 1.0
replicas: 2
equilibration_steps: 3000
steps: 7000
sample_every: 100
integrator: verlet
dt: auto
precision: float32
checkpoint_every: 8
retry_unstable: 1
device: auto
