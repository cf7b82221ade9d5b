# @package _global_
# Beyond the paper: the stored timing with reward statistics that forget.
#   python run.py +experiment=stored_window env=mountaincar
# With the paper's all-time statistics the stored reward (one error per frame) goes silent on MountainCar:
# the mean stays far above the trained detector's errors, and ReLU6 makes every reward 0. Counting at most
# ~2000 errors (10 MountainCar episodes) lets the statistics follow the detector (benchmarks/results/paper_tables.md).
defaults:
  - override /timing: stored
novelty:
  stats_window: 2000
