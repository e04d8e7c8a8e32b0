# Toy1D (the report's main environment): goals in (0, 25] for training, mirrored goals for OOD.
env:
  name: toy1d
  group: declared
encoder:
  latent_dim: 1
  num_clusters: 4
  window: 8
train:
  epochs: 60
  tasks_per_epoch: 20
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 2
