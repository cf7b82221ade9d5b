"""Configurations compared on the same seeds (issue: reproduce Table 3/4, controlled comparisons).

A seed fixes the env's episodes and the networks' initial weights, so two settings run on the
same seeds are a paired comparison. For each env, reward and timing whose baseline cell (no other
overrides) shares at least ``--min-shared`` finished seeds with another cell, this writes:

- per seed, the episodes each cell took to solve (``–``: finished unsolved; ``…``: interrupted or
  running; blank: not run);
- each cell against the baseline on the seeds both finished, each pair within the smaller of its
  two budgets (a run given 400k frames that solved at 300k is unsolved against one capped at
  150k): both solve, only the baseline, only the cell, neither; the exact two-sided sign test (McNemar's) on the seeds where they differ; and,
  on the seeds both solve, the median ratio of episodes to solve (cell / baseline).

A cell run on seeds picked because the defaults failed on them (MountainCar's 38 and 40) is
favoured by that choice: the per-seed table shows which seeds each cell ran.

Example (from the repo root):
    python -m benchmarks.studies.same_seeds benchmarks/results/runs
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.analysis.report import budget_text
from torchrl_novelty.analysis.runs import RunRecord, collect_runs, group_runs

OUT = RESULTS / "same_seeds.md"


def sign_test(only_first: int, only_second: int) -> float:
    """Exact two-sided p-value that two settings succeed equally often, from the seeds where one alone does.

    Example:
        >>> round(sign_test(0, 5), 4), sign_test(2, 2)
        (0.0625, 1.0)
    """
    n, k = only_first + only_second, min(only_first, only_second)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0


def outcome(record: RunRecord | None) -> str:
    """One cell of the per-seed table: episodes to solve, ``–`` unsolved, ``…`` unfinished, blank not run."""
    if record is None:
        return ""
    if not record.finished:
        return "…"
    return str(record.summary["episodes"]) if record.summary["solved"] else "–"


def _solved_within(record: RunRecord, episodes: float, frames: float) -> bool:
    """Whether the run solved within ``episodes`` and ``frames`` (a run given more may have solved later)."""
    summary = record.summary
    return summary["solved"] and summary["episodes"] <= episodes and summary["frames"] <= frames


def paired(baseline: dict[int, RunRecord], other: dict[int, RunRecord]) -> dict[str, float | int]:
    """The paired counts, sign test and median episode ratio of ``other`` against ``baseline``, by seed.

    Each pair is judged within the smaller of the two runs' budgets, episodes and frames each.
    """
    shared = [seed for seed in baseline if seed in other and baseline[seed].finished and other[seed].finished]
    solved = {}
    for seed in shared:
        common = [min(pair) for pair in zip(baseline[seed].budget, other[seed].budget)]
        solved[seed] = (_solved_within(baseline[seed], *common), _solved_within(other[seed], *common))
    counts = {name: sum(1 for pair in solved.values() if pair == want) for name, want in
              (("both", (True, True)), ("only_baseline", (True, False)), ("only_other", (False, True)),
               ("neither", (False, False)))}
    ratios = [other[seed].summary["episodes"] / baseline[seed].summary["episodes"]
              for seed, pair in solved.items() if pair == (True, True)]
    return {"shared": len(shared), **counts, "p": sign_test(counts["only_baseline"], counts["only_other"]),
            "ratio": statistics.median(ratios) if ratios else math.nan}


def section(title: str, cells: dict[str, dict[int, RunRecord]]) -> list[str]:
    """Markdown lines for one env, reward and timing: the per-seed table and the paired comparisons."""
    names = list(cells)
    seeds = sorted({seed for runs in cells.values() for seed in runs})
    lines = [f"## {title}", "", "Episodes to solve, per seed (`–` unsolved at the end of its "
             "budget or diverged, `…` interrupted or running, blank: not run).", "",
             "| seed | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    lines += [f"| {seed} | " + " | ".join(outcome(cells[name].get(seed)) for name in names) + " |" for seed in seeds]
    baseline = cells[names[0]]
    lines += ["", f"Against the defaults ({budget_text(list(baseline.values()))}), on the seeds both finished, "
              "each pair within the smaller of its two budgets:", "",
              "| cell | budget | seeds | both solve | only the defaults | only the cell | neither | sign test p | "
              "episodes to solve, median ratio (cell / defaults) |", "|---|---|---|---|---|---|---|---|---|"]
    for name in names[1:]:
        c = paired(baseline, cells[name])
        lines.append(f"| {name} | {budget_text(list(cells[name].values()))} | {c['shared']} | {c['both']} | "
                     f"{c['only_baseline']} | {c['only_other']} | {c['neither']} | {c['p']:.3g} | "
                     + ("–" if math.isnan(c["ratio"]) else f"{c['ratio']:.2f}") + " |")
    return lines + [""]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--min-shared", type=int, default=5,
                        help="finished seeds a cell must share with the defaults to be listed")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    groups = group_runs(collect_runs(args.dirs))
    lines = ["# Configurations on the same seeds", "",
             f"Command: `python -m benchmarks.studies.same_seeds {' '.join(map(str, args.dirs))}`. Per env, reward mode "
             f"and timing, the cells sharing at least {args.min_shared} finished seeds with the defaults (the cell "
             "without other overrides).", ""]
    for env, reward, timing in sorted({key[:3] for key in groups}):
        baseline = groups.get((env, reward, timing, ""))
        if not baseline:
            continue
        cells = {"defaults": {record.seed: record for record in baseline}}
        for key, runs in sorted(groups.items()):
            if key[:3] == (env, reward, timing) and key[3]:
                by_seed = {record.seed: record for record in runs}
                if paired(cells["defaults"], by_seed)["shared"] >= args.min_shared:
                    cells[key[3]] = by_seed
        if len(cells) > 1:
            lines += section(f"{env} {reward} {timing}", cells)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
