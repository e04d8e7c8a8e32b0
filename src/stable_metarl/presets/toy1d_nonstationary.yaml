# Non-stationary Toy1D: 600-step episodes whose goal changes every 200 steps. The GRU reads the
# whole episode; the decoders reconstruct random steps of the current segment, past and future
# (`segment`: the belief must predict where this task's rewards will be), and two equivariant
# ReLU layers read each transition before the GRU (docs/findings.md has the pilots).
# The recipe before the fast Toy1D one (see toy2d_c4.yaml): its pilots here were faster early
# but not yet stable.
env:
  name: toy1d-nonstationary
encoder:
  window: 16
  decode: segment
  input_layers: 2
  lr: 1.0e-3
  reward_gradient_scale: 0.0
train:
  epochs: 40
  tasks_per_epoch: 10
  initial_epochs: 5
  initial_recon_steps: 0
  recon_steps: 128
  policy_steps: 1024
