"""Greedy evaluation during training: ``eval.episodes`` episodes every ``eval.every`` frames, on an env of its own.

The policy is the training actor without exploration (``ExplorationType.DETERMINISTIC``), played on an
env built for each evaluation and seeded from the run's seed plus :data:`TRAINING_EVAL_SEED_OFFSET`:
the same episodes at every evaluation, so that the means compare policies on one set of starts, and
other episodes than the training ones and than those ``python -m torchrl_novelty.app.evaluate``
plays by default (a final evaluation of ``best.pt`` plays episodes its selection never saw).
The generators of torch, ``random`` and numpy are restored after each evaluation, so a run trains
the same with evaluation on or off: its ``metrics.csv`` is the same file.

Each evaluation is a row of ``greedy_eval.csv`` and scalars of the configured logger; the policy of
the best mean so far is kept as ``best.pt``, a policy checkpoint like ``winner.pt``. An evaluation
whose mean is above the threshold is confirmed on ``eval.confirm_episodes`` more greedy episodes
(seeded from the run's seed plus :data:`CONFIRM_SEED_OFFSET`: other starts than the evaluations' and
than ``evaluate``'s); the first confirmed one makes the run greedy-solved (``stop=greedy_solved`` then
ends it): ten episodes from one set of starts flatter a policy (docs/run_dir.md gives the measurement).
"""

from __future__ import annotations

import random
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_novelty.app.checkpoint import save_checkpoint
from torchrl_novelty.app.envs import make_env
from torchrl_novelty.app.metrics import CsvTable, MetricsWriter
from torchrl_novelty.app.rundir import BEST_FILE, GREEDY_EVAL_FILE
from torchrl_novelty.modules import DuelingQValueActor
from torchrl_novelty.transforms import NoveltyReward

__all__ = ["COLUMNS", "CONFIRM_SEED_OFFSET", "TRAINING_EVAL_SEED_OFFSET", "GreedyEvaluator", "greedy_returns", "greedy_summary",
           "rng_untouched"]

#: Offset of the evaluation episodes' seeds from the run's: apart from the training episodes and from
#: :data:`~torchrl_novelty.app.evaluate.EVAL_SEED_OFFSET`'s.
TRAINING_EVAL_SEED_OFFSET = 2_000_003
#: Offset of the confirmation episodes' seeds: apart from the evaluations', the training ones and ``evaluate``'s.
CONFIRM_SEED_OFFSET = 3_000_017
#: The columns of ``greedy_eval.csv``: the frame and the training episodes finished when it was taken,
#: the returns' mean, std, min and max, the share of episodes above the threshold, the best mean so far.
COLUMNS = ("frames", "episode", "mean", "std", "min", "max", "success_rate", "best_mean")


@contextmanager
def rng_untouched(device: str | torch.device = "cpu") -> Iterator[None]:
    """Restores the generators of torch (CPU, and ``device`` if it is a CUDA one), ``random`` and numpy on exit.

    Example:
        >>> _ = torch.manual_seed(0)
        >>> with rng_untouched():
        ...     noise = torch.rand(3)
        >>> first = torch.rand(1)
        >>> _ = torch.manual_seed(0)
        >>> torch.equal(first, torch.rand(1))
        True
    """
    device = torch.device(device)
    python, numpy = random.getstate(), np.random.get_state()
    cuda = [device.index or 0] if device.type == "cuda" else []
    try:
        with torch.random.fork_rng(devices=cuda):
            yield
    finally:
        random.setstate(python)
        np.random.set_state(numpy)


def greedy_returns(actor: DuelingQValueActor, env: EnvBase, episodes: int) -> list[float]:
    """The extrinsic returns of ``episodes`` greedy episodes of ``actor`` on ``env``."""
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return [env.rollout(max_steps=10**7, policy=actor)["next", "reward"].sum().item() for _ in range(episodes)]


def greedy_summary(state: dict[str, Any] | None) -> dict[str, Any]:
    """The ``summary.json`` fields of the evaluations a :meth:`GreedyEvaluator.state_dict` describes
    (``None``: evaluation off, the fields ``None`` and no evaluation).

    Example:
        >>> greedy_summary(None)["greedy_solved"] is None
        True
    """
    state = state or {}
    evaluated = bool(state)
    return {
        "greedy_evaluations": state.get("evaluations", 0),
        "greedy_solved": state.get("solved_frames") is not None if evaluated else None,
        "greedy_solved_frames": state.get("solved_frames"),
        "greedy_confirmations": state.get("confirmations", 0),
        "greedy_solved_confirmed_mean": state.get("confirmed_mean"),
        "best_greedy_mean": state.get("best_mean"),
        "best_greedy_frames": state.get("best_frames"),
        "eval_wall_time": state.get("wall_time", 0.0),
    }


class GreedyEvaluator:
    """Evaluates the training actor greedily every ``cfg.eval.every`` frames (see the module's doc); with
    ``eval.every=null`` it does nothing.

    Args:
        run_dir: the run's directory (``greedy_eval.csv``, ``best.pt``).
        cfg: the run's config.
        actor: the training actor (its weights are read, never changed).
        novelty: the run's reward transform, saved with ``best.pt`` as with ``winner.pt``; ``None`` without one.
        threshold: the env's success threshold.
        config_yaml: the resolved config, saved in ``best.pt``.
        metrics: the run's metrics writer, whose logger gets each evaluation.
        state: on resume, the :meth:`state_dict` saved in ``last.pt``; ``None`` for a fresh run.
        frames: the frames the run starts at (0, or its checkpoint's on resume): rows of ``greedy_eval.csv``
            past it are dropped, and ``best.pt`` is the one of the state.
    """

    def __init__(self, run_dir: Path, cfg: DictConfig, actor: DuelingQValueActor, novelty: NoveltyReward | None,
                 threshold: float, config_yaml: str, metrics: MetricsWriter, state: dict[str, Any] | None = None,
                 frames: int = 0) -> None:
        self.run_dir, self.actor, self.novelty, self.threshold = Path(run_dir), actor, novelty, threshold
        self.every, self.episodes, self.confirm = cfg.eval.every, cfg.eval.episodes, cfg.eval.confirm_episodes
        self.env_id, self.seed, self.device = cfg.env.id, cfg.seed + TRAINING_EVAL_SEED_OFFSET, cfg.device
        self.confirm_seed = cfg.seed + CONFIRM_SEED_OFFSET
        self.config_yaml, self.metrics = config_yaml, metrics
        self._state: dict[str, Any] = {"evaluations": 0, "best_mean": None, "best_frames": None,
                                       "solved_frames": None, "confirmations": 0, "confirmed_mean": None,
                                       "best": None, "wall_time": 0.0, **(state or {})}
        self._table = None
        if self.every is None:  # evaluation off: nothing is played or written
            return
        self._next_at = (frames // self.every + 1) * self.every
        self._table = CsvTable(self.run_dir / GREEDY_EVAL_FILE, COLUMNS, frames if state is not None else None,
                               key="frames")
        best = self.run_dir / BEST_FILE
        if self._state["best"] is not None:  # a best.pt from after the checkpoint is not this run's yet
            save_checkpoint(best, self._state["best"])
        else:
            best.unlink(missing_ok=True)

    @property
    def solved_frames(self) -> int | None:
        """The frame of the first evaluation whose mean was above the threshold, confirmed (``eval.confirm_episodes``);
        ``None`` before (or when off)."""
        return self._state["solved_frames"]

    def maybe_evaluate(self, frames: int, episode: int) -> None:
        """Evaluates the actor if ``frames`` reached the next multiple of ``eval.every``.

        Args:
            frames: the env frames trained on so far.
            episode: the training episodes finished so far.
        """
        if self.every is None or frames < self._next_at:
            return
        self._next_at = (frames // self.every + 1) * self.every
        start = time.perf_counter()
        returns = self._play(self.seed, self.episodes)
        mean = returns.mean().item()
        state = self._state
        state["evaluations"] += 1
        if state["best_mean"] is None or mean > state["best_mean"]:
            state["best_mean"], state["best_frames"] = mean, frames
            state["best"] = self._policy(frames, episode, mean)
            save_checkpoint(self.run_dir / BEST_FILE, state["best"])
        if state["solved_frames"] is None and mean > self.threshold:
            confirmed = mean if self.confirm is None else self._confirmed_mean(frames)
            if confirmed > self.threshold:
                state["solved_frames"], state["confirmed_mean"] = frames, confirmed
        row = {"frames": frames, "episode": episode, "mean": mean, "std": returns.std(unbiased=False).item(),
               "min": returns.min().item(), "max": returns.max().item(),
               "success_rate": (returns > self.threshold).float().mean().item(), "best_mean": state["best_mean"]}
        self._table.write(row)
        self.metrics.log_scalars({"greedy_mean": mean, "greedy_std": row["std"], "best_greedy_mean": row["best_mean"]},
                                 frames)
        state["wall_time"] += time.perf_counter() - start

    def _play(self, seed: int, episodes: int) -> torch.Tensor:
        """The returns of ``episodes`` greedy episodes on an env seeded ``seed``, every generator left as it was."""
        with rng_untouched(self.device):
            env = make_env(self.env_id, seed=seed, device=self.device)
            try:
                return torch.tensor(greedy_returns(self.actor, env, episodes))
            finally:
                env.close()

    def _confirmed_mean(self, frames: int) -> float:
        """The mean of ``eval.confirm_episodes`` greedy episodes on the confirmation starts, logged."""
        mean = self._play(self.confirm_seed, self.confirm).mean().item()
        self._state["confirmations"] += 1
        self.metrics.log_scalars({"greedy_confirmed_mean": mean}, frames)
        return mean

    def _policy(self, frames: int, episode: int, mean: float) -> dict[str, Any]:
        """``best.pt``'s payload: the actor (and reward transform) as they are now, copied."""

        def copy(module: torch.nn.Module) -> dict[str, torch.Tensor]:
            return {key: value.detach().clone() for key, value in module.state_dict().items()}

        return {"kind": "policy", "config": self.config_yaml, "episode": episode, "frames": frames, "score": mean,
                "greedy_episodes": self.episodes, "actor": copy(self.actor),
                "novelty": copy(self.novelty) if self.novelty is not None else None}

    def state_dict(self) -> dict[str, Any] | None:
        """What ``last.pt`` keeps to resume the evaluations: counts, best and greedy-solved so far, ``best.pt``'s
        payload; ``None`` when evaluation is off."""
        return dict(self._state) if self.every is not None else None

    def close(self) -> None:
        if self._table is not None:
            self._table.close()
