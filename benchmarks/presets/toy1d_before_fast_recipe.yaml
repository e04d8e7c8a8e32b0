# The toy1d preset before the fast recipe (docs/findings.md): what the recipe was measured against.
env:
  name: toy1d
encoder:
  lr: 1.0e-3
  reward_gradient_scale: 0.0
train:
  epochs: 60
  initial_epochs: 5
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
