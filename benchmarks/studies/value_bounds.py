"""Do the agents' Q-values stay inside what their rewards allow?

An intrinsic-only agent earns rewards in ``[0, max_reward]`` (ReLU6: 6) per step, so
every true action value lies in ``[0, max_reward / (1 - gamma_intrinsic)]`` (600 at
``gamma=0.99``). A Q-network whose estimates leave that range has diverged: its
greedy choices no longer follow the rewards (issue: reproduce Table 3/4, "where we
fall short, find out why").

For every finished ``reward=intrinsic`` run under the given dirs that kept its
``last.pt`` (the end of training: the win, or the budget), this evaluates the online
Q-network on the same states per env (``--episodes`` episodes of uniformly random
actions, seeded) and reports the share of Q-values outside the range widened by
``--margin`` of its width on both sides (so that a fitted network's small misses do
not count), and their extremes. Per cell (the report's groups) it counts solved and
unsolved runs and how many of each are out of range (more than ``--tolerance`` of their
Q-values outside). Each run's result is cached in its dir as ``value_bounds.json`` (committed with the
run's summary, unlike ``last.pt``), so a run measured once stays in the table on a clone without
its checkpoint; a cache taken with other ``--episodes`` or ``--margin``, or before the run trained
further, is measured again where ``last.pt`` is at hand and left out otherwise.

Example (from the repo root):
    python -m benchmarks.studies.value_bounds benchmarks/results/runs/cartpole-intrinsic-update
"""

from __future__ import annotations

import argparse
import functools
import statistics
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase

from benchmarks.common import RESULTS
from torchrl_novelty.app.rundir import cached_beside
from torchrl_novelty.app.checkpoint import load_checkpoint
from torchrl_novelty.app.envs import make_env
from torchrl_novelty.app.evaluate import load_actor
from torchrl_novelty.analysis.runs import RunRecord, collect_runs, group_name, group_runs

OUT = RESULTS / "value_bounds.md"
#: Seed of the probe episodes, apart from training and evaluation seeds.
PROBE_SEED = 2_000_003
#: Per-run cache of :func:`q_range`, with the settings it was taken with.
CACHE = "value_bounds.json"


@functools.lru_cache(maxsize=None)
def probe_states(env_id: str, episodes: int) -> tuple[EnvBase, TensorDict]:
    """An env of ``env_id`` (for the actors' specs) and the observations of ``episodes`` episodes of
    uniformly random actions in it, the same for every run of ``env_id``."""
    env = make_env(env_id, seed=PROBE_SEED)
    torch.manual_seed(PROBE_SEED)
    states = torch.cat([env.rollout(max_steps=10**6)["observation"] for _ in range(episodes)])
    return env, TensorDict({"observation": states}, [len(states)])


def q_range(record: RunRecord, episodes: int, margin: float) -> dict[str, float]:
    """The run's Q-values on the probe states against ``[0, max_reward / (1 - gamma_intrinsic)]``, widened by ``margin``."""
    env, states = probe_states(record.env, episodes)
    with torch.no_grad():
        values = load_actor(load_checkpoint(record.path / "last.pt"), env)(states.clone())["action_value"]
    bound = record.config.novelty.max_reward / (1.0 - record.config.reward.gamma_intrinsic)
    outside = (values < -margin * bound) | (values > (1 + margin) * bound)
    return {"bound": bound, "min": values.min().item(), "max": values.max().item(),
            "outside": outside.float().mean().item()}


def cached_q_range(record: RunRecord, episodes: int, margin: float) -> dict[str, float] | None:
    """:func:`q_range` from the run's ``value_bounds.json`` when taken with these settings at the frame the
    run ended (not before a resume trained it further) and, where the run has its ``last.pt``, of that very
    file (``last_sha256``: a new run in the dir may end at the same frame), else measured (and cached) where
    the run has its ``last.pt``; ``None`` when it has neither."""
    settings = {"episodes": episodes, "margin": margin, "run_frames": record.summary["frames"]}

    def matches_settings(cached: dict) -> bool:
        return all(cached.get(key) == value for key, value in settings.items())

    q = cached_beside(record.path / "last.pt", record.path / CACHE, "last_sha256", matches_settings,
                      lambda: {**settings, **q_range(record, episodes, margin)})
    return q if q is not None and matches_settings(q) else None


def probe(records: list[RunRecord], episodes: int, margin: float) -> dict[str, list[tuple[RunRecord, dict[str, float]]]]:
    """Cell name -> [(record, :func:`cached_q_range`)] for the finished intrinsic-only runs measured now or before."""
    cells: dict[str, list] = {}
    for key, runs in group_runs(records).items():
        for record in runs:
            if record.finished and record.reward == "intrinsic":
                q = cached_q_range(record, episodes, margin)
                if q is not None:
                    cells.setdefault(group_name(key), []).append((record, q))
    return cells


def table(cells: dict[str, list], tolerance: float) -> list[str]:
    """Markdown: a row per cell, then a row per run."""
    lines = ["| cell | solved: out of range / runs | unsolved: out of range / runs | median Q max (bound) |",
             "|---|---|---|---|"]
    for name, runs in sorted(cells.items()):
        counts = []
        for solved in (True, False):
            group = [q for record, q in runs if record.summary["solved"] is solved]
            counts.append(f"{sum(q['outside'] > tolerance for q in group)} / {len(group)}")
        median_max = statistics.median(q["max"] for _, q in runs)
        lines.append(f"| {name} | {counts[0]} | {counts[1]} | {median_max:.4g} ({runs[0][1]['bound']:g}) |")
    lines += ["", "| run (dir) | solved | episodes | Q min | Q max | Q-values outside |", "|---|---|---|---|---|---|"]
    for name, runs in sorted(cells.items()):
        for record, q in sorted(runs, key=lambda item: item[0].seed):
            lines.append(f"| {record.name} | {'yes' if record.summary['solved'] else 'no'} "
                         f"| {record.summary['episodes']} | {q['min']:.4g} | {q['max']:.4g} | {100 * q['outside']:.1f}% |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=20, help="random-action episodes of probe states per env")
    parser.add_argument("--margin", type=float, default=0.1,
                        help="widen the range by this share of its width on both sides")
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="share of Q-values outside the range above which a run is out of range")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    if args.episodes < 1 or not 0 <= args.tolerance < 1 or args.margin < 0:
        parser.error(f"--episodes must be >= 1, --tolerance in [0, 1) and --margin >= 0; got --episodes "
                     f"{args.episodes}, --tolerance {args.tolerance}, --margin {args.margin}")
    torch.set_num_threads(1)
    cells = probe(collect_runs(args.dirs), args.episodes, args.margin)
    lines = ["# Do the Q-values stay inside what the rewards allow?", "",
             f"Command: `python -m benchmarks.studies.value_bounds {' '.join(map(str, args.dirs))}` ({args.episodes} "
             f"random-action episodes of probe states per env; out of range: more than {100 * args.tolerance:g}% "
             f"of a run's Q-values on them outside [0, B] widened by {100 * args.margin:g}% of B on both sides, "
             "B = max_reward / (1 - gamma_intrinsic)). Finished "
             "`reward=intrinsic` runs, each measured on its `last.pt` (the end of training: the win or the budget) "
             f"or read from its `{CACHE}` where that checkpoint is gone.",
             "", *table(cells, args.tolerance), ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
