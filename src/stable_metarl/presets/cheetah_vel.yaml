# Half-cheetah target velocity, v* in [0, 3] for training and test, (3, 4] OOD, to 300 k env
# steps (75 epochs x 20 tasks x 200 steps), the budget at which the logged CEMRL runs pass -35.
# HalfCheetah has no symmetry: STABLE is the TIGR-style agent here.
# encoder.state_loss_weight 0.01: cheetah-vel's tasks differ only in their rewards, and at weight 1
# the state decoder's error (about 13 against the reward's 0.3) decided what z encoded: the
# posterior carried no v* and the return stayed near -200 (docs/findings.md).
# pearl.kl_weight 4e-5: PEARL's encoder learns from the critic's Bellman error plus this weight
# times its KL. Cheetah rewards are about 10x smaller than Toy1D's, so at the toy 0.004 the KL
# outweighed the critic loss 5x and the posterior stayed near the prior (test -118 at 500 k);
# 4e-5 gives the reference's balance (its KL 0.1 with rewards x5, against x0.1 here): -44.
env:
  name: cheetah-vel
encoder:
  window: 16
  num_clusters: 2
  decode: episode
  reward_change_scale: 0.0
  reward_gradient_scale: 0.0
  lr: 1.0e-3
  state_loss_weight: 0.01
sac:
  gamma: 0.99
train:
  epochs: 75
  initial_epochs: 2
  warmup_actions: policy
  eval_interval: 5
pearl:
  kl_weight: 4.0e-5
