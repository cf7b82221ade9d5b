# The paper's experiments: the agent learns from the novelty reward only.
defaults:
  - /schema/reward@_here_

mode: intrinsic
beta: 1.0
gamma_intrinsic: 0.99
intrinsic_episodic: true
