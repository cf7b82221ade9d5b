"""The application: ``run.py``'s config schema, builders, envs, training loop, run dir and evaluation.

It builds on the library (``torchrl_novelty.*``) with Hydra, gymnasium and tqdm; the library
never imports it. Install it with ``pip install "torchrl_novelty[app]"``.
"""
