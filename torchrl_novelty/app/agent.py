"""One agent of a :class:`~torchrl_novelty.app.trainer.Trainer`: a whole run, with its own run dir and random streams.

An :class:`Agent` holds everything one seed's run is made of (env and collector, replay buffer,
detector, Q-network, optimizers, schedule, counters, metrics and greedy evaluation) and does the
steps of the paper's algorithm on it: collect, store, learn, finish episodes. The Trainer calls the
steps; the callbacks (:mod:`~torchrl_novelty.app.callbacks`) log, save and stop.

Agents trained side by side in one process stay independent: each has its own generators of torch
and ``random``, swapped in around each of its steps (:meth:`Agent.own_random_state`), so a seed's
``metrics.csv`` is the same file alone or beside others (tested). numpy's global generator is
seeded before an agent is built and not swapped: the loop draws nothing from it (a resumed run, which
does not restore it, writes the same file as an uninterrupted one), and swapping it would cost about
0.1 ms a frame.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from torchrl_novelty.app.builders import Components, build, components_state, load_components_state
from torchrl_novelty.app.checkpoint import CheckpointError, Progress
from torchrl_novelty.app.config import ConfigError
from torchrl_novelty.app.envs import env_threshold
from torchrl_novelty.app.episodes import check_one_write_per_frame, episode_observations
from torchrl_novelty.app.greedy_eval import GreedyEvaluator, greedy_summary
from torchrl_novelty.app.metrics import MetricsWriter, cpu_model
from torchrl_novelty.app.provenance import provenance
from torchrl_novelty.app.resume import run_config
from torchrl_novelty.app.rundir import (RUN_DIR_FORMAT, buffer_dir, continuation_problem, discard_earlier_outputs,
                                        read_summary, save_overrides, save_resumable, write_summary)
from torchrl_novelty.app.stops import FINISHED_STOPS, GOAL_STOPS, StopReason, budget_left

__all__ = ["Agent", "NonFiniteError", "RunSpec", "finished_episodes", "open_agent", "optimizer_step", "run_summary"]

log = logging.getLogger(__name__)


class NonFiniteError(RuntimeError):
    """A NaN or inf appeared in a reward, a loss or the action values; the message says where and when."""


@dataclass(frozen=True)
class RunSpec:
    """One run for the Trainer, as planned: what its dir holds is read when the Trainer opens it, under its lock.

    Attributes:
        cfg: its config (one seed), validated.
        run_dir: where it trains.
        resume: ``None`` (fresh), ``"auto"`` (continue ``run_dir``'s ``last.pt`` if there is one, else
            fresh) or ``"required"`` (continue it); see :func:`~torchrl_novelty.app.resume.run_config`.
        budget: on resume, the ``budget`` keys that replace the run's own.
        overrides: the command-line overrides that made ``cfg``, saved in a fresh run's ``overrides.yaml``.
    """

    cfg: DictConfig
    run_dir: Path
    resume: str | None = None
    budget: Mapping[str, Any] = field(default_factory=dict)
    overrides: Sequence[str] | None = None


def optimizer_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, clip: float) -> None:
    """Backward, global gradient-norm clip at ``clip``, one step of ``optimizer``."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for group in optimizer.param_groups for p in group["params"]]
    torch.nn.utils.clip_grad_norm_(params, clip)
    optimizer.step()


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


class Agent:
    """One seed's run (see the module's doc); made by :func:`open_agent`, stepped by the Trainer.

    Attributes a callback reads: ``cfg``, ``run_dir``, ``parts`` (the built
    :class:`~torchrl_novelty.app.builders.Components`), ``progress`` (episodes, frames, updates, stop
    reason: a callback that stops the run sets ``progress.stop_reason``), ``metrics``, ``evaluator``,
    ``config_yaml``; after the run, ``summary`` and, when it diverged, ``error``.
    """

    def __init__(self, cfg: DictConfig, run_dir: Path, checkpoint: dict | None, progress: Progress, parts: Components,
                 collector: Collector) -> None:
        self.cfg, self.run_dir, self.parts, self.progress = cfg, run_dir, parts, progress
        self._collector, self._frames = collector, iter(collector)
        self.config_yaml = OmegaConf.to_yaml(cfg, resolve=True)
        (self.run_dir / "config.yaml").write_text(self.config_yaml)
        resumed = checkpoint is not None
        self.metrics = MetricsWriter(self.run_dir, cfg.logger.backend, f"{cfg.env.name}_{cfg.reward.mode}",
                                     resume_episode=progress.episode if resumed else None,
                                     resume_frames=progress.frames if resumed else None)
        self.evaluator = GreedyEvaluator(self.run_dir, cfg, parts.actor, parts.novelty, parts.threshold,
                                         self.config_yaml, self.metrics,
                                         state=checkpoint.get("evaluation") if resumed else None,
                                         frames=progress.frames)
        updates = cfg.collector.updates_per_batch
        self._updates_per_batch = cfg.collector.frames_per_batch if updates is None else updates
        self._bf16 = torch.autocast(torch.device(cfg.device).type, dtype=torch.bfloat16,
                                    enabled=cfg.perf.precision == "bf16")
        self._score_after_detector_step = cfg.timing.name == "update" and cfg.timing.detector_step_first
        self._stored_keys = ["observation", "action", ("next", "observation"), ("next", "reward"),
                             ("next", "terminated")]
        if parts.novelty is not None and cfg.timing.name == "stored":
            self._stored_keys.append(("next", "intrinsic_reward"))
        self._episode_losses: dict[str, list[float]] = {"loss_dqn": [], "loss_novelty": []}
        self._random_state = _random_state(cfg.device)
        self._trained_seconds = progress.wall_time  # its earlier sessions', then its own turns in this one
        self._turn_start: float | None = None
        self.summary: dict[str, Any] | None = None
        self.error: str | None = None

    @property
    def seed(self) -> int:
        return self.cfg.seed

    @property
    def stopped(self) -> bool:
        return self.progress.stop_reason is not None

    @contextmanager
    def own_random_state(self) -> Iterator[None]:
        """Runs the block as this agent's turn: with its generators (torch, ``random``), kept for its
        next step, and its time counted as this run's (:meth:`wall_time`)."""
        _set_random_state(self._random_state)
        self._turn_start = time.perf_counter()
        try:
            yield
        finally:
            self._trained_seconds = self.wall_time()
            self._turn_start = None
            self._random_state = _random_state(self.cfg.device)

    # The steps of the paper's algorithm, in the order the Trainer calls them.

    def collect(self) -> TensorDictBase:
        """The next ``collector.frames_per_batch`` frames of the exploring policy."""
        return next(self._frames)

    def store(self, batch: TensorDictBase) -> int:
        """Stores the frames, then anneals the temperature by as many; returns the frame count before them."""
        frames_before = self.progress.frames
        self.parts.buffer.extend(batch.select(*self._stored_keys))
        self.parts.exploration.step(batch.numel())
        self.progress.frames += batch.numel()
        return frames_before

    def learn(self) -> Iterator[dict[str, float]]:
        """One detector step and one Q step per frame (the paper), once the buffer holds a batch; yields the losses."""
        if len(self.parts.buffer) < self.cfg.buffer.batch_size:
            return
        for _ in range(self._updates_per_batch):
            losses = self._update()
            for key, value in losses.items():
                self._episode_losses[key].append(value)
            yield losses

    def _update(self) -> dict[str, float]:
        """One gradient step of the detector and one of the Q-network on a sampled batch."""
        parts, cfg = self.parts, self.cfg
        batch = parts.buffer.sample()  # timing=update: NoveltyReward recomputes the reward here ...
        losses = {}
        # rewards, Q targets and losses stay fp32 under a bf16 autocast
        if parts.novelty is not None:
            with self._bf16:
                loss_novelty = parts.novelty_loss(batch)["loss_novelty"].float()
            self._check_finite(loss_novelty, "loss_novelty")
            if parts.novelty_optimizer is not None:
                optimizer_step(parts.novelty_optimizer, loss_novelty, cfg.novelty.grad_clip)
            losses["loss_novelty"] = loss_novelty.item()
            if self._score_after_detector_step:
                parts.novelty(batch)  # ... or here, after the detector's step
            self._check_finite(batch["next", "intrinsic_reward"], "intrinsic reward")
        with self._bf16:
            loss_dqn = parts.dqn_loss(batch)["loss"]
        self._check_finite(loss_dqn, "loss_dqn")
        optimizer_step(parts.dqn_optimizer, loss_dqn, cfg.agent.grad_clip)
        parts.target_updater.step()
        self.progress.updates += 1
        losses["loss_dqn"] = loss_dqn.item()
        return losses

    def _check_finite(self, value: torch.Tensor, what: str) -> None:
        if not torch.isfinite(value).all():
            raise NonFiniteError(f"non-finite {what} at frame {self.progress.frames} "
                                 f"(update {self.progress.updates + 1})")

    def finished_episodes(self, batch: TensorDictBase, frames_before: int) -> list[dict[str, Any]]:
        """One partial metrics row per episode that ended in ``batch`` (see :func:`finished_episodes`)."""
        return finished_episodes(self.parts, batch, frames_before)

    def end_episode(self, row: dict[str, Any]) -> dict[str, Any]:
        """Counts the episode of a :meth:`finished_episodes` row and completes the row for ``metrics.csv``."""
        progress, parts = self.progress, self.parts
        progress.episode += 1
        progress.episode_end_frame = row["frames"]
        elapsed = self.wall_time()
        row.update(
            episode=progress.episode, temperature=parts.exploration.temperature.item(),
            loss_dqn=_mean(self._episode_losses["loss_dqn"]), loss_novelty=_mean(self._episode_losses["loss_novelty"]),
            reward_mean=parts.novelty.mean.item() if parts.novelty else None,
            reward_std=parts.novelty.std.item() if parts.novelty else None,
            updates=progress.updates, wall_time=elapsed, fps=progress.frames / max(elapsed, 1e-9),
        )
        self._episode_losses = {key: [] for key in self._episode_losses}
        return row

    def wall_time(self) -> float:
        """Seconds this run has trained, its earlier sessions included: its own turns only, so that agents
        sharing a process each count their own time (and a run's frames/s is its own)."""
        turn = time.perf_counter() - self._turn_start if self._turn_start is not None else 0.0
        return self._trained_seconds + turn

    def diverged(self, err: Exception) -> None:
        """Stops the run on a NaN or inf: ``err`` is a :class:`NonFiniteError`, or the actor's refusal to act."""
        what = err if isinstance(err, NonFiniteError) else (
            f"non-finite action values at frame {self.progress.frames} (after update {self.progress.updates})")
        self.progress.stop_reason = StopReason.NON_FINITE
        self.error = f"{what}; checkpoint saved to {self.run_dir / 'last.pt'}"

    def save_last(self, with_buffer: bool = True) -> None:
        """Writes the resumable ``last.pt`` (with the replay buffer unless ``with_buffer=False``)."""
        self.progress.wall_time = self.wall_time()
        save_resumable(self.run_dir, {
            "kind": "training", "config": self.config_yaml, "progress": asdict(self.progress),
            "state": components_state(self.parts), "evaluation": self.evaluator.state_dict(),
            "rng": {"torch": torch.get_rng_state(), "python": random.getstate()},
        }, self.parts.buffer if with_buffer else None)

    def write_summary(self) -> dict[str, Any]:
        self.summary = run_summary(self.cfg, self.run_dir, self.parts.threshold, self.progress,
                                   self.evaluator.state_dict(), self.error)
        return self.summary

    def close(self) -> None:
        """Releases the collector, the evaluation table and the loggers (the run dir keeps what they wrote)."""
        self._collector.shutdown()
        self.evaluator.close()
        self.metrics.close()


def finished_episodes(parts: Components, batch: TensorDictBase, frames_before: int) -> list[dict[str, Any]]:
    """One partial metrics row per episode that ended in ``batch``, already in ``parts.buffer``: its last frame,
    length, extrinsic score and intrinsic score (``timing=update``: its next states scored by the detector as
    it is now)."""
    nxt = batch["next"]
    rows = []
    ended = nxt["done"].reshape(-1).nonzero().reshape(-1).tolist()
    if ended:
        check_one_write_per_frame(parts.buffer, frames_before + batch.numel())
    for i in ended:
        frames_end, length = frames_before + i + 1, int(nxt["step_count"][i])
        if parts.episode_scorer is not None:
            next_obs = episode_observations(parts.buffer, frames_end, length, ("next", "observation"))
            intrinsic_score = parts.episode_scorer.intrinsic_reward(next_obs).sum().item()
        elif "episode_intrinsic_reward" in nxt.keys():
            intrinsic_score = float(nxt["episode_intrinsic_reward"][i])
        else:
            intrinsic_score = None
        rows.append({"frames": frames_end, "length": length, "score": float(nxt["episode_reward"][i]),
                     "intrinsic_score": intrinsic_score})
    return rows


def _random_state(device: str) -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "python": random.getstate()}
    if torch.device(device).type == "cuda":
        state["cuda"], state["device"] = torch.cuda.get_rng_state(device), device
    return state


def _set_random_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    if "cuda" in state:
        torch.cuda.set_rng_state(state["cuda"], state["device"])


def open_agent(spec: RunSpec) -> Agent | dict[str, Any]:
    """Builds the run ``spec`` describes (restored from its checkpoint on resume); the caller holds its dir's lock.

    Returns:
        the :class:`Agent`, ready to step; or, for a resumed run its stop rule or budget had already
        finished, its summary (nothing is built).

    Raises:
        NonFiniteError: on resume, the run had diverged.
        ConfigError, CheckpointError: the checkpoint cannot continue under ``spec.cfg``.
    """
    run_dir = spec.run_dir
    cfg, checkpoint = run_config(spec.cfg, run_dir, spec.resume, spec.budget)
    progress = Progress(**checkpoint["progress"]) if checkpoint else Progress()
    if progress.stop_reason == StopReason.NON_FINITE:  # what it diverged from is not a state to go on from
        raise NonFiniteError(f"{run_dir} diverged at frame {progress.frames} (stop_reason non_finite); there is "
                             "nothing to resume: train it again in a new run dir")
    if progress.stop_reason in FINISHED_STOPS:
        if progress.stop_reason in GOAL_STOPS or not budget_left(cfg.budget, progress.episode, progress.frames):
            log.info("run in %s already finished (%s); nothing to resume", run_dir, progress.stop_reason)
            summary = read_summary(run_dir)
            if summary is not None:
                return summary
            # a continuation that died (SIGKILL, a second Ctrl-C) had removed it; last.pt still holds the outcome
            return run_summary(cfg, run_dir, env_threshold(cfg.env.id, cfg.env.threshold), progress,
                               checkpoint.get("evaluation"))
        problem = continuation_problem(run_dir, checkpoint)
        if problem:
            raise ConfigError(f"resume: {run_dir} {problem}")
        log.info("continuing %s past its %s stop (episode %d, frame %d)", run_dir, progress.stop_reason,
                 progress.episode, progress.frames)
    elif checkpoint and not budget_left(cfg.budget, progress.episode, progress.frames):
        raise ConfigError(f"resume: {run_dir} is at episode {progress.episode}, frame {progress.frames}, "
                          f"past the budget given (max_episodes={cfg.budget.max_episodes}, "
                          f"max_frames={cfg.budget.max_frames})")
    progress.stop_reason = None
    torch.set_num_threads(cfg.threads)  # the run's own: a resumed run keeps the config it was started with
    _seed(cfg.seed)
    parts = build(cfg, first_episode=progress.episode)
    # Building a process's first env imports modules that draw from ``random`` (with stable-baselines3
    # installed, torchrl's GymEnv imports it and rich); seeded again, a run starts the same first or not.
    random.seed(cfg.seed)
    # The batch is copied into the buffer at once, so the collector may reuse one tensordict.
    collector = Collector(parts.env, parts.policy, frames_per_batch=cfg.collector.frames_per_batch,
                          total_frames=-1, device=cfg.device, auto_register_policy_transforms=False,
                          track_traj_ids=False, return_same_td=True)
    if checkpoint:
        _restore(parts, checkpoint, run_dir, progress)
    # Only now that the run is built (and restored) does the dir become this run's: a failure before
    # leaves the earlier run's outputs as they were.
    discard_earlier_outputs(run_dir, continuing=checkpoint is not None)
    if spec.overrides is not None and checkpoint is None:
        save_overrides(run_dir, spec.overrides)
    return Agent(cfg, run_dir, checkpoint, progress, parts, collector)


def _restore(parts: Components, checkpoint: dict, run_dir: Path, progress: Progress) -> None:
    try:
        load_components_state(parts, checkpoint["state"])
    except (RuntimeError, KeyError) as err:
        raise CheckpointError(
            f"{run_dir / 'last.pt'} does not fit the model its config builds "
            f"(written by another version?): {str(err).strip().splitlines()[0]}"
        ) from None
    saved_buffer = buffer_dir(run_dir, checkpoint)
    if saved_buffer is None:
        raise CheckpointError(f"resume: {run_dir / 'last.pt'} names no replay buffer directory found in {run_dir}")
    parts.buffer.loads(str(saved_buffer))
    if parts.buffer.write_count != progress.frames:  # possible with a buffer/ from before saves were paired
        raise CheckpointError(
            f"{saved_buffer} holds {parts.buffer.write_count} frames, {run_dir / 'last.pt'} is at frame "
            f"{progress.frames}: they come from two different saves; this run cannot continue exactly"
        )
    torch.set_rng_state(checkpoint["rng"]["torch"])
    random.setstate(checkpoint["rng"]["python"])


def run_summary(cfg: DictConfig, run_dir: Path, threshold: float, progress: Progress,
                evaluation: dict[str, Any] | None, error: str | None = None) -> dict[str, Any]:
    """Writes and returns ``summary.json``: the outcome of the run, its budget's use, the machine and provenance
    (and for a diverged run, ``error``: its one-line error)."""
    summary = {
        # the paper's success: a first win within the budget (stop=greedy_solved trains on past it)
        "solved": progress.first_win_frames is not None,
        "stop_reason": progress.stop_reason,
        "episodes": progress.episode,
        # frames to solve: the winning episode's last frame, not the end of the batch it came in
        "frames": progress.episode_end_frame if progress.stop_reason == StopReason.SOLVED else progress.frames,
        "updates": progress.updates,
        "winning_score": progress.winning_score,
        "first_win_episode": progress.first_win_episode,
        "first_win_frames": progress.first_win_frames,
        **greedy_summary(evaluation),
        "threshold": threshold,
        "wall_time": progress.wall_time,
        "machine": cpu_model(),
        "env": cfg.env.id, "reward": cfg.reward.mode, "timing": cfg.timing.name, "seed": cfg.seed,
        "format": RUN_DIR_FORMAT, "provenance": provenance(cfg.threads),
        **({"error": error} if error is not None else {}),
    }
    write_summary(run_dir, summary)
    return summary
