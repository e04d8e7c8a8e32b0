# Toy2D with the C4 symmetry: goals in the disc of radius 10, trained in one quadrant, tested
# in the other three (OOD). The Toy1D recipe (EM objective, whole-episode decoding, reward
# change input, held-action warm-up) with a 2-D latent; 4 clusters = one orbit of C4.
env:
  name: toy2d-c4
  group: declared
encoder:
  latent_dim: 2
  num_clusters: 4
  window: 8
  objective: em
  decode: trajectory
  reward_change_scale: 5.0
train:
  epochs: 60
  tasks_per_epoch: 20
  initial_epochs: 5
  warmup_actions: persistent
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 2
