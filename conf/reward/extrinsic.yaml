# Standard DQN on the env's reward (the baseline).
defaults:
  - /schema/reward@_here_

mode: extrinsic
beta: 1.0
gamma_intrinsic: 0.99
intrinsic_episodic: true
