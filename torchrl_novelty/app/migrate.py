"""Brings run dirs written by older versions to today's layout (:data:`~torchrl_novelty.app.rundir.RUN_DIR_FORMAT`).

``python -m torchrl_novelty.app.migrate DIR [DIR ...]`` migrates every run dir under the
given dirs, in place; a run dir already at today's format is left as it is. Format 1 to 2:

- ``overrides.yaml``: copied from Hydra's ``.hydra/overrides.yaml`` where the run has none
  (a later launch in the same dir rewrites Hydra's copy);
- ``config.yaml``: each key added since the run was saved is written in, with the value that
  does what the code did before the key existed (:data:`LEGACY_DEFAULTS`), else today's
  default for the run's config groups;
- ``summary.json``: ``"format"``, and ``"provenance"`` with what the run recorded (its CPU),
  the rest ``null`` (unknown).

Checkpoints (``last.pt``, ``winner.pt``) are not migrated: a run of format 1 cannot resume.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from torchrl_novelty.app.defaults import GROUP_KEYS, compose_defaults, group_overrides
from torchrl_novelty.app.rundir import (CONFIG_FILE, OVERRIDES_FILE, RUN_DIR_FORMAT, read_summary, saved_overrides,
                                        write_summary)

__all__ = ["LEGACY_DEFAULTS", "fill_legacy_keys", "migrate", "main"]

log = logging.getLogger(__name__)

#: Keys added after runs were saved, each with the value that does what the code did before the key
#: existed (not today's default: ``rnd`` now forgets by default, runs from before the key did not).
LEGACY_DEFAULTS = {"agent.huber_delta": 1.0, "novelty.stats_window": None, "perf.precision": "fp32", "perf.compile": False,
                   "eval.confirm_episodes": None}


def fill_legacy_keys(config: DictConfig) -> list[str]:
    """Writes into ``config`` each key of :data:`LEGACY_DEFAULTS` it lacks (a config saved before the key
    existed, in a ``last.pt`` or a list of seeds' ``seeds.yaml``), with what the code did then; returns them.

    Example:
        >>> config = OmegaConf.create({"eval": {"every": 10000, "episodes": 10}, "agent": {"huber_delta": 1.0}})
        >>> fill_legacy_keys(config)[-1], config.eval.confirm_episodes
        ('eval.confirm_episodes', None)
    """
    added = []
    for key, value in LEGACY_DEFAULTS.items():
        if _missing(config, key):
            OmegaConf.update(config, key, value, force_add=True)
            added.append(key)
    return added


_PROVENANCE_KEYS = ("torchrl_novelty", "commit", "dirty", "torch", "torchrl", "tensordict", "python", "cpu", "threads")


def _leaves(cfg: DictConfig, prefix: str = "") -> list[str]:
    keys = []
    for key, value in cfg.items():
        path = f"{prefix}{key}"
        keys += _leaves(value, f"{path}.") if isinstance(value, DictConfig) else [path]
    return keys


def _missing(config: DictConfig, key: str) -> bool:
    return OmegaConf.select(config, key, default=KeyError) is KeyError


def _completed_config(config: DictConfig, choices: dict[str, str]) -> list[str]:
    """Writes into ``config`` the keys it lacks; returns them."""
    added = fill_legacy_keys(config)
    resolved = {group: OmegaConf.select(config, key) for group, key in GROUP_KEYS.items()}
    choices = {**choices, **{group: str(value) for group, value in resolved.items() if value is not None}}
    today = compose_defaults(group_overrides(choices))
    if today is None:
        raise ValueError(f"its config groups {choices} no longer compose")
    for key in _leaves(today):
        if _missing(config, key):
            OmegaConf.update(config, key, OmegaConf.select(today, key), force_add=True)
            added.append(key)
    return added


def migrate(run_dir: str | Path) -> list[str]:
    """Brings one run dir to :data:`~torchrl_novelty.app.rundir.RUN_DIR_FORMAT`, in place.

    Returns:
        what was changed, one entry per file (``[]`` for a run dir already at today's format).
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    if summary is not None and summary.get("format") == RUN_DIR_FORMAT:
        return []
    changes = []
    hydra_overrides = run_dir / ".hydra" / "overrides.yaml"
    if not (run_dir / OVERRIDES_FILE).is_file() and hydra_overrides.is_file():
        (run_dir / OVERRIDES_FILE).write_text(hydra_overrides.read_text())
        changes.append(f"{OVERRIDES_FILE} from .hydra/overrides.yaml")
    config = OmegaConf.load(run_dir / CONFIG_FILE)
    items = [item for item in saved_overrides(run_dir) if "=" in item]
    choices = {key.lstrip("+~"): value for key, value in (item.split("=", 1) for item in items)}
    added = _completed_config(config, choices)
    if added:
        OmegaConf.save(config, run_dir / CONFIG_FILE)
        changes.append(f"{CONFIG_FILE} +{','.join(added)}")
    if summary is not None:
        record: dict[str, Any] = dict.fromkeys(_PROVENANCE_KEYS)
        record.update(cpu=summary.get("machine"), threads=config.threads)
        write_summary(run_dir, {**summary, "format": RUN_DIR_FORMAT, "provenance": record})
        changes.append("summary.json format, provenance")
    return changes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="dirs holding run dirs (found by their config.yaml)")
    args = parser.parse_args(argv)
    migrated = 0
    for root in args.dirs:
        if not root.is_dir():
            sys.stderr.write(f"error: not a directory: {root}\n")
            return 1
        for config_path in sorted(root.rglob(CONFIG_FILE)):
            if config_path.parent.name == ".hydra":
                continue
            try:
                changes = migrate(config_path.parent)
            except ValueError as err:
                sys.stderr.write(f"error: {config_path.parent}: {err}\n")
                return 1
            if changes:
                migrated += 1
                log.info("%s: %s", config_path.parent, "; ".join(changes))
    sys.stdout.write(f"migrated {migrated} run dir(s) to format {RUN_DIR_FORMAT}\n")
    return 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    sys.exit(main())
