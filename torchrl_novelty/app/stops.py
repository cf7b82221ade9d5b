"""Why a run stopped, and whether its budget lets it go on."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["BUDGET_STOPS", "FINISHED_STOPS", "GOAL_STOPS", "OUTCOME_STOPS", "STOP_RULES", "StopReason", "budget_left"]

#: The config's ``stop``: ``first_win`` (the paper's: the first training episode above the threshold ends the
#: run) or ``greedy_solved`` (the run trains on past its first win until a greedy evaluation's mean is above it).
STOP_RULES = ("first_win", "greedy_solved")


class StopReason:
    """Why a run stopped: ``summary.json``'s ``stop_reason``, kept as plain strings so that the JSON and
    the checkpoints (read with ``weights_only=True``) hold them as they are.

    Example:
        >>> StopReason.MAX_FRAMES in BUDGET_STOPS, StopReason.INTERRUPTED in FINISHED_STOPS
        (True, False)
    """

    SOLVED = "solved"  #: an episode's extrinsic score beat the env's threshold
    GREEDY_SOLVED = "greedy_solved"  #: ``stop=greedy_solved``: a greedy evaluation's mean beat the threshold
    MAX_EPISODES = "max_episodes"
    MAX_FRAMES = "max_frames"
    INTERRUPTED = "interrupted"  #: SIGINT or SIGTERM; the run can resume
    NON_FINITE = "non_finite"  #: a NaN or inf in a reward, a loss or the action values


#: Stop reasons of a run its stop rule ended: it does not continue, whatever the budget.
GOAL_STOPS = (StopReason.SOLVED, StopReason.GREEDY_SOLVED)
#: Stop reasons of a run its budget stopped: it can continue under a larger one.
BUDGET_STOPS = (StopReason.MAX_EPISODES, StopReason.MAX_FRAMES)
#: Stop reasons of a finished run (not interrupted, not broken by a NaN).
FINISHED_STOPS = (*GOAL_STOPS, *BUDGET_STOPS)
#: Stop reasons of a run whose outcome is known: finished, or diverged (a NaN is a failure of the method).
OUTCOME_STOPS = (*FINISHED_STOPS, StopReason.NON_FINITE)


def budget_left(budget: Mapping[str, Any], episodes: int, frames: int) -> bool:
    """Whether a run at ``episodes`` and ``frames`` is within ``budget`` (``max_episodes``, ``max_frames``).

    Example:
        >>> budget_left({"max_episodes": 2000, "max_frames": 150000}, 750, 150000)
        False
        >>> budget_left({"max_episodes": 2000, "max_frames": None}, 750, 150000)
        True
    """
    return episodes < budget["max_episodes"] and frames < (budget["max_frames"] or float("inf"))
