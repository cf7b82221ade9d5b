"""Runs the paper's protocol on our code and writes the tables (issue: reproduce Table 3/4).

Each run is ``python run.py env=E reward=R timing=T seed=S`` in its own dir
``benchmarks/results/runs/<env>-<reward>-<timing>[-<novelty>][-<tag>]/seed<S>`` (the
detector when not the autoencoder; ``--tag`` names runs with extra overrides). Runs that finished are
skipped and interrupted ones resumed, so the results accumulate across sessions. ``budget.*``
overrides apply to resumed runs too, and a run its budget stopped continues when they leave it
more (``budget.max_frames=400000`` carries on the runs a 150k-frame cap stopped, as if they had
been started with 400k). Such a run with no buffer left to resume from (``last.pt`` and ``buffer/`` are
not committed) starts afresh, its old files deleted, only with ``--rerun-capped``. ``--jobs`` runs go in
parallel (one torch thread each). At the end (and with ``--report-only``) the report is rebuilt from
every run dir found.

Examples:
    python benchmarks/reproduce.py --env mountaincar acrobot --timing update --seeds 0-19 --jobs 2
    python benchmarks/reproduce.py --novelty rnd counts --timing update --seeds 0-4   # detectors compared
    python benchmarks/reproduce.py --env acrobot --novelty rnd --tag window --seeds 0-2 novelty.stats_window=25600
    python benchmarks/reproduce.py --env mountaincar --timing stored --seeds 0-19 budget.max_frames=400000
    python benchmarks/reproduce.py --env mountaincar --timing stored --seeds 0-4 --rerun-capped budget.max_frames=400000
    python benchmarks/reproduce.py --report-only
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_novelty.config import BUDGET_STOPS, StopReason, budget_left
from torchrl_novelty.report import write_report

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "benchmarks" / "results" / "runs"
TABLES = ROOT / "benchmarks" / "results" / "paper_tables.md"

log = logging.getLogger("reproduce")


def _seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for part in text.split(","):
        first, _, last = part.partition("-")
        seeds += list(range(int(first), int(last or first) + 1))
    return seeds


def _status(run_dir: Path, budget: list[str]) -> str:
    """``new``, ``resumable`` (interrupted, or stopped by a budget that ``budget`` raises), ``capped`` (stopped
    by a budget that ``budget`` raises, with nothing left to resume from) or ``done``."""
    resumable = (run_dir / "last.pt").is_file() and (run_dir / "buffer").is_dir()
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
    if summary is not None and summary["stop_reason"] != StopReason.INTERRUPTED:
        if not (budget and summary["stop_reason"] in BUDGET_STOPS):
            return "done"
        limits = OmegaConf.merge(OmegaConf.load(run_dir / "config.yaml").budget,
                                 OmegaConf.from_dotlist(budget).budget)
        if not budget_left(limits, summary["episodes"], summary["frames"]):
            return "done"
        return "resumable" if resumable else "capped"
    return "resumable" if resumable else "new"


def _run(env: str, reward: str, timing: str, novelty: str, seed: int, extra: list[str], tag: str | None,
         rerun_capped: bool = False) -> str:
    parts = [env, reward, timing, None if novelty == "autoencoder" else novelty, tag]
    cell = "-".join(part for part in parts if part)
    run_dir = RUNS / cell / f"seed{seed}"
    budget = [item for item in extra if item.startswith("budget.")]
    status = _status(run_dir, budget)
    if status == "done":
        return f"{run_dir.relative_to(ROOT)}: already done"
    if status == "capped":
        if not rerun_capped:
            return (f"{run_dir.relative_to(ROOT)}: stopped by its budget with no last.pt and buffer/ to resume "
                    "from; --rerun-capped starts it afresh under the budget given")
        shutil.rmtree(run_dir)
    if status == "resumable":  # output_subdir=null: Hydra keeps the run's first .hydra/overrides.yaml
        args = [f"resume={run_dir}", "hydra.output_subdir=null", *budget]
    else:
        args = [f"env={env}", f"reward={reward}", f"timing={timing}", f"novelty={novelty}", f"seed={seed}",
                "logger.progress=false", "logger.backend=none", *extra]
    command = [sys.executable, str(ROOT / "run.py"), *args, f"hydra.run.dir={run_dir}"]
    environment = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(command, cwd=ROOT, env=environment, capture_output=True, text=True)
    if result.returncode != 0:
        return f"{run_dir.relative_to(ROOT)}: FAILED ({result.stderr.strip().splitlines()[-1:]})"
    summary = json.loads((run_dir / "summary.json").read_text())
    return (f"{run_dir.relative_to(ROOT)}: {summary['stop_reason']} after {summary['episodes']} episodes, "
            f"{summary['frames']} frames, {summary['wall_time']:.0f} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=["mountaincar", "acrobot"])
    parser.add_argument("--reward", nargs="+", default=["intrinsic"])
    parser.add_argument("--timing", nargs="+", default=["update", "stored"])
    parser.add_argument("--novelty", nargs="+", default=["autoencoder"], help="detectors: autoencoder rnd counts")
    parser.add_argument("--seeds", default="0-19", help="e.g. 0-19 or 0,3,5-7")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (one core each)")
    parser.add_argument("--evaluate", type=int, default=100, help="greedy episodes per winner in the report")
    parser.add_argument("--tag", default=None, help="appended to the cell's dir name (runs with extra overrides)")
    parser.add_argument("--rerun-capped", action="store_true",
                        help="start afresh (deleting its files) a run its budget stopped that the budget given "
                             "raises, when it has no buffer to resume from")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("extra", nargs="*", help="more run.py overrides, e.g. agent.loss_function=logcosh")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.extra and not args.tag and not all(item.startswith("budget.") for item in args.extra):
        parser.error("overrides other than budget.* change the runs: give them a --tag, so their dirs differ")
    if not args.report_only:
        cells = list(itertools.product(args.env, args.reward, args.timing, args.novelty, _seeds(args.seeds)))
        # seeds outermost: every cell gets its first seeds before any cell gets many
        cells.sort(key=lambda cell: (cell[4], *cell[:4]))
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(_run, *cell, args.extra, args.tag, args.rerun_capped) for cell in cells]
            for future in as_completed(futures):
                log.info(future.result())
    write_report([RUNS], TABLES, evaluate_episodes=args.evaluate)
    log.info("wrote %s", TABLES.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
