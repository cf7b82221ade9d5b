"""Where a run's numbers come from: package and library versions, git commit, CPU and threads.

Every ``summary.json`` holds :func:`provenance` under ``"provenance"``. A seeded run repeats
exactly only on the same machine kind (CPU and its vector instructions) with the same versions
and thread count: these are what a result must be compared on.
"""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
from pathlib import Path
from typing import Any

from torchrl_novelty.app.metrics import cpu_model

__all__ = ["LOADED_FROM", "git_state", "provenance"]


def git_state(tree: str | Path | None = None) -> tuple[str | None, bool | None]:
    """The commit checked out in the git work tree holding ``tree`` (by default this package's source)
    and whether tracked files differ from it; ``(None, None)`` outside a work tree (an installed wheel).

    Example:
        >>> commit, dirty = git_state("/")
        >>> commit is None or len(commit) == 40
        True
    """
    cwd = Path(tree) if tree is not None else Path(__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return None, None
    status = git("status", "--porcelain", "--untracked-files=no")
    return commit.strip(), None if status is None else bool(status.strip())


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


#: The commit and dirty flag of the checkout when this process imported the app: the code it trains
#: with, whatever is checked out by the time a long run, or the last of a list of seeds, ends.
LOADED_FROM = git_state()


def provenance(threads: int) -> dict[str, Any]:
    """The versions, commit (:data:`LOADED_FROM`) and machine a run trains with, as ``summary.json`` records them.

    Args:
        threads: the torch threads the run trains on (``threads`` in the config).

    Example:
        >>> record = provenance(threads=1)
        >>> sorted(record)
        ['commit', 'cpu', 'dirty', 'python', 'tensordict', 'threads', 'torch', 'torchrl', 'torchrl_novelty']
    """
    commit, dirty = LOADED_FROM
    return {
        "torchrl_novelty": _version("torchrl_novelty"), "commit": commit, "dirty": dirty,
        "torch": _version("torch"), "torchrl": _version("torchrl"), "tensordict": _version("tensordict"),
        "python": platform.python_version(), "cpu": cpu_model(), "threads": threads,
    }
