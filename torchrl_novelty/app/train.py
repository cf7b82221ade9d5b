"""Training runs: one seed (:func:`train`) or a list of seeds in one process (:func:`train_seeds`).

Both build :class:`~torchrl_novelty.app.agent.RunSpec` s and hand them to the
:class:`~torchrl_novelty.app.trainer.Trainer`, whose loop is the paper's algorithm (Kubovčik et
al., Sensors 2023: up to 2000 episodes; success at the first training episode whose extrinsic return
is above the threshold, whose policy is saved as the winner; ``stop=greedy_solved`` trains on until
a greedy evaluation's mean is above it). What is here: the config a resumed run continues with, and
the run dirs of a list of seeds.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from torchrl_novelty.app.agent import NonFiniteError, RunSpec
from torchrl_novelty.app.callbacks import Callback, default_callbacks
from torchrl_novelty.app.checkpoint import Progress
from torchrl_novelty.app.config import ConfigError, validate
from torchrl_novelty.app.overrides import resume_override
from torchrl_novelty.app.resume import apply_budget
from torchrl_novelty.app.migrate import fill_legacy_keys
from torchrl_novelty.app.rundir import SEEDS_FILE, read_seeds, seed_dir, seed_overrides, write_seeds
from torchrl_novelty.app.signals import StopRequest
from torchrl_novelty.app.stops import StopReason
from torchrl_novelty.app.trainer import Trainer

__all__ = ["NonFiniteError", "Progress", "SeedsFailed", "train", "train_seeds"]

log = logging.getLogger(__name__)

class SeedsFailed(RuntimeError):
    """Some seeds of a list failed alone (diverged, or could not start) while the others trained; the message
    names each, with its one-line error."""


def train(cfg: DictConfig, run_dir: str | Path, budget: Mapping[str, Any] | None = None,
          overrides: Sequence[str] | None = None, stop: StopRequest | None = None,
          callbacks: Sequence[Callback] = ()) -> dict[str, Any]:
    """Trains the agent described by ``cfg``, writing its outputs to ``run_dir``.

    ``run_dir`` receives ``config.yaml``, ``metrics.csv``, ``timing.csv``,
    ``winner.pt`` (when solved), ``last.pt`` (resumable) with ``buffer-*/`` (unless
    its stop rule ended it), with ``eval.every`` set ``greedy_eval.csv`` and ``best.pt``,
    logger files under ``logs/`` and a one-line ``summary.json``. With
    ``cfg.resume=<run dir>`` the run continues there from its ``last.pt``, with the
    config it was started with; ``cfg.resume=auto`` does so from ``run_dir`` itself
    when it holds a ``last.pt`` (a requeued or re-launched job) and starts afresh otherwise.

    Args:
        cfg: the app's config (see ``conf/``); ``cfg.seeds`` is for :func:`train_seeds`.
        run_dir: where the run writes; ignored when resuming a run dir.
        budget: on resume, ``budget`` keys that replace the run's own (``run.py`` passes those
            given on its command line). A run stopped by its budget at an episode's end then
            continues to the new one, as if it had been started with it.
        overrides: the command-line overrides that made ``cfg``. A fresh run saves them in
            ``overrides.yaml`` once it is built (the report groups runs by them).
        stop: the stop request to poll, entered by the caller (``run.py`` spans a sweep's job with
            one, so that a signal before training starts, or in an episode that ends the run
            anyway, still ends the sweep). By default ``train`` makes its own.
        callbacks: called after the default ones (:mod:`~torchrl_novelty.app.callbacks`).

    Returns:
        the summary (also written to ``summary.json``).

    Raises:
        ConfigError: a config value is invalid (before anything is built).
        NonFiniteError: a reward, a loss or the action values became NaN/inf (after saving ``last.pt``);
            resuming such a run raises it again and trains nothing.
        CheckpointError: on resume, ``last.pt`` does not fit the config, or its replay buffer is missing or does not fit it;
            :class:`~torchrl_novelty.app.checkpoint.RunDirInUse`: another process is training in ``run_dir``.
    """
    if cfg.get("seeds") is not None:
        raise ConfigError(f"seeds={list(cfg.seeds)}: train() trains one seed (cfg.seed); use train_seeds()")
    run_dir, resume = Path(run_dir), cfg.get("resume")
    if resume not in (None, "auto"):
        run_dir, resume = Path(resume), "required"
    else:
        validate(cfg)  # a resumed run is checked with the config it was started with, once its dir is locked
    (summary,) = _fit([RunSpec(cfg, run_dir, resume, budget or {}, overrides)], stop, callbacks, slots=None,
                      many=False)
    return summary


def train_seeds(cfg: DictConfig, run_dir: str | Path, budget: Mapping[str, Any] | None = None,
                overrides: Sequence[str] | None = None, stop: StopRequest | None = None,
                callbacks: Sequence[Callback] = ()) -> list[dict[str, Any]]:
    """Trains one run per seed of ``cfg.seeds``, ``cfg.slots`` at a time, in this process.

    Seed ``s`` trains in ``run_dir/seed_<s>`` (:func:`~torchrl_novelty.app.rundir.seed_dir`), a run dir
    like any other: its config has ``seed=s`` and its ``overrides.yaml`` reads ``seed=s`` for
    ``seeds=...``, so the report and the evaluation read it as a run of its own. Each seed's run is the
    same as when trained alone. ``run_dir`` keeps the config in ``seeds.yaml``: ``resume=<run_dir>``
    (or ``resume=auto`` on the same dir) continues every seed that did not finish and starts those
    that never started.

    Args:
        cfg: the app's config with ``seeds`` set; the other arguments are those of :func:`train`.

    Returns:
        the summaries, in the order of the seeds (a diverged seed's has ``stop_reason`` ``non_finite``;
        ``None`` for a seed a stop request kept from starting: a resume starts it).

    Raises:
        ConfigError: a config value is invalid (before anything is built).
        SeedsFailed: once the others have finished, naming each seed that diverged or could not start
            (a checkpoint that does not fit, a run dir in use), with its one-line error.
    """
    run_dir, budget = Path(run_dir), budget or {}
    resume = cfg.get("resume")
    if resume not in (None, "auto") or (resume == "auto" and (run_dir / SEEDS_FILE).is_file()):
        run_dir = Path(resume) if resume != "auto" else run_dir
        cfg, overrides = read_seeds(run_dir)
        fill_legacy_keys(cfg)  # a list started before a key existed: its seeds not started yet run as the others did
        apply_budget(cfg, budget)
        cfg.resume = "auto"
        log.info("resuming the seeds of %s with the config they were started with", run_dir)
    if cfg.get("seeds") is None:
        raise ConfigError("seeds is null: train_seeds() trains a list of seeds (seeds=[0,1,2]); train() one")
    validate(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_seeds(run_dir, cfg, overrides or [])
    specs = []
    for seed in cfg.seeds:
        one = cfg.copy()
        one.seed, one.seeds, one.slots, one.resume = seed, None, None, None
        specs.append(RunSpec(one, seed_dir(run_dir, seed), "auto" if cfg.resume else None, budget,
                             seed_overrides(overrides or [], seed)))
    return _fit(specs, stop, callbacks, slots=cfg.slots, many=True, list_dir=run_dir)


def _fit(specs: list[RunSpec], stop: StopRequest | None, callbacks: Sequence[Callback], slots: int | None,
         many: bool, list_dir: Path | None = None) -> list[dict[str, Any]]:
    # The stop request spans the final checkpoints: a repeated SIGTERM cannot kill a save, and a handler
    # installed before (submitit's requeue on SIGUSR2, which exits) runs only once the runs are saved.
    with nullcontext(stop) if stop is not None else StopRequest() as stop:
        # a list starts no further seed once a stop is requested; a single run trains to its episode's end
        trainer = Trainer(specs, [*default_callbacks(stop, many=many), *callbacks], slots, stop if many else None)
        summaries = trainer.fit()
    if not many and trainer.errors:
        raise trainer.errors[0]
    interrupted = [index for index, summary in enumerate(summaries) if index not in trainer.errors
                   and (summary is None or summary["stop_reason"] == StopReason.INTERRUPTED)]  # None: never started
    if many and interrupted:
        log.warning("interrupted: resume the seeds with `python run.py %s`", resume_override(list_dir))
    if trainer.errors:  # once the others have finished
        raise SeedsFailed("; ".join(f"seed {specs[index].cfg.seed}: {error}" for index, error in trainer.errors.items()))
    return summaries
