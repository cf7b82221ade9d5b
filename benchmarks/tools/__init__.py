"""Tools that measure speed and run protocols; each runs from the repo root as ``python -m benchmarks.tools.NAME``."""
