# Toy2D with the C4 symmetry: goals in the disc of radius 10, trained in one quadrant, tested in
# the other three (OOD). A 2-D latent; 4 clusters = one orbit of C4.
# encoder.hidden 128: with 64 units the equivariant ELBO does not fit the held-action warm-up
# data (reconstruction after 1200 steps: 20.3 against 4.7 with 128; benchmarks/probes/elbo_fit.py).
# Made with the recipe before the fast Toy1D one (encoder lr 1e-3, no reward-gradient input,
# no pretraining, 5 warm-up epochs, 60 epochs, 128 ELBO steps and 1024 SAC updates per epoch):
# a pilot of the fast recipe is in docs/findings.md.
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
