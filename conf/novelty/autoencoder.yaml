# The paper's detector (sec. 2.2): 128-64-32-16-LS-16-32-64-128, LS = n_features // 2.
defaults:
  - /schema/novelty_autoencoder@_here_

name: autoencoder
hidden: [128, 64, 32, 16]
latent_size: null     # null: max(1, n_features // 2)
normalize_obs: false  # standardise observations (running stats) before the detector
lr: 3.0e-4
grad_clip: 1.0
max_reward: 6.0       # ReLU6
stats_window: null    # null: all-time reward statistics (paper); N: forget errors older than ~N
