# The toy1d preset as it was before the fast recipe (docs/findings.md), kept to time it against.
# Toy1D (the report's main environment): goals in (0, 25] for training, mirrored goals for OOD.
# What made the equivariant agent learn (benchmarks/results/toy1d_diagnostics):
# the EM objective (a confident wrong side still gets corrected), decoding the whole episode
# (the belief must predict where rewards will be), the reward change as an encoder input, and
# warm-up episodes that hold one random action (data that show the goal's side); and, a library
# default since, the sampled component's probability and log-std as policy inputs
# (train.sample_confidence: without them the policy cannot tell a prior draw at the episode start
# from a sharp posterior, learns to ignore z near x = 0, and strands small goals there).
# sac.gamma 0.9: the dense reward -|x - g| makes the greedy step optimal, so a long horizon only adds
# variance. Same seeds with 0.99 (benchmarks/results/toy1d_confidence.json against toy1d_copy_major.json):
# median test / OOD 0.894 / 0.818 against 0.929 / 0.930, and seed 2's test score fell from 0.86 to
# 0.43 after its peak (its critic loss grew 1.5 -> 19 over epochs 20-60 in the run's metrics.jsonl).
env:
  name: toy1d
  group: declared
encoder:
  latent_dim: 1
  num_clusters: 4
  window: 8
  objective: em
  decode: trajectory
  reward_change_scale: 5.0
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
