# @package _global_
# Beyond the paper, for CartPole: the squared TD error instead of smooth L1 (the authors' log-cosh bounds the
# gradient alike).
#   python run.py +experiment=l2_loss env=cartpole
#   python run.py "+experiment=[update_window,l2_loss]" env=cartpole   # with forgetting reward statistics
# On CartPole the paper's agent lets its Q-values leave [0, 6 / (1 - gamma)] = [0, 600], the only range its
# rewards allow (17 of the 18 unsolved runs in benchmarks/results/value_bounds.md). With the squared loss, on the same
# 10 seeds: timing=update 10/10 (smooth L1 8/10), timing=stored 10/10 (5/10), with novelty.stats_window=25600
# 10/10 (1/7 of seeds 0-5, 7) (benchmarks/results/paper_tables.md). Not for Acrobot: 1/2 there (smooth L1 20/20).
# Why: smooth L1 stops each sample's gradient growing at a TD error of 1 (log-cosh too). Moving that cap to 10
# (agent.huber_delta=10, smooth L1 otherwise) does what the squared loss does on CartPole within 30k frames:
# update 9/10, with the window 10/10, Q-values in range (the unsolved run at the 1% tolerance's edge). It harms
# less elsewhere: Acrobot 3/3 (squared 1/2); MountainCar with the window 1/3 within 30k frames (squared 0/1
# within 150k; the cap at 1 solves all 20 within 16k).
agent:
  loss_function: l2
