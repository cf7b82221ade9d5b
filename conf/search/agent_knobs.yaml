# @package _global_
# Optuna search over the agent's knobs the authors tuned with a W&B random sweep, for any detector:
#   python run.py -m +search=agent_knobs env=acrobot novelty=rnd hydra.sweeper.n_trials=45
# +search=paper_knobs adds the autoencoder's latent size (the authors' full space).
# Each trial returns -(episodes to solve), an unsolved run counting budget.max_episodes + 1,
# so Optuna maximises success first and speed second. reward.beta is not searched: only reward=sum and
# reward=dual read it; there, add it on the command line: reward=sum 'reward.beta=interval(0.1,2.0)'.
defaults:
  - override /hydra/sweeper: optuna

hydra:
  sweep:
    subdir: trial${hydra.job.num}   # the sampled values would make over-long dir names
  sweeper:
    direction: maximize
    n_trials: 45
    n_jobs: 1
    max_failure_rate: 1.0   # a trial that fails (a NaN, a bad value) is recorded FAIL and the study goes on
    sampler:
      seed: 0
    params:
      agent.lr: tag(log, interval(1e-4, 1e-3))
      buffer.batch_size: choice(64, 128, 256, 512)
      agent.tau: tag(log, interval(1e-3, 1e-1))
      exploration.decay: tag(log, interval(1e-6, 1e-4))
