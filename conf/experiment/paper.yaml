# @package _global_
# Parity with the authors' code (github.com/markub3327/Dueling-DQN-with-AutoEncoder):
#   python run.py +experiment=paper env=mountaincar timing=stored
#   python run.py +experiment=paper env=acrobot env.threshold=-92   # their notebooks' Acrobot threshold
agent:
  loss_function: logcosh      # their Keras loss
  target_init: independent    # their target network was never copied from the online one (a bug)
timing:
  score_next_state: false     # stored: the reward is the novelty of s_t
  detector_step_first: true   # update: the AE steps on the batch before the batch is scored
