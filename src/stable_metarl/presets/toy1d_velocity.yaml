# Toy1D-multi's velocity family alone (train/test v in (0, 1], OOD mirrored): the toy1d_multi
# preset with one task channel, so that a comparison with Toy1D-multi's velocity tasks shows what
# sharing one agent with the goal family costs.
env:
  name: toy1d-velocity
  group: declared
encoder:
  latent_dim: 1
  num_channels: 1
  num_clusters: 4
  window: 8
  objective: em
  decode: trajectory
  reward_change_scale: 5.0
  symlog_rewards: true
sac:
  gamma: 0.9
train:
  epochs: 60
  tasks_per_epoch: 20
  initial_epochs: 5
  warmup_actions: persistent
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 2
