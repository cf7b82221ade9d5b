"""Benchmarks of torchrl_novelty: speed tools and run protocols (``tools``), one-off studies (``studies``)."""
