# PEARL's KL weight (train.algorithm=pearl). The reference's 0.1 goes with its reward scale 5;
# this SAC scales rewards by 0.1, so the critic's loss, which trains PEARL's encoder, is far
# smaller, and at 0.1 the KL to N(0, I) outweighs it 7-11x and keeps the posterior wide
# (benchmarks/probes/pearl_probe.py). Toy1D pilots picked the default 0.004 (suite_pilots/README.md).
#   stable-metarl sweep --preset toy1d --space pearl_kl --sampler grid --seeds 2 --objective test \
#       --no-baseline train.algorithm=pearl env.group=trivial train.threads=1
pearl.kl_weight: {type: logfloat, low: 1.0e-3, high: 1.0e-1, grid: [1.0e-3, 4.0e-3, 1.6e-2, 1.0e-1]}
