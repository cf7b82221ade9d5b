"""The Trainer: the paper's algorithm for a list of runs, ``slots`` of them at a time, in one process.

Each run is an :class:`~torchrl_novelty.app.agent.Agent` (one seed, its own run dir and random
streams). The loop steps every active agent in turn through the algorithm (Kubovčik et al., Sensors
2023): collect a frame, store it, sample a batch, train the detector, train the Q-network,
soft-update the target (with the temperature annealed per frame), and at an episode's end the stop
rule. Logging, the progress bar, the stop rule, checkpoints and evaluation are callbacks
(:mod:`~torchrl_novelty.app.callbacks`). An agent that stops (solved, out of budget, interrupted,
diverged) leaves its slot to the next run of the list; a diverged one stops alone, its error in its
own ``summary.json`` (``error``) and a log line, while the others train on.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from contextlib import ExitStack
from typing import Any

from torchrl_novelty.app.agent import Agent, NonFiniteError, RunSpec, open_agent
from torchrl_novelty.app.callbacks import Callback
from torchrl_novelty.app.checkpoint import CheckpointError
from torchrl_novelty.app.config import ConfigError
from torchrl_novelty.app.rundir import run_dir_lock
from torchrl_novelty.app.signals import StopRequest
from torchrl_novelty.modules import NonFiniteActionValues

__all__ = ["Trainer"]

log = logging.getLogger(__name__)


class Trainer:
    """Trains ``runs``, at most ``slots`` at once, calling ``callbacks`` at the points they name.

    Args:
        runs: the runs, in order; each claims its run dir (a lock) while it trains.
        callbacks: called for every agent, in order (see :mod:`~torchrl_novelty.app.callbacks`).
        slots: how many agents train at once (``None``: all of them). Agents are independent, so
            the outcome of each is the same for any number of slots.
        stop: once it is requested, no further run starts (the stop rule ends those that train).

    Example:
        >>> trainer = Trainer([], callbacks=[])
        >>> trainer.fit()
        []
    """

    def __init__(self, runs: Iterable[RunSpec], callbacks: Sequence[Callback], slots: int | None = None,
                 stop: StopRequest | None = None) -> None:
        self.runs, self.callbacks, self.slots, self.stop = list(runs), list(callbacks), slots, stop
        self.errors: dict[int, Exception] = {}

    def fit(self) -> list[dict[str, Any]]:
        """Trains every run to its stop; returns their summaries in the order of the runs (``None`` for a
        run a stop request kept from starting).

        A run that fails alone is logged and its error kept in :attr:`errors` (by the run's index): a
        diverged agent (a :class:`~torchrl_novelty.app.agent.NonFiniteError`; its summary has
        ``stop_reason`` ``non_finite``), or a run that could not start (a bad checkpoint, a run dir in
        use: its summary is ``None``). The others train on.
        """
        summaries: list[dict[str, Any] | None] = [None] * len(self.runs)
        waiting = list(enumerate(self.runs))
        active: list[tuple[int, Agent, ExitStack]] = []
        try:
            while waiting or active:
                if self.stop is not None and self.stop.requested:
                    waiting.clear()
                while waiting and len(active) < (self.slots or len(self.runs)):
                    index, spec = waiting.pop(0)
                    try:
                        opened = self._open(spec)
                    except (ConfigError, CheckpointError, FileNotFoundError, NonFiniteError) as err:
                        self._failed(index, spec, err)
                        continue
                    if isinstance(opened, dict):  # resumed, and already finished
                        summaries[index] = opened
                    else:
                        active.append((index, *opened))
                for entry in list(active):
                    index, agent, claim = entry
                    self._step(agent)
                    if agent.stopped:
                        active.remove(entry)
                        summaries[index] = self._finish(agent, claim)
                        if agent.error:
                            self._failed(index, agent, NonFiniteError(agent.error))
        finally:
            for _, agent, claim in active:  # aborted (an exception, a second Ctrl-C): closed, not saved
                with claim:
                    self._close(agent)
        return summaries

    def _failed(self, index: int, run: RunSpec | Agent, err: Exception) -> None:
        self.errors[index] = err
        if len(self.runs) > 1:  # a single run's error is its caller's to report
            log.error("%s: %s", run.run_dir, err)

    def _open(self, spec: RunSpec) -> tuple[Agent, ExitStack] | dict[str, Any]:
        claim = ExitStack()
        spec.run_dir.mkdir(parents=True, exist_ok=True)
        with claim:
            claim.enter_context(run_dir_lock(spec.run_dir))
            opened = open_agent(spec)
            if isinstance(opened, dict):
                return opened
            try:
                with opened.own_random_state():
                    self._call("on_agent_start", opened)
            except BaseException:
                self._close(opened)
                raise
            return opened, claim.pop_all()

    def _step(self, agent: Agent) -> None:
        """One batch of the algorithm for ``agent``, with its own random streams."""
        with agent.own_random_state():
            try:
                batch = agent.collect()  # the exploring policy's next frames
                frames_before = agent.store(batch)  # into the replay buffer; the temperature anneals
                for losses in agent.learn():  # sample; train the detector, then the Q-network; soft-update
                    self._call("on_update", agent, losses)
                self._call("on_frames", agent)
                for row in agent.finished_episodes(batch, frames_before):
                    self._call("on_episode_end", agent, agent.end_episode(row))  # log; stop rule; checkpoint
                    if agent.stopped:
                        return
                self._call("on_batch_end", agent)
            except (NonFiniteError, NonFiniteActionValues) as err:
                # NonFiniteActionValues: an update left weights whose Q-values are NaN or inf; the policy met them
                agent.diverged(err)

    def _finish(self, agent: Agent, claim: ExitStack) -> dict[str, Any]:
        with claim, agent.own_random_state():
            try:
                self._call("on_agent_end", agent)
            finally:
                self._close(agent)
            return agent.write_summary()  # last: a run dir with a summary.json holds a finished run

    def _close(self, agent: Agent) -> None:
        try:
            self._call("on_close", agent)
        finally:
            agent.close()

    def _call(self, point: str, agent: Agent, *args: Any) -> None:
        for callback in self.callbacks:
            getattr(callback, point)(agent, *args)
