# Half-cheetah target velocity on a short budget (13 epochs x 20 tasks x 200 steps = 52 k env
# steps): a check that the pipeline runs on MuJoCo, far from the reference's millions of steps.
# At this budget no method learns a forward gait, the oracle included, with 4x the SAC updates or
# a reward scale of 1 or 5 too (benchmarks/results/suite_pilots/README.md); the reference runs'
# logs reach a return of -35 after 240-276 k (CEMRL) and 505-695 k (PEARL) env steps.
env:
  name: cheetah-vel
  group: declared
encoder:
  latent_dim: 1
  num_clusters: 2
  window: 16
  objective: em
  decode: episode
train:
  epochs: 13
  tasks_per_epoch: 20
  initial_epochs: 2
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 1
