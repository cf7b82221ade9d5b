"""When do runs cross the threshold, and how high? (issue: the Acrobot winning-score gap).

The paper's score is the return of a run's first training episode above the
threshold. If runs that cross late cross higher, a run crossing as early as ours
would explain a lower mean winning score. This reads every solved run under the
given dirs and writes, per env, the winning score by episodes-to-solve, the
scores of the 10 episodes before the win, and the correlation of the winning
score with log(episodes to solve).

Example:
    python benchmarks/winning_scores.py benchmarks/results/runs
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from pathlib import Path

from torchrl_novelty.report import collect_runs

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "winning_scores.md"
BINS = ((1, 20), (20, 40), (40, 100), (100, 300), (300, 2001))


def crossing(metrics_csv: Path, before: int = 10) -> dict[str, float]:
    """The winning (last) episode of a solved run and the ``before`` episodes that preceded it."""
    scores = [float(row["score"]) for row in csv.DictReader(metrics_csv.open())]
    previous = scores[-before - 1:-1]
    return {"episodes": len(scores), "winning": scores[-1],
            "previous_mean": statistics.mean(previous) if previous else math.nan,
            "previous_best": max(previous) if previous else math.nan}


def _pearson(x: list[float], y: list[float]) -> float:
    try:
        return statistics.correlation(x, y)
    except statistics.StatisticsError:  # fewer than 2 runs, or a constant score (CartPole's 500)
        return math.nan


def table(rows: list[dict[str, float]]) -> list[str]:
    """Markdown lines: one row per bin of episodes to solve, and the correlation."""
    lines = ["| episodes to solve | runs | winning score, mean ± std | mean of the 10 episodes before | best of them |",
             "|---|---|---|---|---|"]
    for low, high in BINS:
        sel = [row for row in rows if low <= row["episodes"] < high]
        if not sel:
            continue
        winning = [row["winning"] for row in sel]
        spread = statistics.stdev(winning) if len(winning) > 1 else 0.0
        lines.append(f"| {low}–{high - 1} | {len(sel)} | {statistics.mean(winning):.1f} ± {spread:.1f} | "
                     f"{statistics.mean(row['previous_mean'] for row in sel):.1f} | "
                     f"{statistics.mean(row['previous_best'] for row in sel):.1f} |")
    r = _pearson([math.log(row["episodes"]) for row in rows], [row["winning"] for row in rows])
    lines += ["", f"Pearson correlation of the winning score with log(episodes to solve): {r:.2f} "
              f"over {len(rows)} solved runs."]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    solved = [record for record in collect_runs(args.dirs) if record.summary and record.summary["solved"]]
    lines = ["# Winning score against the episode of the crossing", "",
             f"Command: `python benchmarks/winning_scores.py {' '.join(map(str, args.dirs))}`. Every solved run "
             "of every config (reward modes, timings, detectors, overrides) pooled per env.", ""]
    for env in sorted({record.env for record in solved}):
        rows = [crossing(record.path / "metrics.csv") for record in solved if record.env == env]
        lines += [f"## {env}", "", *table(rows), ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
