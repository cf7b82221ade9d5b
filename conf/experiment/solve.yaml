# @package _global_
# Beyond the paper: train until the greedy policy solves the task, in gymnasium's sense, rather than
# stopping at the exploring policy's first lucky episode. Every 5000 frames 10 greedy episodes on an
# env of their own; a mean above the threshold, confirmed on eval.confirm_episodes (100) more, ends the
# run (summary.json keeps the first win too). The budget is the command line's:
#   python run.py env=acrobot +experiment=solve budget.max_frames=100000
#   python run.py env=cartpole "+experiment=[solve,update_window]" agent.huber_delta=10 budget.max_frames=50000
# Measured on seeds 0-19 (benchmarks/results/greedy_study.md, docs/results.md "Policies that solve").
stop: greedy_solved
eval:
  every: 5000
