"""Summarises sac_novelty.py result files: share of runs solved (95% Wilson interval) and frames to solve.

A run counts as solved when its final greedy evaluation reaches the threshold; where the files
have a ``best`` entry, the share whose kept best policy, re-evaluated on fresh episodes, reaches it
is counted beside (``kept_best``). With ``--metric success_rate`` the final evaluations' episodes
are also pooled over the runs (``final_episodes``).

Usage:
    python examples/sac_summary.py benchmarks/results/sac --prefix mcc --threshold 90
    python examples/sac_summary.py benchmarks/results/sac --prefix mcc40k --threshold 90 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections.abc import Sequence
from pathlib import Path


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% for ``z=1.96``).

    Examples:
        >>> [round(x, 3) for x in wilson_interval(8, 10)]
        [0.49, 0.943]
    """
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(runs: list[dict], threshold: float, metric: str = "mean_return") -> dict:
    """One arm's runs: how many end at or above ``threshold``, and the frames each took to get there.

    If every run has a ``best`` entry, ``kept_best`` counts the runs whose kept best policy's
    re-evaluation is at or above ``threshold``, with the frames at which each was kept. For
    ``metric="success_rate"``, ``final_episodes`` pools the final evaluations' episodes over the runs; its
    interval treats every episode as independent, so it leaves out the spread between seeds.
    """
    finals = [run["final"][metric] for run in runs]
    solved = sum(value >= threshold for value in finals)
    reached = [next((e["frames"] for e in run["evaluations"] if e[metric] >= threshold), None) for run in runs]
    reached_frames = sorted(r for r in reached if r is not None)
    low, high = wilson_interval(solved, len(runs))
    summary = {
        "runs": len(runs),
        "seeds": [run["settings"]["seed"] for run in runs],
        "solved": solved,
        "wilson_95": [round(low, 3), round(high, 3)],
        "final": [round(v, 2) for v in finals],
        "frames_to_threshold": reached,
        "median_frames_to_threshold": statistics.median(reached_frames) if reached_frames else None,
    }
    if metric == "success_rate":
        episodes = [run["settings"]["eval_episodes"] for run in runs]
        successes = sum(round(value * n) for value, n in zip(finals, episodes))
        low, high = wilson_interval(successes, sum(episodes))
        summary["final_episodes"] = {"successes": successes, "episodes": sum(episodes),
                                     "wilson_95": [round(low, 3), round(high, 3)]}
    if runs and all("best" in run for run in runs):
        kept = [run["best"][metric] for run in runs]
        kept_solved = sum(value >= threshold for value in kept)
        low, high = wilson_interval(kept_solved, len(runs))
        summary["kept_best"] = {
            "solved": kept_solved,
            "wilson_95": [round(low, 3), round(high, 3)],
            "re_evaluated": [round(v, 2) for v in kept],
            "frames": [run["best"]["frames"] for run in runs],
        }
    return summary


def _seed(path: Path) -> int:
    return int(path.stem.rsplit("seed", 1)[1])


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--prefix", default="mcc", help="result files are PREFIX_{bonus,nobonus}_seed*.json")
    parser.add_argument("--threshold", type=float, default=90.0)
    parser.add_argument("--metric", default="mean_return", choices=["mean_return", "success_rate"])
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="only these seeds (default: all files)")
    args = parser.parse_args(argv)
    summary = {"threshold": args.threshold, "metric": args.metric}
    for arm in ("bonus", "nobonus"):
        files = sorted(args.folder.glob(f"{args.prefix}_{arm}_seed*.json"), key=_seed)
        if args.seeds is not None:
            files = [f for f in files if _seed(f) in args.seeds]
        summary[arm] = summarise([json.loads(f.read_text()) for f in files], args.threshold, args.metric)
    (args.folder / f"{args.prefix}_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
