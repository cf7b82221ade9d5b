# The reward is computed in the env at collection time and stored in the replay buffer.
defaults:
  - /schema/timing@_here_

name: stored
score_next_state: true       # false: score s_t, the state the step started from (the authors' code)
detector_step_first: false   # (update timing only)
