"""Trains the paper's agent: ``python run.py [group=option ...] [key=value ...]``.

Examples:
    python run.py                                  # MountainCar, intrinsic reward only
    python run.py env=acrobot reward=dual reward.beta=0.5
    python run.py -m seed=0,1,2 env=cartpole,acrobot
    python run.py seeds=[0,1,2,3]                  # four seeds in one process, each in <run dir>/seed_<s>/
    python run.py resume=outputs/<date>/<run>      # continue an interrupted run
    python run.py resume=outputs/<date>/<run> budget.max_frames=400000   # ... or one its budget stopped
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import InterpolationResolutionError

from torchrl_novelty.app.checkpoint import CheckpointError
from torchrl_novelty.app.config import ConfigError, reward_mode_ignores
from torchrl_novelty.app.rundir import SEEDS_FILE, saved_overrides
from torchrl_novelty.app.signals import StopRequest
from torchrl_novelty.app.train import NonFiniteError, SeedsFailed, train, train_seeds

log = logging.getLogger("run")

#: Exit status of a sweep ended by a stop request (Ctrl-C, SIGTERM), as a shell reports a SIGINT.
INTERRUPTED_EXIT = 130


class JobError(RuntimeError):
    """One sweep job's error: Hydra records the job as failed and runs the others."""


def resumed_dir(resume: object) -> Path | None:
    """The run dir that ``resume=<run dir>`` names; ``None`` for null, ``auto`` (or a value train refuses)."""
    return Path(resume) if isinstance(resume, str) and resume not in ("", "auto") else None


def hydra_run_dir(resume: object, fresh: str, now: str) -> str:
    """Hydra's run dir (``conf/config.yaml``): ``fresh``; with ``resume=<run dir>`` that holds a ``last.pt``
    (or a list of seeds' ``seeds.yaml``), ``<run dir>/resumed/<now>``, so the resumed session's ``run.log``
    and ``.hydra/`` stay with the run."""
    run_dir = resumed_dir(resume)
    resumable = run_dir and ((run_dir / "last.pt").is_file() or (run_dir / SEEDS_FILE).is_file())
    return str(run_dir / "resumed" / now) if resumable else fresh


OmegaConf.register_new_resolver("run_dir", hydra_run_dir, replace=True)


def budget_overrides(cfg: DictConfig, overrides: list[Override]) -> dict:
    """The ``budget.*`` keys given on the command line: they apply to a resumed run too."""
    keys = (override.key_or_group.removeprefix("budget.") for override in overrides
            if override.key_or_group.startswith("budget."))
    return {key: cfg.budget[key] for key in keys}


def check_env_override(cfg: DictConfig, overrides: list[Override]) -> None:
    """Refuses ``env.id`` given without ``env.threshold`` in a named env group, whose threshold is its own env's."""
    keys = {override.key_or_group for override in overrides}
    group = HydraConfig.get().runtime.choices.get("env")
    if "env.id" in keys and "env.threshold" not in keys and group != "gym":
        raise ConfigError(f"env.id={cfg.env.id} with env={group} keeps {group}'s threshold ({cfg.env.threshold:g}); "
                          f"use env=gym env.id={cfg.env.id} for gymnasium's threshold, or give env.threshold too")


def ignored_on_resume(overrides: list[Override], saved: list[str]) -> list[str]:
    """The overrides a resumed run ignores: all but ``resume``, ``budget.*`` and those it was started with."""
    return [override.input_line for override in overrides
            if override.key_or_group != "resume" and not override.key_or_group.startswith("budget.")
            and override.input_line not in saved]


def warn_of_ignored_overrides(cfg: DictConfig, overrides: list[Override], output_dir: Path) -> Path | None:
    """Warns of the overrides this launch gives that change nothing; returns the run dir it resumes, if any.

    A resumed run ignores those it was not started with; a fresh one, those its reward mode never reads.
    """
    resumed = resumed_dir(cfg.get("resume"))
    if cfg.get("resume") == "auto" and any((output_dir / name).is_file() for name in ("last.pt", SEEDS_FILE)):
        resumed = output_dir
    if resumed:
        ignored = ignored_on_resume(overrides, saved_overrides(resumed))
        if ignored:
            log.warning("resume: ignoring %s (a resumed run keeps the config it was started with; budget.* applies)",
                        " ".join(ignored))
        return resumed
    unread = [override.input_line for override in overrides
              if reward_mode_ignores(override.key_or_group, cfg.reward.mode)]
    if unread:
        log.warning("%s: reward=%s never reads %s", " ".join(unread), cfg.reward.mode,
                    "it" if len(unread) == 1 else "them")
    return None


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    """Trains one run (or, with ``seeds``, one per seed); returns ``-(episodes to solve)`` (unsolved:
    ``-(max_episodes + 1)``; with ``seeds``, its mean over them) for sweepers.

    A bad config or a diverged run is a one-line error: alone, the exit status 1; in a sweep
    (``-m``), a failed job, and the sweep goes on with the others. A stop request (Ctrl-C,
    SIGTERM) saves the run resumable and exits 0; in a serial sweep (Hydra's basic launcher, every
    job in this process) it ends the sweep with :data:`INTERRUPTED_EXIT`, starting no further job.
    """
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines break the progress bar
    sweep = HydraConfig.get().mode == RunMode.MULTIRUN
    try:
        task_overrides = list(HydraConfig.get().overrides.task)  # resolves ${range:...} in them
        cfg.get("seeds")
    except InterpolationResolutionError as err:  # a resolver's own message, without OmegaConf's preamble
        message = str(err).split("while resolving interpolation: ", 1)[-1].splitlines()[0]
        print(f"error: {message}", file=sys.stderr)
        if sweep:
            raise JobError(message) from None
        sys.exit(1)
    overrides = OverridesParser.create().parse_overrides(task_overrides)
    output_dir = Path(HydraConfig.get().runtime.output_dir)
    resumed = warn_of_ignored_overrides(cfg, overrides, output_dir)
    serial = sweep and HydraConfig.get().launcher._target_.endswith(".BasicLauncher")
    # From before the run is built: a signal at any time ends a serial sweep, whatever ends the job.
    with StopRequest() as stop:
        try:
            if not resumed:  # a resumed run keeps its saved config: nothing to check
                check_env_override(cfg, overrides)
            many = cfg.get("seeds") is not None or (resumed is not None and (resumed / SEEDS_FILE).is_file())
            summaries = (train_seeds if many else _train_one)(
                cfg, output_dir, budget=budget_overrides(cfg, overrides), overrides=task_overrides, stop=stop)
        except (ConfigError, CheckpointError, FileNotFoundError, NonFiniteError, SeedsFailed) as err:
            print(f"error: {err}", file=sys.stderr)
            if sweep and not (serial and stop.requested):
                raise JobError(str(err)) from None
            summaries = None
    if serial and stop.requested:
        log.warning("stop request: ending the sweep; the same command with resume=auto and this hydra.sweep.dir continues it")
        sys.exit(INTERRUPTED_EXIT)
    if summaries is None:
        sys.exit(1)
    summaries = [summary for summary in summaries if summary is not None]  # None: a seed a stop kept from starting
    for summary in summaries:
        log.info("%s", summary)
    objectives = [-float(summary["first_win_episode"] if summary["solved"] else cfg.budget.max_episodes + 1)
                  for summary in summaries]
    return sum(objectives) / len(objectives) if objectives else -float(cfg.budget.max_episodes + 1)


def _train_one(cfg: DictConfig, run_dir: Path, **kwargs) -> list[dict]:
    return [train(cfg, run_dir, **kwargs)]


if __name__ == "__main__":
    main()
