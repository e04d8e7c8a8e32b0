# Toy2D with the C4 symmetry: goals in the disc of radius 10, trained in one quadrant, tested in
# the other three (OOD). A 2-D latent; 4 clusters = one orbit of C4.
# The library's defaults (the Toy1D recipe) with this env's own keys:
# - encoder.hidden 128: with 64 units the equivariant ELBO does not fit the held-action warm-up
#   data (reconstruction after 1200 steps: 20.3 against 4.7 with 128; benchmarks/probes/elbo_fit.py);
# - 40 epochs (160 k env steps): in two dimensions the policy needs longer than on Toy1D;
# - evaluation with sampled actions: once the agent stops, the small sampled moves where it stays
#   are what let its inference place the goal; the mean action takes them away (docs/findings.md,
#   "Sampled actions where the agent stays"). Every method is evaluated this way on this env.
env:
  name: toy2d-c4
encoder:
  latent_dim: 2
  hidden: 128
train:
  epochs: 40
  eval_actions: sample
