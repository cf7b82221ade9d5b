"""Runs per hour of one training job alone against two at once through the joblib launcher.

Each measurement is a whole ``python run.py -m`` sweep, timed from the outside
(process start, imports and Hydra included): one job (``seed=0``), then two
jobs in parallel (``seed=0,1``, ``hydra/launcher=joblib hydra.launcher.n_jobs=2``),
each job one torch thread and ``--frames`` frames at the paper's settings. The
scaling is ``2 * t_one / t_two``: 2.0 means the second core doubles the runs per
hour. Median of ``--repeats``, alternating one and two. Results go to
``benchmarks/results/parallel_scaling.md``.

Example (from the repo root):
    python -m benchmarks.tools.parallel_scaling --frames 3000 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, git_commit
from torchrl_novelty.app.metrics import cpu_model

OUT = RESULTS / "parallel_scaling.md"


def sweep_seconds(env: str, frames: int, seeds: str, jobs: int) -> float:
    """Wall seconds of one ``run.py -m`` sweep over ``seeds`` with ``jobs`` joblib workers."""
    with tempfile.TemporaryDirectory() as sweep_dir:
        command = [sys.executable, str(ROOT / "run.py"), "-m", f"env={env}", f"seed={seeds}",
                   f"budget.max_frames={frames}", "budget.max_episodes=100000", "logger.progress=false",
                   "logger.backend=none", "logger.checkpoint_every=0", f"hydra.sweep.dir={sweep_dir}"]
        if jobs > 1:
            command += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs}"]
        start = time.perf_counter()
        result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})
        elapsed = time.perf_counter() - start
        if result.returncode != 0:
            raise RuntimeError(f"sweep failed:\n{result.stderr[-2000:]}")
        finished = len(list(Path(sweep_dir).glob("*/summary.json")))
        if finished != len(seeds.split(",")):
            raise RuntimeError(f"{finished} of the sweep's jobs wrote a summary.json")
        return elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="mountaincar")
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    one, two = [], []
    for repeat in range(args.repeats):
        one.append(sweep_seconds(args.env, args.frames, "0", jobs=1))
        two.append(sweep_seconds(args.env, args.frames, "0,1", jobs=2))
        print(f"repeat {repeat}: one job {one[-1]:.1f} s, two jobs {two[-1]:.1f} s", flush=True)
    t_one, t_two = statistics.median(one), statistics.median(two)
    lines = [
        "# Two training jobs on two cores (joblib launcher) against one",
        "",
        f"Command: `python -m benchmarks.tools.parallel_scaling --env {args.env} --frames {args.frames} "
        f"--repeats {args.repeats}`; commit {git_commit()}; {cpu_model()}; each job 1 torch thread, "
        f"{args.frames} frames at the paper's settings; wall time of the whole sweep process; median of the repeats.",
        "",
        "| jobs | wall s (median) | all repeats | runs per hour |",
        "|---|---|---|---|",
        f"| 1 | {t_one:.1f} | {', '.join(f'{t:.1f}' for t in one)} | {3600 / t_one:.1f} |",
        f"| 2 (joblib, n_jobs=2) | {t_two:.1f} | {', '.join(f'{t:.1f}' for t in two)} | {2 * 3600 / t_two:.1f} |",
        "",
        f"Scaling, runs per hour of two jobs over one: **{2 * t_one / t_two:.2f}x** (2.00 is perfect).",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-1:]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
