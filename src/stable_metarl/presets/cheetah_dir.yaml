# Half-cheetah direction, d = +1 or -1 (forward or backward), the same tasks in every split, to
# 500 k env steps (125 epochs x 20 tasks x 200 steps), the budget at which the logged PEARL runs
# return about 900 and CEMRL about 1 600. HalfCheetah has no symmetry: STABLE is the TIGR-style
# agent here. The inference keys are cheetah-vel's: the tasks differ only in their rewards, so the
# state decoder's error is weighted down for the same reason (docs/findings.md).
env:
  name: cheetah-dir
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
  epochs: 125
  initial_epochs: 2
  warmup_actions: policy
  eval_interval: 5
