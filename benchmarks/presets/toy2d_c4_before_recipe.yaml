# The toy2d_c4 preset before it took the library's recipe (docs/findings.md): what the Toy2D
# pilots of the recipe were run on, and what the archived Toy2D suite results were made with.
env:
  name: toy2d-c4
encoder:
  latent_dim: 2
  hidden: 128
  lr: 1.0e-3
  reward_gradient_scale: 0.0
train:
  epochs: 60
  initial_epochs: 5
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
