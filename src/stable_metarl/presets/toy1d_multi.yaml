# Toy1D-multi (broad, non-parametric): a goal family and a target-velocity family; the task
# channel c (2 channels) should separate them. Otherwise the Toy1D recipe, plus symlog rewards:
# goal rewards reach ~25 and velocity rewards ~2, so with raw rewards the reconstruction is the
# goal family's, and the mixture used both channels for goals (python benchmarks/elbo_fit.py
# toy1d_multi [encoder.symlog_rewards=false]: q(c) per family after 800 ELBO steps on the warm-up
# data, seed 1: 0.98/0.02 and 0.00/1.00 (separation 0.99) with symlog, 0.54/0.46 and 0.06/0.94
# (0.74) without; one run on the old preset put both families on channel 0).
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
  symlog_rewards: true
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
