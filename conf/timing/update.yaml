# The reward is recomputed from ("next", "observation") on every sampled batch.
defaults:
  - /schema/timing@_here_

name: update
score_next_state: true       # (stored timing only)
detector_step_first: false   # true: train the detector on the batch, then score it (the authors' code)
