"""Summarises sac_novelty.py result files: share of runs solved (95% Wilson interval) and frames to solve.

Usage:
    python examples/sac_summary.py benchmarks/results/sac --prefix mcc --threshold 90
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
    """One arm's runs: how many end at or above ``threshold``, and the frames each took to get there."""
    finals = [run["final"][metric] for run in runs]
    solved = sum(value >= threshold for value in finals)
    reached = [next((e["frames"] for e in run["evaluations"] if e[metric] >= threshold), None) for run in runs]
    reached_frames = sorted(r for r in reached if r is not None)
    low, high = wilson_interval(solved, len(runs))
    return {
        "runs": len(runs),
        "seeds": [run["settings"]["seed"] for run in runs],
        "solved": solved,
        "wilson_95": [round(low, 3), round(high, 3)],
        "final": [round(v, 2) for v in finals],
        "frames_to_threshold": reached,
        "median_frames_to_threshold": statistics.median(reached_frames) if reached_frames else None,
    }


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--prefix", default="mcc", help="result files are PREFIX_{bonus,nobonus}_seed*.json")
    parser.add_argument("--threshold", type=float, default=90.0)
    parser.add_argument("--metric", default="mean_return", choices=["mean_return", "success_rate"])
    args = parser.parse_args(argv)
    summary = {"threshold": args.threshold, "metric": args.metric}
    for arm in ("bonus", "nobonus"):
        files = sorted(args.folder.glob(f"{args.prefix}_{arm}_seed*.json"),
                       key=lambda p: int(p.stem.rsplit("seed", 1)[1]))
        summary[arm] = summarise([json.loads(f.read_text()) for f in files], args.threshold, args.metric)
    (args.folder / f"{args.prefix}_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
