# Toy1D-multi (broad, non-parametric): a goal family and a target-velocity family, which the
# task channel c (2 channels) should separate. Symlog rewards: goal rewards reach ~25 and velocity
# rewards ~2, and with raw rewards the mixture spends both channels on goals (channel separation
# 0.99 with symlog against 0.74 without; benchmarks/probes/elbo_fit.py toy1d_multi).
# The recipe before the fast Toy1D one (see toy2d_c4.yaml), which alone did not help here. With
# encoder.channel_balance=1 and 48 epochs it did, on three fresh seeds (docs/findings.md, "The
# whole recipe with the channel balance on fresh seeds 90-92"); the suite's rows are this
# preset's until they are rerun with that one.
env:
  name: toy1d-multi
encoder:
  num_channels: 2
  symlog_rewards: true
  lr: 1.0e-3
  reward_gradient_scale: 0.0
train:
  epochs: 60
  initial_epochs: 5
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
