"""The application: ``run.py``'s config schema, builders, envs, training loop, run dir and evaluation.

It builds on the library (``torchrl_novelty.*``) with Hydra, gymnasium and tqdm; the library
never imports it. Install it with ``pip install "torchrl_novelty[app]"``.
"""

from torchrl_novelty.app import registry as _registry  # noqa: F401  (registers the config schema with Hydra)
