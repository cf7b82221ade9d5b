"""Brings the finished seeds of a list-of-seeds launch (``run.py 'seeds=[...]'``) into a committed cell dir.

Each finished ``seed_<s>/`` of the launch dir first has its ``winner.pt`` replayed (greedily and at its
winning temperature) and its ``best.pt`` replayed greedily on fresh episodes, ``--episodes`` each: the
caches ``eval.json``, ``eval_winning.json`` and ``eval_best.json`` the report reads in a clone without
checkpoints. Then its files that git keeps (:data:`KEPT`) are copied to ``<cell dir>/seed<s>/``, the
layout of ``benchmarks.tools.reproduce`` (``--episodes 0``: no replays, the caches as the run dirs hold
them; a ``stop=greedy_solved`` run's summary has its own 100-episode confirmation). Seeds still running or interrupted are left where they are,
as is a seed the cell already holds; both are named. A launch of another env, reward mode or timing
than the cell's runs is refused.

Example (from the repo root):
    python -m benchmarks.tools.import_seeds ~/runs/mc-update benchmarks/results/runs/mountaincar-intrinsic-update
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from benchmarks.common import cell_run_dir
from torchrl_novelty.analysis.runs import RunRecord, collect_runs
from torchrl_novelty.app.evaluate import cached_evaluation
from torchrl_novelty.app.rundir import (CONFIG_FILE, EVAL_BEST_FILE, EVAL_FILE, EVAL_WINNING_FILE, GREEDY_EVAL_FILE,
                                        METRICS_FILE, OVERRIDES_FILE, SUMMARY_FILE, TIMING_FILE)

#: What a committed run dir holds: no checkpoints, buffers, logs or lock (``.gitignore``).
KEPT = (CONFIG_FILE, OVERRIDES_FILE, METRICS_FILE, TIMING_FILE, SUMMARY_FILE, GREEDY_EVAL_FILE, EVAL_FILE,
        EVAL_WINNING_FILE, EVAL_BEST_FILE)


def _kind(record: RunRecord) -> tuple[str, str, str]:
    return record.env, record.reward, record.timing


def import_seeds(launch: Path, cell: Path, episodes: int = 100) -> list[str]:
    """Replays and copies the finished seeds of ``launch`` into ``cell``; returns a line per seed.

    Raises:
        ValueError: the launch's runs are of another env, reward mode or timing than the cell's.
    """
    seeds = [record for record in collect_runs([launch]) if record.path.name.startswith("seed_")]
    held = {record.seed: record for record in collect_runs([cell])} if cell.is_dir() else {}
    kinds = {_kind(record) for record in [*seeds, *held.values()]}
    if len(kinds) > 1:
        raise ValueError(f"{launch} and {cell} hold runs of different env, reward or timing: {sorted(kinds)}")
    lines = []
    for record in sorted(seeds, key=lambda record: record.seed):
        target = cell_run_dir(cell, record.seed)
        if not record.finished:
            lines.append(f"seed {record.seed}: not finished ({record.summary['stop_reason'] if record.summary else 'running'})")
        elif record.seed in held or target.exists():
            lines.append(f"seed {record.seed}: the cell has it already ({target}); left alone")
        else:
            if record.summary["solved"]:
                cached_evaluation(record.path, episodes)
                cached_evaluation(record.path, episodes, "winning")
            best = cached_evaluation(record.path, episodes, policy="best")
            target.mkdir(parents=True)
            for name in KEPT:
                if (record.path / name).is_file():
                    shutil.copy2(record.path / name, target / name)
            lines.append(f"seed {record.seed}: {record.summary['stop_reason']} at {record.summary['frames']} frames"
                         + (f", best.pt {best['mean']:.1f} greedy" if best else "") + f" -> {target}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("launch", type=Path, help="the launch dir holding seed_<s>/ run dirs")
    parser.add_argument("cell", type=Path, help="the cell dir the seeds go to as seed<s>/")
    parser.add_argument("--episodes", type=int, default=100,
                        help="episodes of each replay (0: none; the caches the run dirs hold are copied as they are)")
    args = parser.parse_args(argv)
    if not args.launch.is_dir():
        parser.error(f"{args.launch} is not a directory")
    if args.episodes < 0:
        parser.error(f"--episodes must be >= 0; got {args.episodes}")
    try:
        lines = import_seeds(args.launch, args.cell, args.episodes)
    except ValueError as err:
        sys.stderr.write(f"error: {err}\n")
        return 1
    print("\n".join(lines) if lines else f"{args.launch}: no seed_<s>/ run dirs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
