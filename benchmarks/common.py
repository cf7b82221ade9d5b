"""What the benchmark scripts share: where the results go, how a committed cell names its runs, the envs they
time, the commit they measure."""

from __future__ import annotations

import subprocess
from pathlib import Path

#: The repo root: ``run.py`` and ``conf/`` are here.
ROOT = Path(__file__).resolve().parents[1]
#: Where every script writes its results file, and where the report and docs link to them.
RESULTS = ROOT / "benchmarks" / "results"
#: The committed runs: a cell dir per configuration, a run dir per seed (:func:`cell_run_dir`).
RUNS = RESULTS / "runs"
#: The gymnasium ids the speed tools time, with their ``env=`` config names.
ENVS = {"CartPole-v1": "cartpole", "Acrobot-v1": "acrobot", "MountainCar-v0": "mountaincar",
        "LunarLander-v3": "lunarlander"}


def cell_run_dir(cell: Path, seed: int) -> Path:
    """The run dir of ``seed`` in a committed cell dir (``benchmarks.tools.reproduce``'s layout).

    Example:
        >>> cell_run_dir(Path("runs/acrobot-intrinsic-update"), 3).as_posix()
        'runs/acrobot-intrinsic-update/seed3'
    """
    return Path(cell) / f"seed{seed}"


def git_commit(tree: Path = ROOT) -> str:
    """The checkout's short commit hash, with ``+changes`` when its tracked files differ from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=tree, capture_output=True, text=True, check=False).stdout.strip()

    return (git("rev-parse", "--short", "HEAD") or "unknown") + ("+changes" if git("status", "--porcelain", "-uno") else "")
