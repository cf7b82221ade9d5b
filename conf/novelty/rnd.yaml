# Random network distillation: a trained predictor chases a frozen random embedding.
defaults:
  - /schema/novelty_rnd@_here_

name: rnd
hidden: [64, 64]
embedding_size: 32
normalize_obs: true   # RND is usually fed standardised observations
lr: 3.0e-4
grad_clip: 1.0
max_reward: 6.0
# With all-time statistics the predictor's early errors outweigh every later one and the reward
# stays 0 (Acrobot: 0/3 solved in 30k frames); forgetting after ~100 batches solved 3/3 and, on
# MountainCar, 2/2 (benchmarks/results/detectors.md). null: the paper's all-time statistics.
stats_window: 25600
