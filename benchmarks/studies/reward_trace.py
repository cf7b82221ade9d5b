"""When does the intrinsic reward go silent? Our runs and the authors' notebook, side by side.

Reads the ``metrics.csv`` of every run dir under the given paths, ours (``run.py``) or the
authors' code run by ``benchmarks/tools/authors_code.py`` (same columns: ``intrinsic_score``,
``reward_mean``, ``reward_std``), and writes per run: the episodes that earned any intrinsic
reward, the episode from which it stays 0 to the end of the run, and the reward statistics
(the running mean and std of the novelty errors) after episode 2 and after the last.
Per group of runs (their parent dir): how many were silent from episode 3 on.

Example (from the repo root):
    python -m benchmarks.studies.reward_trace benchmarks/results/authors_code benchmarks/results/stored_silence \\
        --out benchmarks/results/reward_trace.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.app.metrics import read_metrics



def trace(metrics_csv: Path) -> dict:
    """One run's reward trace from its ``metrics.csv``."""
    rows = read_metrics(metrics_csv)
    if not rows or rows[0].get("intrinsic_score") in (None, ""):
        raise ValueError(f"{metrics_csv}: no intrinsic_score column with values (an extrinsic-only run?)")
    scores = [float(r["intrinsic_score"]) for r in rows]
    rewarded = [i + 1 for i, s in enumerate(scores) if s > 0]
    last_rewarded = rewarded[-1] if rewarded else 0
    return {"episodes": len(rows), "rewarded": rewarded,
            "silent_from": last_rewarded + 1 if last_rewarded < len(rows) else None,
            "first_scores": scores[:2],
            "stats_early": _stats(rows[min(1, len(rows) - 1)]), "stats_end": _stats(rows[-1])}


def _stats(row: dict) -> tuple[float, float]:
    return float(row["reward_mean"]), float(row["reward_std"])


def run_dirs(paths: list[Path]) -> list[Path]:
    """Every dir holding a ``metrics.csv`` under ``paths``, sorted."""
    found = []
    for path in paths:
        if not path.exists():
            raise FileNotFoundError(f"no such dir: {path}")
        found += [p.parent for p in path.rglob("metrics.csv")]
    return sorted(set(found))


def _episodes(numbers: list[int]) -> str:
    if not numbers:
        return "none"
    return ", ".join(map(str, numbers)) if len(numbers) <= 8 else f"{len(numbers)} of them, last {numbers[-1]}"


def report(dirs: list[Path], command: str) -> str:
    """The markdown report of the runs in ``dirs``."""
    runs = [(d, trace(d / "metrics.csv")) for d in dirs]
    lines = ["# When the intrinsic reward goes silent", "", f"Command: `{command}`", "",
             "| group | runs | silent from episode 3 on | rewarded in the last episode |", "|---|---|---|---|"]
    groups: dict[Path, list[dict]] = {}
    for d, t in runs:
        groups.setdefault(d.parent, []).append(t)
    for group, traces in groups.items():
        early = sum(t["silent_from"] is not None and t["silent_from"] <= 3 for t in traces)
        alive = sum(t["silent_from"] is None for t in traces)
        lines.append(f"| {_label(group)} | {len(traces)} | {early}/{len(traces)} | {alive}/{len(traces)} |")
    lines += ["", "| run (dir) | episodes | episodes with reward > 0 | silent from episode | intrinsic score, "
              "episodes 1 and 2 | error mean / std after episode 2 | after the last |", "|---|---|---|---|---|---|---|"]
    for d, t in runs:
        first = " / ".join(f"{s:.1f}" for s in t["first_scores"])
        lines.append(f"| {_label(d)} | {t['episodes']} | {_episodes(t['rewarded'])} | "
                     f"{t['silent_from'] if t['silent_from'] is not None else '– (rewarded at the end)'} | {first} | "
                     f"{t['stats_early'][0]:.4g} / {t['stats_early'][1]:.4g} | "
                     f"{t['stats_end'][0]:.4g} / {t['stats_end'][1]:.4g} |")
    return "\n".join(lines) + "\n"


def _label(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(RESULTS))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="dirs holding run dirs (searched recursively)")
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write (default: print only)")
    args = parser.parse_args(argv)
    try:
        dirs = run_dirs(args.paths)
        if not dirs:
            parser.error(f"no metrics.csv under {', '.join(map(str, args.paths))}")
        text = report(dirs, "python -m benchmarks.studies.reward_trace " + " ".join(argv if argv is not None else sys.argv[1:]))
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)
    return text


if __name__ == "__main__":
    main()
