# Eq. 5: two Q-heads, each with its own reward and discount; act on Q_ext + beta * Q_int.
defaults:
  - /schema/reward@_here_

mode: dual
beta: 1.0
gamma_intrinsic: 0.99
intrinsic_episodic: true   # false: the intrinsic head bootstraps through termination (RND)
