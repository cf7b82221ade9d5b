"""The training loop and the paper's stop rule.

One loop, top to bottom: collect a frame, store it, sample a batch, train the
detector, train the Q-network, soft-update the target, anneal the temperature,
every ``eval.every`` frames evaluate the greedy policy on an env of its own,
and at each episode end log it and apply the stop rule (Kubovčik et al.,
Sensors 2023: up to 2000 episodes; success at the first training episode whose
extrinsic return is above the threshold, whose policy is saved as the winner;
``stop=greedy_solved`` trains on until a greedy evaluation's mean is above it).
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Mapping, Sequence
from contextlib import nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from tqdm.auto import tqdm

from torchrl_novelty.app.builders import Components, build, components_state, load_components_state
from torchrl_novelty.app.checkpoint import CheckpointError, Progress, load_checkpoint, save_checkpoint
from torchrl_novelty.app.greedy_eval import GreedyEvaluator, greedy_summary
from torchrl_novelty.app.rundir import (RUN_DIR_FORMAT, WINNER_FILE, buffer_dir, continuation_problem,
                                        discard_earlier_outputs, read_summary, run_dir_lock, save_overrides,
                                        save_resumable, write_summary)
from torchrl_novelty.app.overrides import resume_override
from torchrl_novelty.app.config import ConfigError, validate
from torchrl_novelty.app.stops import FINISHED_STOPS, GOAL_STOPS, StopReason, budget_left
from torchrl_novelty.app.envs import env_threshold
from torchrl_novelty.app.episodes import check_one_write_per_frame, episode_observations, winning_and_other_states
from torchrl_novelty.app.metrics import MetricsWriter, cpu_model
from torchrl_novelty.app.provenance import provenance
from torchrl_novelty.modules import NonFiniteActionValues
from torchrl_novelty.app.signals import StopRequest

__all__ = ["NonFiniteError", "Progress", "train"]

log = logging.getLogger(__name__)


class NonFiniteError(RuntimeError):
    """A NaN or inf appeared in a reward, a loss or the action values; the message says where and when."""


def _check_finite(value: torch.Tensor, what: str, progress: Progress) -> None:
    if not torch.isfinite(value).all():
        raise NonFiniteError(f"non-finite {what} at frame {progress.frames} (update {progress.updates + 1})")


def _optimizer_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, clip: float) -> None:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for group in optimizer.param_groups for p in group["params"]]
    torch.nn.utils.clip_grad_norm_(params, clip)
    optimizer.step()


@dataclass(frozen=True)
class _UpdateSettings:
    """What an update needs from the config, read once before the loop."""

    autocast: torch.autocast  # perf.precision=bf16: the networks' matmuls in bfloat16
    dqn_clip: float
    novelty_clip: float
    score_after_detector_step: bool  # timing.detector_step_first: the authors' order

    @classmethod
    def from_config(cls, cfg: DictConfig) -> _UpdateSettings:
        bf16 = cfg.perf.precision == "bf16"
        return cls(
            autocast=torch.autocast(torch.device(cfg.device).type, dtype=torch.bfloat16, enabled=bf16),
            dqn_clip=cfg.agent.grad_clip,
            novelty_clip=cfg.novelty.grad_clip,
            score_after_detector_step=cfg.timing.name == "update" and cfg.timing.detector_step_first,
        )


def _update(parts: Components, settings: _UpdateSettings, progress: Progress) -> dict[str, float]:
    """One gradient step of the detector and one of the Q-network on a sampled batch."""
    batch = parts.buffer.sample()  # timing=update: NoveltyReward recomputes the reward here ...
    losses = {}
    # rewards, Q targets and losses stay fp32 under a bf16 autocast
    if parts.novelty is not None:
        with settings.autocast:
            loss_novelty = parts.novelty_loss(batch)["loss_novelty"].float()
        _check_finite(loss_novelty, "loss_novelty", progress)
        if parts.novelty_optimizer is not None:
            _optimizer_step(parts.novelty_optimizer, loss_novelty, settings.novelty_clip)
        losses["loss_novelty"] = loss_novelty.item()
        if settings.score_after_detector_step:
            parts.novelty(batch)  # ... or here, after the detector's step
        _check_finite(batch["next", "intrinsic_reward"], "intrinsic reward", progress)
    with settings.autocast:
        loss_dqn = parts.dqn_loss(batch)["loss"]
    _check_finite(loss_dqn, "loss_dqn", progress)
    _optimizer_step(parts.dqn_optimizer, loss_dqn, settings.dqn_clip)
    parts.target_updater.step()
    progress.updates += 1
    losses["loss_dqn"] = loss_dqn.item()
    return losses


def _finished_episodes(parts: Components, batch: TensorDictBase, frames_before: int) -> list[dict[str, Any]]:
    """One partial metrics row per episode that ended in ``batch`` (already in the buffer)."""
    nxt = batch["next"]
    rows = []
    ended = nxt["done"].reshape(-1).nonzero().reshape(-1).tolist()
    if ended:
        check_one_write_per_frame(parts.buffer, frames_before + batch.numel())
    for i in ended:
        frames_end, length = frames_before + i + 1, int(nxt["step_count"][i])
        if parts.episode_scorer is not None:  # timing=update: its next states, scored by the detector as it is now
            next_obs = episode_observations(parts.buffer, frames_end, length, ("next", "observation"))
            intrinsic_score = parts.episode_scorer.intrinsic_reward(next_obs).sum().item()
        elif "episode_intrinsic_reward" in nxt.keys():
            intrinsic_score = float(nxt["episode_intrinsic_reward"][i])
        else:
            intrinsic_score = None
        rows.append({"frames": frames_end, "length": length, "score": float(nxt["episode_reward"][i]),
                     "intrinsic_score": intrinsic_score})
    return rows


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _resumed_config(run_dir: Path, budget: Mapping[str, Any]) -> tuple[DictConfig, dict]:
    checkpoint = load_checkpoint(run_dir / "last.pt")
    if checkpoint.get("kind") != "training":
        raise ConfigError(f"resume: {run_dir / 'last.pt'} is not a resumable training checkpoint")
    saved = OmegaConf.create(checkpoint["config"])
    saved.resume = None
    for key, value in budget.items():
        if key not in saved.budget:
            raise ConfigError(f"resume: unknown budget key {key!r}; valid: {', '.join(saved.budget)}")
        saved.budget[key] = value
    return saved, checkpoint


def train(cfg: DictConfig, run_dir: str | Path, budget: Mapping[str, Any] | None = None,
          overrides: Sequence[str] | None = None, stop: StopRequest | None = None) -> dict[str, Any]:
    """Trains the agent described by ``cfg``, writing its outputs to ``run_dir``.

    ``run_dir`` receives ``config.yaml``, ``metrics.csv``, ``timing.csv``,
    ``winner.pt`` (when solved), ``last.pt`` (resumable) with ``buffer-*/`` (unless
    its stop rule ended it), with ``eval.every`` set ``greedy_eval.csv`` and ``best.pt``,
    logger files under ``logs/`` and a one-line ``summary.json``. With
    ``cfg.resume=<run dir>`` the run continues there from its ``last.pt``, with the
    config it was started with; ``cfg.resume=auto`` does so from ``run_dir`` itself
    when it holds a ``last.pt`` (a requeued or re-launched job) and starts afresh otherwise.

    Args:
        cfg: the app's config (see ``conf/``).
        run_dir: where the run writes; ignored when resuming a run dir.
        budget: on resume, ``budget`` keys that replace the run's own (``run.py`` passes those
            given on its command line). A run stopped by its budget at an episode's end then
            continues to the new one, as if it had been started with it.
        overrides: the command-line overrides that made ``cfg``. A fresh run saves them in
            ``overrides.yaml`` once it is built (the report groups runs by them).
        stop: the stop request to poll, entered by the caller (``run.py`` spans a sweep's job with
            one, so that a signal before training starts, or in an episode that ends the run
            anyway, still ends the sweep). By default ``train`` makes its own.

    Returns:
        the summary (also written to ``summary.json``).

    Raises:
        ConfigError: a config value is invalid (before anything is built).
        NonFiniteError: a reward, a loss or the action values became NaN/inf (after saving ``last.pt``);
            resuming such a run raises it again and trains nothing.
        CheckpointError: on resume, ``last.pt`` does not fit the config, or its replay buffer is missing or does not fit it;
            :class:`~torchrl_novelty.app.checkpoint.RunDirInUse`: another process is training in ``run_dir``.
    """
    checkpoint = None
    resume = cfg.get("resume")
    if resume == "auto":
        resume = run_dir if (Path(run_dir) / "last.pt").is_file() else None
    if resume:
        run_dir = Path(resume)
        cfg, checkpoint = _resumed_config(run_dir, budget or {})
        log.info("resuming %s with the config it was started with (overrides other than budget.* are ignored)",
                 run_dir)
    validate(cfg)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with run_dir_lock(run_dir):
        return _train(cfg, run_dir, checkpoint, stop, overrides)


def _train(cfg: DictConfig, run_dir: Path, checkpoint: dict | None, stop: StopRequest | None,
           overrides: Sequence[str] | None) -> dict[str, Any]:
    torch.set_num_threads(cfg.threads)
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
            return _write_summary(run_dir, cfg, env_threshold(cfg.env.id, cfg.env.threshold), progress,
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
    _seed(cfg.seed)
    parts = build(cfg, first_episode=progress.episode)
    # The batch is copied into the buffer at once, so the collector may reuse one tensordict.
    collector = Collector(parts.env, parts.policy, frames_per_batch=cfg.collector.frames_per_batch,
                          total_frames=-1, device=cfg.device, auto_register_policy_transforms=False,
                          track_traj_ids=False, return_same_td=True)
    if checkpoint:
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
    # Only now that the run is built (and restored) does the dir become this run's: a failure before
    # leaves the earlier run's outputs as they were.
    discard_earlier_outputs(run_dir, continuing=checkpoint is not None)
    if overrides is not None and checkpoint is None:
        save_overrides(run_dir, overrides)
    config_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    (run_dir / "config.yaml").write_text(config_yaml)
    metrics = MetricsWriter(run_dir, cfg.logger.backend, f"{cfg.env.name}_{cfg.reward.mode}",
                            resume_episode=progress.episode if checkpoint else None,
                            resume_frames=progress.frames if checkpoint else None)
    evaluator = GreedyEvaluator(run_dir, cfg, parts.actor, parts.novelty, parts.threshold, config_yaml, metrics,
                                state=checkpoint.get("evaluation") if checkpoint else None, frames=progress.frames)
    updates_per_batch = cfg.collector.updates_per_batch
    if updates_per_batch is None:
        updates_per_batch = cfg.collector.frames_per_batch
    max_frames = cfg.budget.max_frames or float("inf")
    max_episodes, batch_size = cfg.budget.max_episodes, cfg.buffer.batch_size
    checkpoint_every = cfg.logger.checkpoint_every
    settings = _UpdateSettings.from_config(cfg)
    episode_losses: dict[str, list[float]] = {"loss_dqn": [], "loss_novelty": []}
    stored_keys = ["observation", "action", ("next", "observation"), ("next", "reward"), ("next", "terminated")]
    if parts.novelty is not None and cfg.timing.name == "stored":
        stored_keys.append(("next", "intrinsic_reward"))
    start, wall_before = time.perf_counter(), progress.wall_time

    def save_last(with_buffer: bool = True) -> None:
        progress.wall_time = wall_before + time.perf_counter() - start
        save_resumable(run_dir, {
            "kind": "training", "config": config_yaml, "progress": asdict(progress),
            "state": components_state(parts), "evaluation": evaluator.state_dict(),
            "rng": {"torch": torch.get_rng_state(), "python": random.getstate()},
        }, parts.buffer if with_buffer else None)

    bar = tqdm(total=cfg.budget.max_episodes, initial=progress.episode, unit="ep",
               disable=not cfg.logger.progress, dynamic_ncols=True)
    # The stop request spans the final checkpoint: a repeated SIGTERM cannot kill the save, and a handler
    # installed before (submitit's requeue on SIGUSR2, which exits) runs only once the run is saved.
    with nullcontext(stop) if stop is not None else StopRequest() as stop:
        try:
            for batch in collector:
                # Store the frames, then anneal the temperature by as many frames.
                frames_before = progress.frames
                parts.buffer.extend(batch.select(*stored_keys))
                parts.exploration.step(batch.numel())
                progress.frames += batch.numel()

                # Learn: one detector step and one Q step per frame (paper), once the buffer holds a batch.
                if len(parts.buffer) >= batch_size:
                    for _ in range(updates_per_batch):
                        for key, value in _update(parts, settings, progress).items():
                            episode_losses[key].append(value)

                # Evaluate the greedy policy on its own env (every eval.every frames; training is left as it was).
                evaluator.maybe_evaluate(progress.frames, progress.episode)

                # Log each finished episode and apply the stop rule.
                for row in _finished_episodes(parts, batch, frames_before):
                    progress.episode += 1
                    progress.episode_end_frame = row["frames"]
                    elapsed = wall_before + time.perf_counter() - start
                    row.update(
                        episode=progress.episode, temperature=parts.exploration.temperature.item(),
                        loss_dqn=_mean(episode_losses["loss_dqn"]),
                        loss_novelty=_mean(episode_losses["loss_novelty"]),
                        reward_mean=parts.novelty.mean.item() if parts.novelty else None,
                        reward_std=parts.novelty.std.item() if parts.novelty else None,
                        updates=progress.updates, wall_time=elapsed, fps=progress.frames / max(elapsed, 1e-9),
                    )
                    episode_losses = {key: [] for key in episode_losses}
                    metrics.write(row)
                    bar.update(1)
                    bar.set_postfix({"frames": row["frames"], "score": row["score"],
                                     "intrinsic": row["intrinsic_score"], "T": round(row["temperature"], 4),
                                     "fps": round(row["fps"])})
                    if row["score"] > parts.threshold and progress.first_win_frames is None:
                        progress.first_win_episode, progress.first_win_frames = progress.episode, row["frames"]
                        progress.winning_score = row["score"]
                        save_checkpoint(run_dir / WINNER_FILE, {
                            "kind": "policy", "config": config_yaml, "episode": progress.episode,
                            "frames": row["frames"], "score": row["score"],
                            "actor": parts.actor.state_dict(),
                            "novelty": parts.novelty.state_dict() if parts.novelty else None,
                            "states": winning_and_other_states(parts.buffer, row["frames"], row["length"], cfg.seed),
                        })
                        if cfg.stop == "first_win":
                            progress.stop_reason = StopReason.SOLVED
                            break
                    if progress.episode >= max_episodes:
                        progress.stop_reason = StopReason.MAX_EPISODES
                        break
                    if stop.requested and progress.frames < max_frames:  # else the run is finished: max_frames
                        progress.stop_reason = StopReason.INTERRUPTED
                        break
                    if checkpoint_every and progress.episode % checkpoint_every == 0:
                        save_last()
                if progress.stop_reason is None and cfg.stop == "greedy_solved" and evaluator.solved_frames is not None:
                    progress.stop_reason = StopReason.GREEDY_SOLVED
                if progress.stop_reason is None and progress.frames >= max_frames:
                    progress.stop_reason = StopReason.MAX_FRAMES
                if progress.stop_reason is not None:
                    break
        except (NonFiniteError, NonFiniteActionValues) as err:
            # NonFiniteActionValues: an update left weights whose Q-values are NaN or inf; the policy met them acting
            what = err if isinstance(err, NonFiniteError) else (
                f"non-finite action values at frame {progress.frames} (after update {progress.updates})")
            progress.stop_reason = StopReason.NON_FINITE
            save_last()
            _write_summary(run_dir, cfg, parts.threshold, progress, evaluator.state_dict())
            raise NonFiniteError(f"{what}; checkpoint saved to {run_dir / 'last.pt'}") from None
        finally:
            bar.close()
            collector.shutdown()
            evaluator.close()
            metrics.close()

        save_last(with_buffer=progress.stop_reason not in GOAL_STOPS)  # a run stopped by its budget can continue
        if progress.stop_reason == StopReason.INTERRUPTED:
            log.warning("interrupted: resume with `python run.py %s`", resume_override(run_dir))
        return _write_summary(run_dir, cfg, parts.threshold, progress, evaluator.state_dict())


def _write_summary(
    run_dir: Path, cfg: DictConfig, threshold: float, progress: Progress, evaluation: dict[str, Any] | None
) -> dict[str, Any]:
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
    }
    write_summary(run_dir, summary)
    return summary
