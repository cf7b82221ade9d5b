"""The evidence tools: run dirs read as records, the report of the paper's Tables 3 and 4, plots.

They read the run dirs the app writes (through :mod:`torchrl_novelty.app.rundir`); the app never
imports them. Install them with ``pip install "torchrl_novelty[analysis]"``.
"""
