# The five parameters the report searched (its §3.7, §4.1.1): SAC layer size, encoder learning
# rate, target entropy factor, evaluation interval and prior sigma.
sac.hidden: {type: categorical, choices: [64, 128, 256]}
encoder.lr: {type: logfloat, low: 3.0e-4, high: 3.0e-3, grid: [3.0e-4, 1.0e-3, 3.0e-3]}
sac.target_entropy_factor: {type: float, low: 0.5, high: 2.0, grid: [0.5, 1.0, 2.0]}
train.eval_interval: {type: categorical, choices: [1, 2, 4]}
encoder.prior_sigma: {type: float, low: 0.25, high: 2.0, grid: [0.5, 1.0, 2.0]}
