"""Aggregates run dirs into the paper's Table 3/4: ``python -m torchrl_novelty.analysis.report DIR [DIR ...]``.

Runs are read and grouped by :mod:`torchrl_novelty.analysis.runs` (env, reward, timing and any
other command-line override whose value differs between runs; a run stopped by its frame
cap counts as not solved, and the budget is a column). A group's row gives the success
rate with a 95% Wilson interval, beside it the share of runs whose greedy evaluation during
training went above the threshold (greedy-solved, likewise), episodes and frames to solve and
frames to greedy-solved (median and IQR), the
winning score (mean ± std over solved runs, as the paper reports it), the wall time, and
optionally a greedy evaluation of every winner and of every ``best.pt`` on fresh episodes; a
second table gives the training speed per machine (``summary.json``'s ``machine``). Runs without a ``summary.json`` are listed
as running or died; the report works on partial sweeps. ``--curves DIR`` also draws each
env's learning curves (needs the ``[analysis]`` extra).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
from collections import defaultdict
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_novelty.analysis.runs import GroupKey, RunRecord, collect_runs, group_name, group_runs

__all__ = ["PAPER", "budget_text", "main", "median_iqr", "rate_text", "unconfirmed", "wilson_interval", "write_report"]

#: The paper's results: env id -> (threshold, Table 3 score, Table 4 success stored, success update).
PAPER = {
    "MountainCar-v0": (-110, "-96.684 ± 7.028", 61, 98),
    "Acrobot-v1": (-100, "-86.12 ± 4.604", 100, 100),
    "CartPole-v1": (475, "499.483 ± 3.05", 75, 60),
    "LunarLander-v3": (200, "234.881 ± 33.86", 11, 14),
}
#: The report's default heading.
TITLE = "Reproduction of Table 3 and Table 4 on torchrl_novelty"


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% for ``z=1.96``).

    Examples:
        >>> [round(x, 3) for x in wilson_interval(8, 10)]
        [0.49, 0.943]
        >>> wilson_interval(0, 0)
        (0.0, 1.0)
    """
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def median_iqr(values: list[float], exact: bool = False) -> str:
    """``median [q1, q3]``, to the unit; ``exact`` for small counts (quartiles of integers are multiples of
    0.25; rounded, 23, 24, 25 episodes would read 24 [24, 24]); ``–`` without values.

    Example:
        >>> median_iqr([23, 24, 25], exact=True), median_iqr([12181.0]), median_iqr([])
        ('24 [23.5, 24.5]', '12181', '–')
    """
    if not values:
        return "–"

    def text(value: float) -> str:
        return f"{value:.2f}".rstrip("0").rstrip(".") if exact else f"{value:.0f}"

    if len(values) == 1:
        return text(values[0])
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return f"{text(q2)} [{text(q1)}, {text(q3)}]"


def _mean_std(values: list[float], digits: int = 2) -> str:
    if not values:
        return "–"
    std = statistics.pstdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.{digits}f} ± {std:.{digits}f}"


def budget_text(runs: list[RunRecord]) -> str:
    """The group's budgets, e.g. ``2000 ep`` or ``2000 ep; 2000 ep, 100k frames`` when runs differ."""
    budgets = set()
    for record in runs:
        episodes, frames = record.budget
        budgets.add(f"{episodes} ep" + (f", {frames / 1000:g}k frames" if frames != math.inf else ""))
    return "; ".join(sorted(budgets))


def _threshold(record: RunRecord, default: float) -> float:
    """The run's success threshold: its summary's, else its config's, else (gymnasium's) ``default``."""
    if record.summary and "threshold" in record.summary:
        return record.summary["threshold"]
    configured = OmegaConf.select(record.config, "env.threshold", default=None)
    return default if configured is None else configured


def _first_win(summary: dict, key: str) -> int:
    """The first win's ``"episodes"`` or ``"frames"``; a summary from before ``stop=greedy_solved`` has them at
    the top (its run stopped there)."""
    first = summary.get({"episodes": "first_win_episode", "frames": "first_win_frames"}[key])
    return summary[key] if first is None else first


def rate_text(successes: int, n: int) -> str:
    """``k/n = p% [low, high]``, the 95% Wilson interval; ``–`` without runs.

    Example:
        >>> rate_text(18, 20), rate_text(0, 0)
        ('18/20 = 90% [70, 97]', '–')
    """
    if not n:
        return "–"
    low, high = wilson_interval(successes, n)
    return f"{successes}/{n} = {100 * successes / n:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"


def unconfirmed(record: RunRecord) -> bool:
    """Whether the run's greedy evaluations counted without a confirmation: it was made before
    ``eval.confirm_episodes`` existed (its config lacks it) or with it off."""
    return OmegaConf.select(record.config, "eval.confirm_episodes", default=None) is None


def _versus(paper_rate: int, low: float, high: float) -> str:
    """How the paper's success rate sits against our 95% interval: we beat it, match it or fall short."""
    if paper_rate < 100 * low:
        return "beaten"
    return "short" if paper_rate > 100 * high else "matched"


def _group_row(env: str, reward: str, timing: str, extra: str, runs: list[RunRecord], episodes: int) -> str:
    from torchrl_novelty.app.evaluate import cached_evaluation  # torch only when there are runs to report

    finished = [r for r in runs if r.finished]
    solved = [r for r in finished if r.summary["solved"]]
    low, high = wilson_interval(len(solved), len(finished))
    rate = rate_text(len(solved), len(finished))
    # runs that evaluated greedily during training (eval.every); the others have no greedy_solved to count
    evaluated = [r for r in finished if r.summary.get("greedy_solved") is not None]
    greedy_solved = [r for r in evaluated if r.summary["greedy_solved"]]
    not_confirmed = sum(map(unconfirmed, greedy_solved))
    greedy = _evaluations([cached_evaluation(r.path, episodes) for r in solved])
    best = _evaluations([cached_evaluation(r.path, episodes, policy="best") for r in evaluated])
    # the paper measured the autoencoder with the intrinsic reward only
    detector = OmegaConf.select(runs[0].config, "novelty.name", default="autoencoder")
    paper = PAPER.get(env) if reward == "intrinsic" and detector == "autoencoder" else None
    paper_rate = "–"
    if paper is not None:
        rate_of_paper = paper[2] if timing == "stored" else paper[3]
        paper_rate = f"{rate_of_paper}%" + (f" ({_versus(rate_of_paper, low, high)})" if finished else "")
        if any(_threshold(r, paper[0]) != paper[0] for r in runs):  # a rate at another bar
            paper_rate = f"{rate_of_paper}% (at {paper[0]:g}, not compared)"
    paper_score = "–" if paper is None else paper[1]
    return " | ".join([
        f"| {env}", reward, timing, extra or "–", budget_text(runs), rate, paper_rate,
        rate_text(len(greedy_solved), len(evaluated)) + (f" ({not_confirmed} unconfirmed)" if not_confirmed else ""),
        _mean_std([r.summary["winning_score"] for r in solved]), paper_score,
        median_iqr([_first_win(r.summary, "episodes") for r in solved], exact=True),
        median_iqr([_first_win(r.summary, "frames") for r in solved]),
        median_iqr([r.summary["greedy_solved_frames"] for r in greedy_solved]),
        median_iqr([r.summary["wall_time"] for r in finished]),
        greedy, best + " |",
    ])


def _evaluations(results: list[dict | None]) -> str:
    """Greedy evaluations of a group's policies: the mean ± std of their means and how many are above the
    threshold; ``–`` without any (no checkpoint and no cache).

    Example:
        >>> _evaluations([{"mean": -100.0, "above_threshold": True}, None, {"mean": -120.0, "above_threshold": False}])
        '-110.0 ± 10.0; 1/2 above'
    """
    played = [result for result in results if result is not None]
    if not played:
        return "–"
    return f"{_mean_std([e['mean'] for e in played], 1)}; {sum(e['above_threshold'] for e in played)}/{len(played)} above"


def _speed_by_machine(records: list[RunRecord]) -> list[str]:
    """Training frames per wall second of the finished runs, per machine and env (the wall
    column pools whatever machines a group's runs ran on)."""
    speeds: dict[tuple[str, str], list[float]] = defaultdict(list)
    for record in records:
        training = record.summary["wall_time"] - record.summary.get("eval_wall_time", 0.0) if record.summary else 0
        if record.finished and training > 0:  # the seconds spent in greedy evaluations are not training's
            machine = record.summary.get("machine", "not recorded")
            speeds[machine, record.env].append(record.summary["frames"] / training)
    lines = ["Training speed (frames per wall second, greedy evaluations during training left out, all configs",
             "pooled: median [IQR]; runs written before `summary.json` named its machine show as not recorded):", "",
             "| machine | env | runs | frames/s |", "|---|---|---|---|"]
    for (machine, env), values in sorted(speeds.items()):
        lines.append(f"| {machine} | {env} | {len(values)} | {median_iqr(values)} |")
    return lines


def _write_curves(groups: dict[GroupKey, list[RunRecord]], curves: Path,
                  out: Path | None) -> list[str]:
    """Draws one learning-curve figure per env under ``curves``; returns the markdown linking them."""
    from torchrl_novelty.analysis.plots import plot_learning_curves

    curves.mkdir(parents=True, exist_ok=True)
    by_env: dict[str, dict[str, list[Path]]] = defaultdict(dict)
    for key, runs in groups.items():
        finished = [r.path for r in runs if r.finished]
        if finished:
            by_env[key[0]][group_name(key[1:])] = finished
    lines = []
    for env, env_groups in sorted(by_env.items()):
        path = plot_learning_curves(env_groups, env, curves / f"curves-{env}.png")
        link = os.path.relpath(path, Path(out).parent) if out is not None else path
        lines += [f"![{env} learning curves]({link})", ""]
    return lines


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it lies under it (the report is committed), else as is."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def write_report(roots: list[Path], out: Path | None, evaluate_episodes: int = 0,
                 curves: Path | None = None, title: str = TITLE) -> str:
    """Builds the markdown report of the runs under ``roots``; writes it to ``out`` if given.

    Args:
        roots: run dirs, or directories holding them (searched recursively).
        out: the markdown file to write, or ``None``.
        evaluate_episodes: greedy episodes per winner and per ``best.pt`` (0: only cached evaluations are shown).
        curves: a directory for one learning-curve PNG per env, linked from the report.
        title: the report's heading.

    Returns:
        The markdown text.
    """
    records = collect_runs(roots)
    groups = group_runs(records)
    lines = [
        f"# {title}",
        "",
        "Success: a run succeeds at its first training episode whose extrinsic return is above the",
        "threshold, within its budget (the paper's: 2000 episodes; a frame cap, where set, stops a run",
        "earlier and it counts as not solved, as does a run that diverged to a NaN). Rate with a 95% Wilson interval;",
        "score: the winning episode's return, mean ± std over solved runs; episodes, frames and wall",
        "seconds: median [IQR]; greedy: each winner played greedily (mean ± std of the per-winner",
        "averages) and how many winners average above the threshold. Beside the paper's rate: beaten",
        "(below our interval), matched (inside it) or short (above it); not compared where the runs",
        "stopped at another threshold than the paper's. Greedy solved: of the runs that evaluated the greedy",
        "policy during training (`eval.every`; – for runs without), those with an evaluation whose mean was",
        "above the threshold and confirmed on `eval.confirm_episodes` more episodes (95% Wilson interval; runs",
        "made before the confirmation, or with it off, are counted and named unconfirmed), and the frames to",
        "that evaluation (median [IQR]); greedy eval of best.pt: the best of those evaluations' policies played",
        "greedily on episodes its selection never saw.",
        "",
        f"Regenerate: `python -m torchrl_novelty.analysis.report {' '.join(_shown(r) for r in roots)}"
        f"{f' --evaluate {evaluate_episodes}' if evaluate_episodes else ''}"
        f"{f' --curves {_shown(curves)}' if curves is not None else ''}`",
        "",
        "| env | reward | timing | other overrides | budget | success (ours) | success (paper) | greedy solved (ours) "
        "| score (ours) | score (paper) | episodes to solve | frames to solve | frames to greedy solved "
        "| wall s per run | greedy eval of winners | greedy eval of best.pt |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (env, reward, timing, extra), runs in sorted(groups.items()):
        lines.append(_group_row(env, reward, timing, extra, runs, evaluate_episodes))
    if any(r.finished for r in records):
        lines += ["", *_speed_by_machine(records)]
    if curves is not None:
        lines += ["", *_write_curves(groups, Path(curves), out)]
    unfinished = [r for r in records if not r.finished]
    if unfinished:
        lines += ["", "Runs not finished (running, interrupted or died; not counted above):", ""]
        for record in unfinished:
            state = record.summary["stop_reason"] if record.summary else "no summary.json: running or died"
            lines.append(f"- `{_shown(record.path)}`: {state}")
    text = "\n".join(lines) + "\n"
    if out is not None:
        Path(out).write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_novelty.analysis.report", description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="run dirs or directories holding them (a multirun dir)")
    parser.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    parser.add_argument("--evaluate", type=int, default=0,
                        help="greedy episodes per winner and per best.pt (0: only cached evaluations)")
    parser.add_argument("--curves", type=Path, default=None, help="directory for learning-curve PNGs ([analysis] extra)")
    parser.add_argument("--title", default=TITLE, help="the report's heading")
    args = parser.parse_args(argv)
    missing = [d for d in args.dirs if not d.is_dir()]
    if missing:
        sys.stderr.write(f"error: not a directory: {missing[0]}\n")
        return 1
    sys.stdout.write(write_report(args.dirs, args.out, args.evaluate, args.curves, args.title))
    return 0


if __name__ == "__main__":
    sys.exit(main())
