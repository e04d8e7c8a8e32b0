# Toy1D-multi (broad, non-parametric): a goal family and a target-velocity family; the task
# channel c (2 channels) should separate them. Otherwise the Toy1D recipe.
env:
  name: toy1d-multi
  group: declared
encoder:
  latent_dim: 1
  num_channels: 2
  num_clusters: 4
  window: 8
  objective: em
  decode: trajectory
  reward_change_scale: 5.0
sac:
  gamma: 0.9  # the dense rewards make the greedy step optimal (the toy1d preset)
train:
  epochs: 60
  tasks_per_epoch: 20
  initial_epochs: 5
  warmup_actions: persistent
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 2
