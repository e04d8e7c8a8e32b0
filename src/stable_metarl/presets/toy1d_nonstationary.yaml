# Non-stationary Toy1D: 600-step episodes whose goal changes every 200 steps. The GRU reads the
# whole episode; the decoders reconstruct random steps of the current segment, past and future
# (`segment`: the belief must predict where this task's rewards will be), and two equivariant
# ReLU layers read each transition before the GRU (docs/findings.md has the pilots).
# The library's defaults (the Toy1D recipe) with two keys of this env's own: the component the
# policy reads is drawn at temperature 0.2, so that a component holding a fifth of the
# posterior no longer steers the rest of the episode a fifth of the time, and the encoder lr
# falls to a tenth by the last epoch, so that late ELBO swings no longer move the policy's input.
env:
  name: toy1d-nonstationary
encoder:
  window: 16
  decode: segment
  input_layers: 2
  lr_decay: 0.1
train:
  epochs: 40
  tasks_per_epoch: 10
  component_temperature: 0.2
