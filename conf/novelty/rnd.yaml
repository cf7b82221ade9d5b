# Random network distillation: a trained predictor chases a frozen random embedding.
name: rnd
hidden: [64, 64]
embedding_size: 32
normalize_obs: true   # RND is usually fed standardised observations
lr: 3.0e-4
grad_clip: 1.0
max_reward: 6.0
stats_window: null    # null: all-time reward statistics (paper); N: forget errors older than ~N
