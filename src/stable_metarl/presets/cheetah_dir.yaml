# Half-cheetah direction, d = +1 or -1 (forward or backward), the same tasks in every split, to
# 500 k env steps (125 epochs x 20 tasks x 200 steps), the budget at which the logged PEARL runs
# return about 900 and CEMRL about 1 600. HalfCheetah has no symmetry: STABLE is the TIGR-style
# agent here. Everything else is cheetah-vel's: here too the tasks differ only in their rewards.
extends: cheetah_vel
env:
  name: cheetah-dir
train:
  epochs: 125
