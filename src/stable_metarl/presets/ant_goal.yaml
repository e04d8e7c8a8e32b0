# Ant-goal: walk to a goal in the disc of radius 3. The ant and its tasks are exactly D4-symmetric
# (turns by 90 degrees and mirrors); training and test goals lie in the first quadrant, OOD goals in
# the other three, so the OOD split is the training quadrant's images under D4.
# 200 k env steps (50 epochs x 20 tasks x 200 steps), about 50 min a STABLE run on one core here;
# the public PEARL and CEMRL codes ran ant-goal to 1.5 M and more.
# The inference keys are cheetah-vel's, not tuned for the ant: here too the tasks differ only in
# their rewards. num_clusters 8: one orbit of D4.
extends: cheetah_vel
env:
  name: ant-goal
encoder:
  latent_dim: 2
  num_clusters: 8
train:
  epochs: 50
