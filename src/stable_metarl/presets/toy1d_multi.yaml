# Toy1D-multi (broad, non-parametric): a goal family and a target-velocity family, which the
# task channel c (2 channels) should separate. The library's recipe, with:
# - symlog rewards: goal rewards reach ~25 and velocity rewards ~2, and with raw rewards the
#   mixture spends both channels on goals (channel separation 0.99 with symlog against 0.74
#   without; benchmarks/probes/elbo_fit.py toy1d_multi);
# - the channel balance: without it one channel took both families once its decoder fitted
#   both, and the velocity family fell back (docs/findings.md, "The recipe on Toy1D-multi and
#   the non-stationary Toy1D: pilots");
# - 48 epochs (192 k env steps): at 24 the goal family is still climbing (same section).
# Evaluated with the mean action: sampled actions cost even the oracle 0.14-0.17 on the velocity
# family ("Sampled actions cost the oracle too").
env:
  name: toy1d-multi
encoder:
  num_channels: 2
  symlog_rewards: true
  channel_balance: 1.0
train:
  epochs: 48
