"""What a resumed run continues with: its ``last.pt`` and the config it was started with, read under its lock."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from torchrl_novelty.app.checkpoint import load_checkpoint
from torchrl_novelty.app.config import ConfigError, validate
from torchrl_novelty.app.migrate import fill_legacy_keys
from torchrl_novelty.app.rundir import LAST_FILE

__all__ = ["apply_budget", "resumed_config", "run_config"]

log = logging.getLogger(__name__)


def apply_budget(cfg: DictConfig, budget: Mapping[str, Any]) -> None:
    """Replaces ``cfg``'s ``budget`` keys by those given (the ``budget.*`` of a resuming command line).

    Example:
        >>> cfg = OmegaConf.create({"budget": {"max_episodes": 2000, "max_frames": None}})
        >>> apply_budget(cfg, {"max_frames": 400000})
        >>> cfg.budget.max_frames
        400000
    """
    for key, value in budget.items():
        if key not in cfg.budget:
            raise ConfigError(f"resume: unknown budget key {key!r}; valid: {', '.join(cfg.budget)}")
        cfg.budget[key] = value


def resumed_config(run_dir: Path, budget: Mapping[str, Any]) -> tuple[DictConfig, dict]:
    """The config ``run_dir``'s run was started with (``budget`` applied) and its ``last.pt``."""
    checkpoint = load_checkpoint(run_dir / LAST_FILE)
    if checkpoint.get("kind") != "training":
        raise ConfigError(f"resume: {run_dir / LAST_FILE} is not a resumable training checkpoint")
    saved = OmegaConf.create(checkpoint["config"])
    saved.resume = None
    fill_legacy_keys(saved)  # a key added since the checkpoint: what the code did before it
    apply_budget(saved, budget)
    return saved, checkpoint


def run_config(cfg: DictConfig, run_dir: Path, resume: str | None,
               budget: Mapping[str, Any]) -> tuple[DictConfig, dict | None]:
    """The config a run trains with, and its checkpoint when it continues one.

    Args:
        cfg: the config it was launched with (already validated).
        run_dir: its dir, locked by the caller: what it holds is read now, not when the launch was planned.
        resume: ``None`` (a fresh run), ``"auto"`` (continue ``run_dir``'s ``last.pt`` if there is one) or
            ``"required"`` (continue it; without one, the error of a missing checkpoint).
        budget: on resume, the ``budget`` keys that replace the run's own.
    """
    if resume is None or (resume == "auto" and not (run_dir / LAST_FILE).is_file()):
        return cfg, None
    saved, checkpoint = resumed_config(run_dir, budget)
    log.info("resuming %s with the config it was started with (overrides other than budget.* are ignored)", run_dir)
    validate(saved)
    return saved, checkpoint
