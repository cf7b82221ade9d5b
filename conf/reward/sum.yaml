# Eq. 4: one Q-head on reward + beta * intrinsic_reward.
defaults:
  - /schema/reward@_here_

mode: sum
beta: 1.0
gamma_intrinsic: 0.99
intrinsic_episodic: true
