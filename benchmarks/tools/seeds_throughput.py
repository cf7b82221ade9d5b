"""Seed-frames/s per core of N seeds in one process (``seeds=[...]``), beside one seed and the plain loop.

For each env and reward (intrinsic, extrinsic), in the same run and interleaved repeat by repeat: the
plain-PyTorch single-seed loop (``benchmarks/tools/plain_dqn.py``), our app with one seed
(``train``), and the Trainer with N seeds in one process (``train_seeds``) for each N of ``--n``;
each in a fresh subprocess with ``--threads`` torch threads, ``--frames`` frames per seed (the
first 256 fill the buffer). Reported: the median seed-frames/s over ``--repeats``, per core
(divided by the threads), and its ratio to the plain loop. Results go to
``benchmarks/results/seeds_throughput.md``.

Example (from the repo root):
    python -m benchmarks.tools.seeds_throughput --frames 600 --repeats 3 --n 1 4 16
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from benchmarks.common import ENVS, RESULTS, ROOT, git_commit
from torchrl_novelty.app.metrics import cpu_model

OUT = RESULTS / "seeds_throughput.md"

CHILD = r"""
import json, sys, tempfile, time, torch
torch.set_num_threads({threads})
impl, env_id, env_name, frames, intrinsic, n = {args!r}
if impl == "plain":
    from benchmarks.tools.plain_dqn import run
    fps = run(env_id, frames, intrinsic=intrinsic)["fps"]
else:
    from hydra import compose, initialize_config_dir
    from torchrl_novelty.app.train import train, train_seeds
    overrides = [f"env={{env_name}}", "reward=" + ("intrinsic" if intrinsic else "extrinsic"),
                 f"budget.max_frames={{frames}}", "logger.progress=false", "logger.backend=none",
                 "logger.checkpoint_every=0", "eval.every=null", "threads={threads}"]
    if impl == "seeds":
        overrides.append("seeds=[" + ",".join(map(str, range(n))) + "]")
    with initialize_config_dir(config_dir={conf!r}, version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    start = time.perf_counter()
    summaries = train_seeds(cfg, tempfile.mkdtemp()) if impl == "seeds" else [train(cfg, tempfile.mkdtemp())]
    fps = sum(summary["frames"] for summary in summaries) / (time.perf_counter() - start)
print(json.dumps({{"fps": fps}}))
"""


def measure(impl: str, env_id: str, frames: int, intrinsic: bool, threads: int, n: int = 1) -> float:
    """Seed-frames/s of one implementation, in a fresh subprocess (build time included for ``one``/``seeds``)."""
    code = CHILD.format(threads=threads, conf=str(ROOT / "conf"),
                        args=(impl, env_id, ENVS[env_id], frames, intrinsic, n))
    environment = {**os.environ, "OMP_NUM_THREADS": str(threads), "PYTHONWARNINGS": "ignore"}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environment, cwd=ROOT)
    if result.returncode != 0:
        raise RuntimeError(f"{impl} (N={n}) {env_id} failed:\n{result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])["fps"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600, help="frames per seed")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n", type=int, nargs="+", default=[1, 4, 16], help="seeds per process")
    parser.add_argument("--threads", type=int, nargs="+", default=[1])
    parser.add_argument("--envs", nargs="+", default=["MountainCar-v0"], choices=list(ENVS))
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    command = " ".join(argv if argv is not None else sys.argv[1:])
    lines = ["# N seeds in one process: seed-frames/s per core", "",
             f"Command: `python -m benchmarks.tools.seeds_throughput {command}`; {cpu_model()}; commit {git_commit()}; "
             f"{args.frames} frames per seed; median of {args.repeats}, interleaved; build time included. "
             "Per core: seed-frames/s divided by the torch threads.", ""]
    impls = [("plain", 1), ("one", 1), *(("seeds", n) for n in args.n)]
    names = ["plain loop", "ours, one seed", *(f"ours, {n} seeds in one process" for n in args.n)]
    for threads in args.threads:
        lines += [f"## {threads} torch thread(s)", "",
                  "| env | reward | " + " | ".join(names) + " | best N / plain |",
                  "|---|---|" + "---|" * (len(names) + 1)]
        for env_id in args.envs:
            for intrinsic in (True, False):
                runs = {impl: [] for impl in impls}
                for _ in range(args.repeats):
                    for impl, n in impls:
                        runs[(impl, n)].append(measure(impl, env_id, args.frames, intrinsic, threads, n) / threads)
                fps = {impl: statistics.median(values) for impl, values in runs.items()}
                best = max(fps[("seeds", n)] for n in args.n)
                row = (f"| {env_id} | {'intrinsic' if intrinsic else 'extrinsic'} | "
                       + " | ".join(f"{fps[impl]:.1f}" for impl in impls) + f" | {best / fps[('plain', 1)]:.2f} |")
                print(row, flush=True)
                lines.append(row)
        lines.append("")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
