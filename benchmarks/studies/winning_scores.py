"""When do runs cross the threshold, and how high? (issue: the Acrobot winning-score gap).

The paper's score is the return of a run's first training episode above the
threshold. If runs that cross late cross higher, a run crossing as early as ours
would explain a lower mean winning score. This reads every solved run under the
given dirs and writes, per env, the winning score by episodes-to-solve, the
scores of the 10 episodes before the win, and the correlation of the winning
score with log(episodes to solve).

Runs made with another threshold than the paper's (``env.threshold=-92``: the authors'
notebooks say "For 'Acrobot-v1' the threshold is -92", where the paper's Table 3 says
-100) are left out of those tables and get their own: each run scored at both
thresholds. A run trains the same whatever its threshold until it stops, so its first
episode above the lower threshold is the one a run stopped there would have won with.

Example (from the repo root):
    python -m benchmarks.studies.winning_scores benchmarks/results/runs
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.app.metrics import read_metrics
from torchrl_novelty.analysis.report import PAPER
from torchrl_novelty.analysis.runs import RunRecord, collect_runs

OUT = RESULTS / "winning_scores.md"
BINS = ((1, 20), (20, 40), (40, 100), (100, 300), (300, 2001))


def returns(metrics_csv: Path) -> list[float]:
    """The extrinsic return of every episode of a run, in order."""
    return [float(row["score"]) for row in read_metrics(metrics_csv)]


def _own_threshold(record: RunRecord) -> bool:
    """Whether the run stopped at another threshold than the paper's (a summary without one: the paper's)."""
    return record.env in PAPER and record.summary.get("threshold", PAPER[record.env][0]) != PAPER[record.env][0]


def crossing(metrics_csv: Path, before: int = 10) -> dict[str, float]:
    """The winning (last) episode of a solved run and the ``before`` episodes that preceded it."""
    scores = returns(metrics_csv)
    previous = scores[-before - 1:-1]
    return {"episodes": len(scores), "winning": scores[-1],
            "previous_mean": statistics.mean(previous) if previous else math.nan,
            "previous_best": max(previous) if previous else math.nan}


def first_above(scores: list[float], threshold: float) -> tuple[int, float] | None:
    """The first episode (from 1) whose return is above ``threshold`` and that return, or ``None``."""
    return next(((episode, score) for episode, score in enumerate(scores, start=1) if score > threshold), None)


def two_thresholds(runs: list[RunRecord], paper: float, own: float) -> list[str]:
    """Markdown lines: the runs stopped at ``own`` scored at the paper's threshold and at their own."""
    scores_per_run = [returns(run.path / "metrics.csv") for run in runs]
    lines = ["| threshold | solved | episodes to solve, median | winning score, mean ± std |", "|---|---|---|---|"]
    for threshold in (paper, own):
        crossings = [c for c in (first_above(scores, threshold) for scores in scores_per_run) if c]
        scores = [score for _, score in crossings]
        spread = statistics.pstdev(scores) if len(scores) > 1 else 0.0
        mean = f"{statistics.mean(scores):.2f} ± {spread:.2f}" if scores else "–"
        episodes = f"{statistics.median(e for e, _ in crossings):g}" if crossings else "–"
        lines.append(f"| {threshold:g} | {len(crossings)}/{len(runs)} | {episodes} | {mean} |")
    return lines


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
        spread = statistics.pstdev(winning) if len(winning) > 1 else 0.0  # as the report's ± is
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
    finished = [record for record in collect_runs(args.dirs) if record.finished]
    own_threshold = [r for r in finished if _own_threshold(r)]
    solved = [r for r in finished if r.summary["solved"] and not _own_threshold(r)]
    lines = ["# Winning score against the episode of the crossing", "",
             f"Command: `python -m benchmarks.studies.winning_scores {' '.join(map(str, args.dirs))}`. Every solved run "
             "of every config (reward modes, timings, detectors, overrides) at the paper's threshold pooled per "
             "env.", ""]
    for env in sorted({record.env for record in solved}):
        rows = [crossing(record.path / "metrics.csv") for record in solved if record.env == env]
        lines += [f"## {env}", "", *table(rows), ""]
    cells: dict[tuple[str, str, float], list[RunRecord]] = {}
    for record in own_threshold:
        cells.setdefault((record.env, record.timing, record.summary["threshold"]), []).append(record)
    for (env, timing, threshold), runs in sorted(cells.items()):
        lines += [f"## {env}, timing={timing}, runs stopped at {threshold:g} (paper: {PAPER[env][0]})", "",
                  "Finished runs, each scored at its first episode above either threshold.", "",
                  *two_thresholds(runs, PAPER[env][0], threshold), ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
