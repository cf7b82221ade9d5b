# @package _global_
# Beyond the paper: the update timing with reward statistics that forget.
#   python run.py +experiment=update_window env=mountaincar
# The paper's all-time statistics keep the untrained detector's large early errors: their std stays
# several times the trained detector's spread, so rewards are small and blunt. Counting at most 25600
# errors (100 batches of 256) lets mean and std follow the detector. On MountainCar the seeds the paper's
# statistics failed on (8, 14, 38 and 40: 2000 episodes each) solve in 49, 70, 76 and 47 episodes
# (benchmarks/results/paper_tables.md).
defaults:
  - override /timing: update
novelty:
  stats_window: 25600
