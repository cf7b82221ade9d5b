"""One-off studies of the committed runs; each runs from the repo root as ``python -m benchmarks.studies.NAME``."""
