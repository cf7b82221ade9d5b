"""Does a winner win again? Each saved winner replayed greedily and at the temperature it won at.

The paper stops a run at its first training episode above the threshold and
calls that policy able to complete the task. That episode was played with
Boltzmann exploration, at the temperature the schedule had reached. This plays
every ``winner.pt`` under the given cell dirs ``--episodes`` times greedily and
``--episodes`` times at its winning temperature (fresh seeds, the same for
both), with the cache of :func:`torchrl_novelty.app.evaluate.cached_evaluation`
(the greedy one is the report's), and writes, per cell, the share of replayed
episodes above the threshold.

Example (from the repo root):
    python -m benchmarks.studies.winner_replay benchmarks/results/runs/acrobot-intrinsic-update --episodes 100
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.app.evaluate import cached_evaluation
from torchrl_novelty.analysis.runs import collect_runs

OUT = RESULTS / "winner_replay.md"


def summarise(results: list[dict]) -> str:
    """``share of episodes above the threshold | mean of the means | winners whose mean is above`` over ``results``."""
    share = statistics.mean(result["success_rate"] for result in results)  # every winner plays as many episodes
    above = sum(result["mean"] > result["threshold"] for result in results)
    means = [result["mean"] for result in results]
    return f"{share:.0%} | {statistics.mean(means):.1f} | {above}/{len(results)}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cells", nargs="+", type=Path, help="cell dirs holding seed* run dirs")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    lines = [
        "# Winners replayed: greedily, and at the temperature they won at", "",
        f"Command: `python -m benchmarks.studies.winner_replay {' '.join(str(c) for c in args.cells)} "
        f"--episodes {args.episodes}`. Each winner plays {args.episodes} episodes on fresh seeds (the run's "
        "seed + 1000003) greedily, and as many with Boltzmann sampling at the temperature of its winning "
        "episode. Share: of all replayed episodes of the cell, those above the threshold; mean: of the "
        "winners' mean returns; above: winners whose mean return is above the threshold. Winners \"k of n\": "
        "the k whose `winner.pt` (not committed) or both cached replays this machine has.", "",
        "| cell | winners | median winning T | greedy: share of episodes above | greedy: mean | greedy: winners above "
        "| at winning T: share above | at winning T: mean | at winning T: winners above |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cell in args.cells:
        winners = [run.path for run in collect_runs([cell]) if run.summary and run.summary["solved"]]
        pairs = [(cached_evaluation(run, args.episodes), cached_evaluation(run, args.episodes, "winning"))
                 for run in winners]
        pairs = [pair for pair in pairs if all(r is not None and "success_rate" in r for r in pair)]
        if not pairs:  # no winner.pt on this machine and no cached replay
            print(f"{cell}: skipped ({len(winners)} winners, none replayable)", flush=True)
            continue
        greedy, warm = (list(results) for results in zip(*pairs))
        count = f"{len(pairs)}" if len(pairs) == len(winners) else f"{len(pairs)} of {len(winners)}"
        median_t = statistics.median(result["temperature"] for result in warm)
        lines.append(f"| {cell.name} | {count} | {median_t:.2f} | {summarise(greedy)} | {summarise(warm)} |")
        print(lines[-1], flush=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
