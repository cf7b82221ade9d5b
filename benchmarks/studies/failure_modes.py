"""How do unsolved runs fail: is the novelty reward silent, or high without reaching the goal?

Two ways an intrinsic-only agent can miss the threshold (issue: reproduce Table 3/4,
"where we fall short, find out why"):

- **silent**: the reward's statistics remember the untrained detector's large errors,
  every later state scores below their mean, the clamp makes the reward 0 and the
  agent has nothing to learn from (the paper's own "average intrinsic reward of 0");
- **rewarded**: the reward keeps flowing but the agent collects it somewhere that is
  not the goal (a region the detector keeps failing to reconstruct).

This reads the ``metrics.csv`` of every finished run under the given dirs and, per
cell (the report's groups: env, reward, timing and the overrides that differ), counts
solved runs and unsolved runs of each kind. A run
is silent when at least half of its last ``--last`` episodes earned no intrinsic
reward, or their mean reward per step is below ``--silent`` (runs that solve sit at
0.05-0.7 per step at the end). Runs without an intrinsic score (``reward=extrinsic``)
are left out.

Example (from the repo root):
    python -m benchmarks.studies.failure_modes benchmarks/results/runs
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.app.metrics import read_metrics
from torchrl_novelty.analysis.runs import RunRecord, collect_runs, group_name, group_runs

OUT = RESULTS / "failure_modes.md"
#: What became of a finished run, in the order of the tables' columns.
KINDS = ("solved", "silent", "rewarded")


def tail_reward(metrics_csv: Path, last: int) -> dict[str, float] | None:
    """Mean intrinsic reward per step over the last ``last`` episodes, and the run's best return."""
    rows = read_metrics(metrics_csv)
    if not rows or rows[0].get("intrinsic_score") in (None, ""):
        return None
    tail = rows[-last:]
    return {"per_step": statistics.fmean(float(r["intrinsic_score"]) / float(r["length"]) for r in tail),
            "zero_share": sum(float(r["intrinsic_score"]) == 0.0 for r in tail) / len(tail),
            "best": max(float(r["score"]) for r in rows)}


def classify(records: list[RunRecord], last: int, silent: float) -> dict[str, dict[str, list]]:
    """Cell name -> {"solved": [...], "silent": [...], "rewarded": [...]}, each a list of (record, tail)."""
    cells: dict[str, dict[str, list]] = {}
    for key, runs in group_runs(records).items():
        for record in runs:
            tail = tail_reward(record.path / "metrics.csv", last) if record.finished else None
            if tail is None:
                continue
            quiet = tail["zero_share"] >= 0.5 or tail["per_step"] < silent
            kind = "solved" if record.summary["solved"] else "silent" if quiet else "rewarded"
            cells.setdefault(group_name(key), {k: [] for k in KINDS})[kind].append((record, tail))
    return cells


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.3f}" if values else "–"


def table(cells: dict[str, dict[str, list]]) -> list[str]:
    """Markdown: a row per cell, then a row per unsolved run."""
    lines = ["| cell | finished | solved | unsolved, silent | unsolved, rewarded | reward per step at the end "
             "(median: solved / silent / rewarded) |", "|---|---|---|---|---|---|"]
    for name, kinds in sorted(cells.items()):
        medians = " / ".join(_median([tail["per_step"] for _, tail in kinds[k]]) for k in KINDS)
        lines.append(f"| {name} | {sum(map(len, kinds.values()))} | {len(kinds['solved'])} | "
                     f"{len(kinds['silent'])} | {len(kinds['rewarded'])} | {medians} |")
    lines += ["", "| unsolved run (dir) | kind | stop | frames | reward per step at the end | episodes with reward 0 "
              "| best return |", "|---|---|---|---|---|---|---|"]
    for name, kinds in sorted(cells.items()):
        for kind in KINDS[1:]:
            for record, tail in sorted(kinds[kind], key=lambda item: item[0].seed):
                lines.append(f"| {record.name} | {kind} | {record.summary['stop_reason']} | "
                             f"{record.summary['frames']} | {tail['per_step']:.3f} | {100 * tail['zero_share']:.0f}% "
                             f"| {tail['best']:g} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--last", type=int, default=100, help="episodes at the end of a run to average")
    parser.add_argument("--silent", type=float, default=0.01, help="reward per step below which a run is silent")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    if args.last < 1 or args.silent <= 0:
        parser.error(f"--last must be >= 1 and --silent > 0; got --last {args.last}, --silent {args.silent}")
    cells = classify(collect_runs(args.dirs), args.last, args.silent)
    command = " ".join(argv if argv is not None else sys.argv[1:])
    lines = ["# How unsolved runs fail", "",
             f"Command: `python -m benchmarks.studies.failure_modes {command}` (last {args.last} "
             f"episodes; silent: half of them without reward, or below {args.silent:g} per step). Finished runs with an intrinsic score only.",
             "", *table(cells), ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
