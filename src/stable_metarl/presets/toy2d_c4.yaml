# Toy2D with the C4 symmetry: goals in the disc of radius 10, trained in one quadrant, tested
# in the other three (OOD). The Toy1D recipe (EM objective, whole-episode decoding, reward
# change input, held-action warm-up) with a 2-D latent; 4 clusters = one orbit of C4.
# encoder.hidden 128: with 64 units (16 copies of C4's regular representation) the equivariant
# ELBO does not fit the held-action warm-up data, and the agent's scores stayed at ~0 for 16
# epochs where the trivial group's reached 0.44. `python benchmarks/elbo_fit.py toy2d_c4 [...]`,
# reconstruction after 1200 steps: C4 with 64 units 20.3, with 128 units 4.7; trivial group 0.40.
# sac.gamma 0.9 as for Toy1D: the dense reward -|x - g| makes the greedy step optimal.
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
  hidden: 128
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
