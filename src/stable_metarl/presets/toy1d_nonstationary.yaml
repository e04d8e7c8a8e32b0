# Non-stationary Toy1D: 600-step episodes whose goal changes every 200 steps. The GRU reads the
# whole episode; the decoders reconstruct random steps of the current segment, past and future
# (`segment`, the non-stationary form of Toy1D's `trajectory`: the belief must predict where the
# rewards of this task will be, not only explain the last few steps), and two equivariant ReLU
# layers read each transition before the GRU. Seed 0 with `decode: window` and no input layers
# (the preset before): IQM test 0.205, OOD -0.527, its ELBO reconstruction stuck at 80-130; each
# change alone: test 0.195 (segment) and -0.007 (input layers). Both: the pilots' README
# (benchmarks/results/suite_pilots) and benchmarks/results/regression_probe for why.
env:
  name: toy1d-nonstationary
  group: declared
encoder:
  latent_dim: 1
  num_clusters: 4
  window: 16
  objective: em
  decode: segment
  input_layers: 2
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
