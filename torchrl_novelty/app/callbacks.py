"""What a run does around the algorithm, as callbacks the Trainer calls at named points.

The Trainer (:mod:`~torchrl_novelty.app.trainer`) calls, for each agent:

- ``on_agent_start(agent)`` once its run is built (or restored);
- ``on_update(agent, losses)`` after each gradient step;
- ``on_frames(agent)`` after a batch of frames is stored and learned from;
- ``on_episode_end(agent, row)`` for each finished episode (``row`` is its ``metrics.csv`` row);
  a callback ends the run by setting ``agent.progress.stop_reason``, and the later rows of the
  batch are then not counted;
- ``on_batch_end(agent)`` after the batch's episodes, unless the run stopped at one of them;
- ``on_agent_end(agent)`` once it stopped (solved, out of budget, interrupted, diverged);
- ``on_close(agent)`` always, even when training is aborted by an exception.

The defaults (:func:`default_callbacks`) are, in order: the metrics log, the progress bar, the stop
rule, the periodic checkpoint and the greedy evaluation. Tests and benchmarks add their own.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from tqdm.auto import tqdm

from torchrl_novelty.app.checkpoint import save_checkpoint
from torchrl_novelty.app.episodes import winning_and_other_states
from torchrl_novelty.app.overrides import resume_override
from torchrl_novelty.app.rundir import WINNER_FILE
from torchrl_novelty.app.signals import StopRequest
from torchrl_novelty.app.stops import GOAL_STOPS, StopReason

if TYPE_CHECKING:
    from torchrl_novelty.app.agent import Agent

__all__ = ["Callback", "Checkpoints", "GreedyEvaluation", "MetricsLog", "ProgressBar", "StopRule",
           "default_callbacks"]

log = logging.getLogger(__name__)


class Callback:
    """A hook the Trainer calls at the named points of the module's doc; each method does nothing by default.

    Example:
        >>> class CountEpisodes(Callback):
        ...     def __init__(self):
        ...         self.episodes = {}
        ...     def on_episode_end(self, agent, row):
        ...         self.episodes[agent.seed] = row["episode"]
    """

    def on_agent_start(self, agent: Agent) -> None:
        pass

    def on_update(self, agent: Agent, losses: dict[str, float]) -> None:
        pass

    def on_frames(self, agent: Agent) -> None:
        pass

    def on_episode_end(self, agent: Agent, row: dict[str, Any]) -> None:
        pass

    def on_batch_end(self, agent: Agent) -> None:
        pass

    def on_agent_end(self, agent: Agent) -> None:
        pass

    def on_close(self, agent: Agent) -> None:
        pass


class MetricsLog(Callback):
    """Writes each episode's row to ``metrics.csv`` and the configured logger."""

    def on_episode_end(self, agent: Agent, row: dict[str, Any]) -> None:
        agent.metrics.write(row)


class ProgressBar(Callback):
    """One tqdm bar per agent (episodes of its budget); off with ``logger.progress=false``.

    Args:
        labelled: name each bar for its seed, one line per agent (for several agents in one process).
    """

    def __init__(self, labelled: bool = False) -> None:
        self.labelled = labelled
        self._bars: dict[int, tqdm] = {}
        self._lines: dict[int, int] = {}

    def on_agent_start(self, agent: Agent) -> None:
        cfg = agent.cfg
        used = set(self._lines.values())
        line = self._lines[id(agent)] = min(set(range(len(used) + 1)) - used)  # the first free line
        self._bars[id(agent)] = tqdm(total=cfg.budget.max_episodes, initial=agent.progress.episode, unit="ep",
                                     disable=not cfg.logger.progress, dynamic_ncols=True,
                                     desc=f"seed {agent.seed}" if self.labelled else None,
                                     position=line if self.labelled else None)

    def on_episode_end(self, agent: Agent, row: dict[str, Any]) -> None:
        bar = self._bars[id(agent)]
        bar.update(1)
        bar.set_postfix({"frames": row["frames"], "score": row["score"], "intrinsic": row["intrinsic_score"],
                         "T": round(row["temperature"], 4), "fps": round(row["fps"])})

    def on_close(self, agent: Agent) -> None:
        bar = self._bars.pop(id(agent), None)
        self._lines.pop(id(agent), None)
        if bar is not None:
            bar.close()


class StopRule(Callback):
    """The paper's stop rule and the budget: saves ``winner.pt`` at the first win (``stop=first_win`` ends
    the run there), stops at ``budget.max_episodes`` / ``budget.max_frames``, on a stop request (at an
    episode's end) and, with ``stop=greedy_solved``, at the first greedy evaluation above the threshold."""

    def __init__(self, stop: StopRequest) -> None:
        self.stop = stop

    def on_episode_end(self, agent: Agent, row: dict[str, Any]) -> None:
        progress, cfg = agent.progress, agent.cfg
        if row["score"] > agent.parts.threshold and progress.first_win_frames is None:
            progress.first_win_episode, progress.first_win_frames = progress.episode, row["frames"]
            progress.winning_score = row["score"]
            parts = agent.parts
            save_checkpoint(agent.run_dir / WINNER_FILE, {
                "kind": "policy", "config": agent.config_yaml, "episode": progress.episode,
                "frames": row["frames"], "score": row["score"], "actor": parts.actor.state_dict(),
                "novelty": parts.novelty.state_dict() if parts.novelty else None,
                "states": winning_and_other_states(parts.buffer, row["frames"], row["length"], cfg.seed),
            })
            if cfg.stop == "first_win":
                progress.stop_reason = StopReason.SOLVED
                return
        if progress.episode >= cfg.budget.max_episodes:
            progress.stop_reason = StopReason.MAX_EPISODES
        elif self.stop.requested and progress.frames < (cfg.budget.max_frames or float("inf")):
            progress.stop_reason = StopReason.INTERRUPTED  # else the run is finished: max_frames

    def on_batch_end(self, agent: Agent) -> None:
        progress, cfg = agent.progress, agent.cfg
        if cfg.stop == "greedy_solved" and agent.evaluator.solved_frames is not None:
            progress.stop_reason = StopReason.GREEDY_SOLVED
        elif progress.frames >= (cfg.budget.max_frames or float("inf")):
            progress.stop_reason = StopReason.MAX_FRAMES


class Checkpoints(Callback):
    """Saves ``last.pt`` every ``logger.checkpoint_every`` episodes and when the run stops (without the replay
    buffer once its stop rule ended it: it will not continue).

    Args:
        resume_hint: log the command that resumes an interrupted run (off for the seeds of a list, whose
            whole dir is resumed at once).
    """

    def __init__(self, resume_hint: bool = True) -> None:
        self.resume_hint = resume_hint

    def on_episode_end(self, agent: Agent, row: dict[str, Any]) -> None:
        every = agent.cfg.logger.checkpoint_every
        if not agent.stopped and every and agent.progress.episode % every == 0:
            agent.save_last()

    def on_agent_end(self, agent: Agent) -> None:
        agent.save_last(with_buffer=agent.progress.stop_reason not in GOAL_STOPS)  # a budget stop can continue
        if self.resume_hint and agent.progress.stop_reason == StopReason.INTERRUPTED:
            log.warning("interrupted: resume with `python run.py %s`", resume_override(agent.run_dir))


class GreedyEvaluation(Callback):
    """Evaluates the greedy policy every ``eval.every`` frames on an env of its own (training is left as it was)."""

    def on_frames(self, agent: Agent) -> None:
        agent.evaluator.maybe_evaluate(agent.progress.frames, agent.progress.episode)


def default_callbacks(stop: StopRequest, many: bool = False) -> list[Callback]:
    """What every run does: log, show progress (a bar per seed when ``many``), apply the stop rule,
    checkpoint, evaluate."""
    return [MetricsLog(), ProgressBar(labelled=many), StopRule(stop), Checkpoints(resume_hint=not many),
            GreedyEvaluation()]
