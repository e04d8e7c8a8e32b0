# Half-cheetah target velocity on a short budget (13 epochs x 20 tasks x 200 steps = 52 k env
# steps): a check that the pipeline runs on MuJoCo, far from the reference's millions of steps;
# no method learns a gait at this budget, the oracle included (docs/findings.md).
# HalfCheetah has no symmetry: STABLE is the TIGR-style agent here.
env:
  name: cheetah-vel
encoder:
  window: 16
  num_clusters: 2
  decode: episode
  reward_change_scale: 0.0
  reward_gradient_scale: 0.0
  lr: 1.0e-3
sac:
  gamma: 0.99
train:
  epochs: 13
  initial_epochs: 2
  warmup_actions: policy
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 1
