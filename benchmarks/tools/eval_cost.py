"""What one greedy evaluation during training costs: ``python -m benchmarks.tools.eval_cost``.

Builds a run's components at the paper's network sizes for each env, and times
``GreedyEvaluator.maybe_evaluate`` (``eval.episodes`` greedy episodes on a fresh env, the generators
saved and restored, a row of ``greedy_eval.csv``, ``best.pt`` when the mean improves) with the
untrained policy, whose episodes last as long as the env lets an untrained one (MountainCar: its 200
steps; CartPole: about 10). The cost per step gives that of an evaluation of the longest episodes.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch
from hydra import compose, initialize_config_dir

from benchmarks.common import ENVS, RESULTS, ROOT, git_commit
from torchrl_novelty.app.builders import build
from torchrl_novelty.app.greedy_eval import GreedyEvaluator
from torchrl_novelty.app.metrics import MetricsWriter, cpu_model, read_metrics
from torchrl_novelty.app.rundir import GREEDY_EVAL_FILE


def _measure(env: str, episodes: int, repeats: int) -> dict:
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name="config", overrides=[f"env={ENVS[env]}", f"eval.episodes={episodes}",
                                                       "eval.every=1", "logger.progress=false"])
    torch.manual_seed(cfg.seed)  # the untrained policy, hence its episodes' lengths, of the run's seed
    parts = build(cfg)
    run_dir = Path(tempfile.mkdtemp())
    metrics = MetricsWriter(run_dir, "none", "eval_cost")
    evaluator = GreedyEvaluator(run_dir, cfg, parts.actor, parts.novelty, parts.threshold, "", metrics)
    evaluator.maybe_evaluate(1, 0)  # warm-up
    seconds, cpu = [], []
    for frames in range(2, repeats + 2):
        start, start_cpu = time.perf_counter(), time.process_time()
        evaluator.maybe_evaluate(frames, 0)
        seconds.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    evaluator.close()
    metrics.close()
    rows = read_metrics(run_dir / GREEDY_EVAL_FILE)
    steps = abs(float(rows[-1]["mean"])) * episodes  # CartPole and MountainCar: a reward of +1 or -1 per step
    median, median_cpu = statistics.median(seconds), statistics.median(cpu)
    longest = gym.spec(env).max_episode_steps * episodes
    return {"env": env, "hidden": list(cfg.agent.hidden), "seconds": median, "spread": (min(seconds), max(seconds)),
            "cpu": median_cpu, "steps": steps, "ms_per_step": 1000 * median / steps, "longest_steps": longest,
            "longest_seconds": median / steps * longest}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tools.eval_cost", description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "MountainCar-v0"],
                        choices=["CartPole-v1", "MountainCar-v0"], help="envs of one reward per step")
    parser.add_argument("--episodes", type=int, default=10, help="greedy episodes per evaluation (eval.episodes)")
    parser.add_argument("--repeats", type=int, default=5, help="evaluations timed per env (median)")
    parser.add_argument("--out", type=Path, default=RESULTS / "eval_cost.md")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results = [_measure(env, args.episodes, args.repeats) for env in args.envs]
    lines = [
        "# The cost of one greedy evaluation during training",
        "",
        f"Command: `python -m benchmarks.tools.eval_cost --envs {' '.join(args.envs)} --episodes {args.episodes} "
        f"--repeats {args.repeats}`",
        f"Machine: {cpu_model()}; torch {torch.__version__}, 1 thread; commit {git_commit()}.",
        "",
        f"One evaluation: {args.episodes} greedy episodes of the untrained policy at the paper's network sizes, on a",
        "fresh env, the generators saved and restored, its row written; wall seconds, median of the repeats",
        "[min, max], and CPU seconds of the process (median; the cores were shared while it ran). Longest: the",
        "same wall cost per step over episodes of the env's full time limit (a solved CartPole policy).",
        "",
        "| env | Q-network | wall s per evaluation | CPU s | steps | ms per step | longest: steps | longest: wall s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(f"| {r['env']} | {'-'.join(map(str, r['hidden']))} | {r['seconds']:.3f} "
                     f"[{r['spread'][0]:.3f}, {r['spread'][1]:.3f}] | {r['cpu']:.3f} | {r['steps']:.0f} "
                     f"| {r['ms_per_step']:.3f} "
                     f"| {r['longest_steps']} | {r['longest_seconds']:.2f} |")
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
