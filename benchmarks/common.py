"""What the benchmark scripts share: where the results go, the envs they time, the commit they measure."""

from __future__ import annotations

import subprocess
from pathlib import Path

#: The repo root: ``run.py`` and ``conf/`` are here.
ROOT = Path(__file__).resolve().parents[1]
#: Where every script writes its results file, and where the report and docs link to them.
RESULTS = ROOT / "benchmarks" / "results"
#: The gymnasium ids the speed tools time, with their ``env=`` config names.
ENVS = {"CartPole-v1": "cartpole", "Acrobot-v1": "acrobot", "MountainCar-v0": "mountaincar",
        "LunarLander-v3": "lunarlander"}


def git_commit(tree: Path = ROOT) -> str:
    """The checkout's short commit hash, with ``+changes`` when its tracked files differ from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=tree, capture_output=True, text=True, check=False).stdout.strip()

    return (git("rev-parse", "--short", "HEAD") or "unknown") + ("+changes" if git("status", "--porcelain", "-uno") else "")
