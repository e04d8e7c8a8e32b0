# Toy1D-multi's velocity family alone (train/test v in (0, 1], OOD mirrored): toy1d_multi with
# one task channel, so that a comparison shows what sharing an agent with the goal family costs.
env:
  name: toy1d-velocity
encoder:
  symlog_rewards: true
  lr: 1.0e-3
  reward_gradient_scale: 0.0
train:
  epochs: 60
  initial_epochs: 5
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
