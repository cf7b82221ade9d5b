"""Runs the paper's protocol on our code and writes the tables (issue: reproduce Table 3/4).

Each run is ``python run.py env=E reward=R timing=T seed=S`` in its own dir
``benchmarks/results/runs/<env>-<reward>-<timing>[-<novelty>][-<tag>]/seed<S>`` (the
detector when not the autoencoder; ``--tag`` names runs with extra overrides). Runs that finished are
skipped and interrupted ones resumed, so the results accumulate across sessions. ``budget.*``
overrides apply to resumed runs too, and a run its budget stopped continues when they leave it
more (``budget.max_frames=400000`` carries on the runs a 150k-frame cap stopped, as if they had
been started with 400k). Such a run with no buffer left to resume from (``last.pt`` and ``buffer-*/`` are
not committed) starts afresh, its old files deleted, only with ``--rerun-capped``. ``--jobs`` runs go in
parallel (one torch thread each). SIGTERM or Ctrl-C (or ``--stop-after`` minutes) starts no more runs and
passes SIGTERM on to the runs in flight, which save a resumable checkpoint; a run not started keeps its files.
At the end (and with ``--report-only``) the report is rebuilt from every run dir found, with its learning
curves, as ``python -m torchrl_novelty.analysis.report`` does (the command is in the report).

Examples (from the repo root):
    python -m benchmarks.tools.reproduce --env mountaincar acrobot --timing update --seeds 0-19 --jobs 2
    python -m benchmarks.tools.reproduce --novelty rnd counts --timing update --seeds 0-4   # detectors compared
    python -m benchmarks.tools.reproduce --env acrobot --novelty rnd --tag window --seeds 0-2 novelty.stats_window=25600
    python -m benchmarks.tools.reproduce --env mountaincar --timing stored --seeds 0-19 budget.max_frames=400000
    python -m benchmarks.tools.reproduce --env mountaincar --timing stored --seeds 0-4 --rerun-capped budget.max_frames=400000
    python -m benchmarks.tools.reproduce --env lunarlander --timing update --seeds 5-9 --stop-after 150
    python -m benchmarks.tools.reproduce --report-only
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from omegaconf import OmegaConf

from benchmarks.common import RESULTS, ROOT, RUNS, cell_run_dir
from torchrl_novelty.app.checkpoint import CheckpointError, load_checkpoint
from torchrl_novelty.app.rundir import buffer_dirs, continuation_problem
from torchrl_novelty.app.overrides import hydra_override
from torchrl_novelty.app.config import reward_mode_ignores
from torchrl_novelty.app.stops import BUDGET_STOPS, StopReason, budget_left
from torchrl_novelty.analysis.report import write_report
from torchrl_novelty.analysis.runs import default_choices
from torchrl_novelty.app.signals import StopRequest

TABLES = RESULTS / "paper_tables.md"
FIGURES = RESULTS / "figures"

#: Seconds between the main thread's looks at a stop request or the ``--stop-after`` deadline.
POLL_S = 5.0

log = logging.getLogger("reproduce")


class RunProcesses:
    """The ``run.py`` processes in flight: starts them unless a stop was requested, and stops them.

    A run that gets this script's SIGTERM as well as the same signal from elsewhere (Ctrl-C in the terminal
    reaches the whole process group, Slurm signals every process of a job) takes them as one stop request;
    a second Ctrl-C stops everything at once, without checkpoints.
    """

    def __init__(self, stop_request: StopRequest) -> None:
        self.stopped = False
        self._stop_request = stop_request
        self._running: set[subprocess.Popen] = set()
        self._lock = threading.Lock()

    @property
    def stopping(self) -> bool:
        """A stop was requested: by :meth:`stop`, or by a signal the main thread has not acted on yet (a run
        that got the same signal may end before it does, and its thread must not start the next)."""
        return self.stopped or self._stop_request.requested

    def start(self, command: list[str], delete_first: Path | None = None) -> subprocess.Popen | None:
        """Deletes ``delete_first`` (a capped run's old files) and starts ``command``; neither when a stop was
        requested (returns None)."""
        with self._lock:
            if self.stopping:
                return None
            if delete_first is not None:
                shutil.rmtree(delete_first)
            process = subprocess.Popen(command, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self._running.add(process)
            return process

    def finished(self, process: subprocess.Popen) -> None:
        with self._lock:
            self._running.discard(process)

    def stop(self) -> None:
        """Starts no more runs and sends SIGTERM to those in flight."""
        with self._lock:
            self.stopped = True
            for process in self._running:
                process.send_signal(signal.SIGTERM)


def _seeds(text: str) -> list[int]:
    """``--seeds``: ``0-19`` or ``0,3,5-7``; argparse turns the error into a one-line usage message."""
    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.partition("-")
        if not first.isdigit() or (dash and not last.isdigit()) or int(last or first) < int(first):
            raise argparse.ArgumentTypeError(f"{part!r} in {text!r} is not a seed or a range first-last "
                                             "(e.g. 0-19 or 0,3,5-7)")
        seeds += list(range(int(first), int(last or first) + 1))
    return seeds


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1; got {text!r}")
    return int(text)


def _continuation_problem(run_dir: Path) -> str | None:
    """Why the run in ``run_dir``, stopped by its budget, cannot continue (``None``: it can), as ``train`` decides."""
    try:
        checkpoint = load_checkpoint(run_dir / "last.pt")
    except FileNotFoundError:
        return "has no last.pt to resume from"
    except CheckpointError as err:
        return f"has a last.pt it cannot resume from ({err})"
    return continuation_problem(run_dir, checkpoint)


def _status(run_dir: Path, budget: list[str]) -> tuple[str, str | None]:
    """``new``, ``resumable`` (interrupted, or stopped by a budget that ``budget`` raises), ``capped`` (stopped
    by a budget that ``budget`` raises, where ``train`` refuses to continue: no buffer, or in the middle of an
    episode) or ``done``; with, for ``capped``, why it cannot continue."""
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
    if summary is not None and summary["stop_reason"] != StopReason.INTERRUPTED:
        if not (budget and summary["stop_reason"] in BUDGET_STOPS):
            return "done", None
        limits = OmegaConf.merge(OmegaConf.load(run_dir / "config.yaml").budget,
                                 OmegaConf.from_dotlist(budget).budget)
        if not budget_left(limits, summary["episodes"], summary["frames"]):
            return "done", None
        problem = _continuation_problem(run_dir)
        return ("capped", problem) if problem else ("resumable", None)
    resumable = (run_dir / "last.pt").is_file() and bool(buffer_dirs(run_dir))
    return ("resumable" if resumable else "new"), None


def _run(processes: RunProcesses, env: str, reward: str, timing: str, novelty: str, seed: int, extra: list[str],
         tag: str | None, rerun_capped: bool = False) -> str:
    parts = [env, reward, timing, None if novelty == default_choices()["novelty"] else novelty, tag]
    cell = "-".join(part for part in parts if part)
    run_dir = cell_run_dir(RUNS / cell, seed)
    budget = [item for item in extra if item.startswith("budget.")]
    status, problem = _status(run_dir, budget)
    if status == "done":
        return f"{run_dir.relative_to(ROOT)}: already done"
    if status == "capped" and not rerun_capped:
        return (f"{run_dir.relative_to(ROOT)}: stopped by its budget and cannot continue: it {problem}. "
                "--rerun-capped starts it afresh under the budget given")
    if status == "resumable":  # output_subdir=null: Hydra keeps the run's first .hydra/overrides.yaml
        args = [hydra_override("resume", run_dir), "hydra.output_subdir=null", *budget]
    else:
        read = [f"{key}={value}" for key, value in (("timing", timing), ("novelty", novelty))
                if not reward_mode_ignores(key, reward)]  # run.py warns of the others
        args = [f"env={env}", f"reward={reward}", *read, f"seed={seed}", "logger.progress=false",
                "logger.backend=none", *extra]
    command = [sys.executable, str(ROOT / "run.py"), *args, hydra_override("hydra.run.dir", run_dir)]
    process = processes.start(command, delete_first=run_dir if status == "capped" else None)
    if process is None:
        return f"{run_dir.relative_to(ROOT)}: not started (stop requested)"
    _, stderr = process.communicate()
    processes.finished(process)
    if process.returncode != 0:  # with a stop request: one that came before run.py could catch it
        outcome = "stopped while starting, without a checkpoint" if processes.stopping else "FAILED"
        last_line = stderr.strip().splitlines()[-1:]
        return f"{run_dir.relative_to(ROOT)}: {outcome} (exit code {process.returncode}: {last_line})"
    summary = json.loads((run_dir / "summary.json").read_text())
    return (f"{run_dir.relative_to(ROOT)}: {summary['stop_reason']} after {summary['episodes']} episodes, "
            f"{summary['frames']} frames, {summary['wall_time']:.0f} s")


def _run_all(cells: list[tuple], args: argparse.Namespace) -> None:
    deadline = None if args.stop_after is None else time.monotonic() + 60 * args.stop_after
    with StopRequest(action="starting no more runs, stopping those in flight with a checkpoint") as stop, \
            ThreadPoolExecutor(max_workers=args.jobs) as pool:
        processes = RunProcesses(stop)
        pending = {pool.submit(_run, processes, *cell, args.extra, args.tag, args.rerun_capped) for cell in cells}
        while pending:
            done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for future in done:
                log.info(future.result())
            out_of_time = deadline is not None and time.monotonic() >= deadline
            if (stop.requested or out_of_time) and not processes.stopped:
                if not stop.requested:
                    log.warning("--stop-after %g min: %s", args.stop_after, stop.action)
                processes.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=["mountaincar", "acrobot"])
    parser.add_argument("--reward", nargs="+", default=["intrinsic"])
    parser.add_argument("--timing", nargs="+", default=["update", "stored"])
    parser.add_argument("--novelty", nargs="+", default=["autoencoder"], help="detectors: autoencoder rnd counts")
    parser.add_argument("--seeds", type=_seeds, default="0-19", help="e.g. 0-19 or 0,3,5-7")
    parser.add_argument("--jobs", type=_positive, default=2, help="runs in parallel (one core each)")
    parser.add_argument("--evaluate", type=int, default=100, help="greedy episodes per winner in the report")
    parser.add_argument("--tag", default=None, help="appended to the cell's dir name (runs with extra overrides)")
    parser.add_argument("--rerun-capped", action="store_true",
                        help="start afresh (deleting its files) a run its budget stopped that the budget given "
                             "raises, when it has no buffer to resume from")
    parser.add_argument("--stop-after", type=float, default=None, metavar="MINUTES",
                        help="then start no more runs and stop those in flight with a resumable checkpoint")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("extra", nargs="*", help="more run.py overrides, e.g. agent.loss_function=logcosh")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.extra and not args.tag and not all(item.startswith("budget.") for item in args.extra):
        parser.error("overrides other than budget.* change the runs: give them a --tag, so their dirs differ")
    if not args.report_only:
        cells = list(itertools.product(args.env, args.reward, args.timing, args.novelty, args.seeds))
        # a reward mode that reads no novelty (the extrinsic baseline) gets one cell, not one per timing and
        # detector: the defaults' (conf/config.yaml), which name its dir
        ignores, default = reward_mode_ignores, default_choices()
        cells = list(dict.fromkeys(
            (env, reward, default["timing"] if ignores("timing", reward) else timing,
             default["novelty"] if ignores("novelty", reward) else novelty, seed)
            for env, reward, timing, novelty, seed in cells))
        # seeds outermost: every cell gets its first seeds before any cell gets many
        cells.sort(key=lambda cell: (cell[4], *cell[:4]))
        try:
            _run_all(cells, args)
        except KeyboardInterrupt as error:  # a second Ctrl-C (from a terminal the runs got it too: no checkpoints)
            log.error("%s; the report is not rewritten", error)
            return 130
    write_report([RUNS], TABLES, evaluate_episodes=args.evaluate, curves=FIGURES)
    log.info("wrote %s", TABLES.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
