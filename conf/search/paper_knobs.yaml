# @package _global_
# Optuna search over the knobs the authors tuned with a W&B random sweep (45 combinations): the agent's
# (search/agent_knobs.yaml) and the autoencoder's latent size, so novelty=autoencoder only (other
# detectors have no latent_size: use +search=agent_knobs with them).
#   python run.py -m +search=paper_knobs env=acrobot hydra.sweeper.n_trials=45
defaults:
  - agent_knobs

hydra:
  sweeper:
    params:
      novelty.latent_size: choice(1, 2, 3, 4)
