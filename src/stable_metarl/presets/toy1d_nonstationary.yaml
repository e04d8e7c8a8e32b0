# Non-stationary Toy1D: 600-step episodes whose goal changes every 200 steps. The encoder reads
# the whole episode but decodes only the recent window (a whole-episode target would mix tasks).
env:
  name: toy1d-nonstationary
  group: declared
encoder:
  latent_dim: 1
  num_clusters: 4
  window: 16
  objective: em
  decode: window
  reward_change_scale: 5.0
sac:
  gamma: 0.9  # the dense rewards make the greedy step optimal (the toy1d preset)
train:
  epochs: 40
  tasks_per_epoch: 10
  initial_epochs: 5
  warmup_actions: persistent
  recon_steps: 128
  policy_steps: 1024
  eval_interval: 2
