# Half-cheetah target velocity on a short budget (13 epochs x 20 tasks x 200 steps = 52 k env
# steps): a check that the pipeline runs on MuJoCo, far from the reference's millions of steps.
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
