"""Which configuration gives working policies: greedy-solved runs against the study's target (issue: policies that solve).

The runs are ``stop=greedy_solved`` launches (``python run.py ... stop=greedy_solved 'seeds=${range:0,20}'``),
brought into ``benchmarks/results/greedy_study/<cell>/seed<s>`` by ``benchmarks.tools.import_seeds``. They
are grouped as the report groups them (env, reward mode, timing, the overrides that set a group apart),
and each group is a row: its runs and budget; the runs greedy-solved within the env's target frames
(:data:`TARGET_FRAMES`, a 95% Wilson interval), the frames to it, and whether the target (at least
:data:`TARGET_SHARE` of the runs) is met; each run's ``best.pt`` played greedily on 100 episodes its
selection never saw; the paper's first win. Each greedy-solved run's confirmation (the 100 episodes that
made it count) is shown by its mean over the runs and the lowest. Greedy-solved means an evaluation's mean above the threshold,
confirmed on ``eval.confirm_episodes`` more episodes; runs made before the confirmation existed (or with
it off) are counted and named unconfirmed. Under each env, the tuned DQN of rl-baselines3-zoo from its
published benchmark table (:data:`ZOO_DQN`), not rerun here.

Example (from the repo root):
    python -m benchmarks.studies.greedy_study benchmarks/results/greedy_study --evaluate 100
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from benchmarks.common import RESULTS
from torchrl_novelty.analysis.report import budget_text, median_iqr, rate_text, unconfirmed, wilson_interval
from torchrl_novelty.analysis.runs import GroupKey, RunRecord, collect_runs, group_runs

OUT = RESULTS / "greedy_study.md"

#: The frames within which a run must reach a greedy-solved policy: MountainCar half the zoo's 120k steps,
#: the other envs the zoo's step counts (issue: policies that solve).
TARGET_FRAMES = {"MountainCar-v0": 60_000, "CartPole-v1": 50_000, "Acrobot-v1": 100_000, "LunarLander-v3": 100_000}
#: The share of runs that must reach it.
TARGET_SHARE = 0.9
#: rl-baselines3-zoo's tuned DQN, from its published benchmark table: mean return, steps trained (its
#: LunarLander is v2, whose dynamics v3 keeps). One trained agent per env, played deterministically: the
#: zoo itself says the table is not a quantitative benchmark.
ZOO_DQN = {"CartPole-v1": (500.0, 50_000), "Acrobot-v1": (-76.6, 100_000), "MountainCar-v0": (-100.8, 120_000),
           "LunarLander-v3": (154.0, 100_000)}

HEADER = ("| env | reward | timing | other overrides | budget | runs | greedy solved within the target | "
          "frames to greedy solved | target met | its confirmation: mean (lowest) | best.pt on fresh episodes | "
          "first win | frames to first win |")


def fresh_evaluations(runs: list[RunRecord], episodes: int) -> list[dict]:
    """The greedy evaluations of the runs' ``best.pt`` on fresh episodes (cached beside it; ``episodes=0`` reads
    the cache only), for the runs that have one; each says whether it is above its run's threshold."""
    from torchrl_novelty.app.evaluate import cached_evaluation  # torch only when there are runs

    results = [cached_evaluation(record.path, episodes, policy="best") for record in runs]
    return [result for result in results if result is not None]


def study_row(key: GroupKey, runs: list[RunRecord], episodes: int = 0) -> str:
    """One group's row of the study table (see the module's doc).

    Args:
        key: the group (env, reward mode, timing, other overrides).
        runs: its runs; only the finished ones count.
        episodes: greedy episodes per ``best.pt`` when its cache has fewer (0: the cache only).
    """
    env = key[0]
    target = TARGET_FRAMES.get(env)
    finished = [record for record in runs if record.finished]
    greedy = [record for record in finished if record.summary.get("greedy_solved")]
    within = [record for record in greedy if target is None or record.summary["greedy_solved_frames"] <= target]
    not_confirmed = sum(map(unconfirmed, within))
    rate = rate_text(len(within), len(finished)) + (f" ({not_confirmed} unconfirmed)" if not_confirmed else "")
    met = "–" if target is None or not finished else \
        ("yes" if len(within) >= TARGET_SHARE * len(finished) else "no")
    if met == "no" and wilson_interval(len(within), len(finished))[1] >= TARGET_SHARE:
        met = "not yet known"  # short so far, but the interval still reaches the target
    if not_confirmed and met == "yes":
        met = "yes, unconfirmed"
    confirmed = [record.summary["greedy_solved_confirmed_mean"] for record in within
                 if record.summary.get("greedy_solved_confirmed_mean") is not None and not unconfirmed(record)]
    confirmation = f"{sum(confirmed) / len(confirmed):.1f} ({min(confirmed):.1f})" if confirmed else "–"
    fresh = fresh_evaluations(finished, episodes)
    best = (f"{sum(e['mean'] for e in fresh) / len(fresh):.1f} (mean of {len(fresh)}); "
            f"{sum(e['above_threshold'] for e in fresh)} above" if fresh else "–")
    wins = [record for record in finished if record.summary["solved"]]
    first_wins = [record.summary.get("first_win_frames") or record.summary["frames"] for record in wins]
    return " | ".join([f"| {env}", *key[1:3], key[3] or "–", budget_text(runs), str(len(finished)), rate,
                       median_iqr([record.summary["greedy_solved_frames"] for record in within]), met, confirmation, best,
                       rate_text(len(wins), len(finished)), median_iqr(first_wins) + " |"])


def per_seed(runs: list[RunRecord]) -> str:
    """The group's runs, seed by seed: frames to greedy solved (``–`` never), as ``seed: frames``.

    Example:
        >>> per_seed([])
        ''
    """
    def outcome(record: RunRecord) -> str:
        if not record.finished:
            return "unfinished"
        frames = record.summary.get("greedy_solved_frames")
        return f"{frames / 1000:g}k" if frames is not None else "–"

    return ", ".join(f"{record.seed}: {outcome(record)}" for record in sorted(runs, key=lambda record: record.seed))


def study(dirs: list[Path], episodes: int = 0) -> str:
    """The markdown of the study over the run dirs under ``dirs`` (see the module's doc)."""
    from torchrl_novelty.app.envs import env_threshold

    groups = group_runs(collect_runs(dirs))
    shown = " ".join(shlex.quote(str(folder)) for folder in dirs)
    lines = ["# Policies that solve: greedy-solved runs per configuration", "",
             f"Regenerate: `python -m benchmarks.studies.greedy_study {shown}"
             f"{f' --evaluate {episodes}' if episodes else ''}`. Targets: greedy solved in at least "
             f"{TARGET_SHARE:.0%} of the runs within " + ", ".join(f"{env} {frames // 1000}k frames"
                                                                  for env, frames in TARGET_FRAMES.items())
             + ". A target not met whose interval still reaches it is not yet known.", ""]
    for env in sorted({key[0] for key in groups}):
        threshold = env_threshold(env, None)
        lines += [f"## {env} (threshold {threshold:g})", "", HEADER, "|---" * HEADER.count(" | ") + "|---|"]
        keys = sorted(key for key in groups if key[0] == env)
        lines += [study_row(key, groups[key], episodes) for key in keys]
        if env in ZOO_DQN:
            score, steps = ZOO_DQN[env]
            lines += ["", f"rl-baselines3-zoo's tuned DQN (published, not rerun; one trained agent, played "
                      f"deterministically): {score:g} at {steps // 1000}k steps."]
        lines += ["", "Frames to greedy solved, seed by seed:", ""]
        lines += [f"- {' '.join(filter(None, key[1:]))}: {per_seed(groups[key])}" for key in keys]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="run dirs or directories holding them")
    parser.add_argument("--evaluate", type=int, default=0, metavar="EPISODES",
                        help="greedy episodes per best.pt without a cache (0: cached evaluations only)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    missing = [str(folder) for folder in args.dirs if not folder.is_dir()]
    if missing:
        print(f"greedy_study: not a directory: {', '.join(missing)}", file=sys.stderr)
        return 1
    if args.evaluate < 0:
        print(f"greedy_study: --evaluate must be >= 0; got {args.evaluate}", file=sys.stderr)
        return 1
    text = study(args.dirs, args.evaluate)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
