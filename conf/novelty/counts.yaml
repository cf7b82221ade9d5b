# Count-based novelty on SimHash codes: 1 / sqrt(n + 1), counted on the sampled batches.
defaults:
  - /schema/novelty_counts@_here_

name: counts
n_bits: 16
normalize_obs: true   # the hash's random hyperplanes pass through the origin
lr: 3.0e-4            # unused: counting has no parameters to optimise
grad_clip: 1.0
max_reward: 6.0
stats_window: null    # null: all-time reward statistics (paper); N: forget errors older than ~N
