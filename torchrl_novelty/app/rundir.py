"""The run dir: the one module that knows what a run writes where, and how it is kept consistent.

A run dir holds ``config.yaml`` (the resolved config), ``overrides.yaml`` (the command-line
overrides it was started with), ``metrics.csv`` and ``timing.csv`` (a row per episode),
``logs/`` (the configured logger's files), ``winner.pt`` (the first winning policy),
``last.pt`` with the ``buffer-*/`` directory it names (resumable), with evaluation during training
``greedy_eval.csv`` (a row per greedy evaluation) and ``best.pt`` (the best greedy policy), the cached evaluations
``eval.json`` / ``eval_winning.json`` / ``eval_best.json`` (named by their checkpoint's SHA-256) and, once the run
ends, a one-line ``summary.json``. ``.lock`` holds the dir for the process training there.

A list of seeds trained in one process (``seeds=[...]``) writes one such run dir per seed,
``seed_<s>/``, beside ``seeds.yaml`` (the config they were started with) and ``overrides.yaml``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # Windows: runs are not locked
    fcntl = None

from omegaconf import DictConfig, OmegaConf
from torchrl.data import ReplayBuffer

from torchrl_novelty.app.checkpoint import CheckpointError, Progress, load_checkpoint, save_checkpoint

__all__ = ["BEST_FILE", "CONFIG_FILE", "EVAL_BEST_FILE", "EVAL_FILE", "GREEDY_EVAL_FILE", "EVAL_WINNING_FILE", "LAST_FILE", "METRICS_FILE", "OVERRIDES_FILE",
           "RUN_DIR_FORMAT", "SEEDS_FILE", "SUMMARY_FILE", "TIMING_FILE", "WINNER_FILE", "RunDirInUse", "buffer_dir", "buffer_dirs", "cached_beside",
           "checkpoint_sha256", "continuation_problem", "discard_earlier_outputs", "find_checkpoint", "read_seeds",
           "read_summary", "run_dir_lock", "save_overrides", "save_resumable", "saved_overrides", "seed_dir",
           "seed_overrides", "write_seeds", "write_summary"]

#: The version of this layout, in every ``summary.json`` (``"format"``); ``python -m torchrl_novelty.app.migrate``
#: brings older run dirs to it.
RUN_DIR_FORMAT = 2
CONFIG_FILE = "config.yaml"
#: The command-line overrides the run was started with (the report groups runs by them).
OVERRIDES_FILE = "overrides.yaml"
METRICS_FILE = "metrics.csv"
TIMING_FILE = "timing.csv"
SUMMARY_FILE = "summary.json"
LAST_FILE = "last.pt"
WINNER_FILE = "winner.pt"
EVAL_FILE = "eval.json"
EVAL_WINNING_FILE = "eval_winning.json"
EVAL_BEST_FILE = "eval_best.json"
#: A row per greedy evaluation during training (``eval.every``).
GREEDY_EVAL_FILE = "greedy_eval.csv"
#: The policy of the best greedy evaluation so far, loadable like ``winner.pt``.
BEST_FILE = "best.pt"
#: In the dir of a list of seeds: the config they were started with and the launch's overrides.
SEEDS_FILE = "seeds.yaml"


class RunDirInUse(CheckpointError):
    """Another process is training in this run directory."""


@contextmanager
def run_dir_lock(run_dir: str | os.PathLike) -> Iterator[None]:
    """Holds ``run_dir`` for one process: an exclusive ``flock`` on ``run_dir/.lock``, released on exit.

    Two runs writing one directory (two jobs given the same ``hydra.run.dir``, a run resumed
    while it still runs) would interleave their checkpoints and metrics; the second is refused
    instead. The operating system drops the lock of a process that dies, so a killed run
    leaves nothing to clean up. Where ``fcntl`` is missing (Windows) nothing is locked.

    Raises:
        RunDirInUse: another process holds ``run_dir``; the message names its pid.

    Example:
        >>> import tempfile
        >>> run_dir = tempfile.mkdtemp()
        >>> with run_dir_lock(run_dir):
        ...     with run_dir_lock(run_dir):
        ...         pass
        Traceback (most recent call last):
        ...
        torchrl_novelty.app.rundir.RunDirInUse: ... is in use by another run (pid ...); ...
    """
    path = Path(run_dir) / ".lock"
    with open(path, "a+") as handle:
        if fcntl is not None:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                owner = handle.read().strip() or "unknown"
                raise RunDirInUse(f"{run_dir} is in use by another run (pid {owner}); "
                                  "give each run its own hydra.run.dir") from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}\n")
            handle.flush()
        yield


def checkpoint_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a checkpoint file, hex: what a result cached beside it names it by."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def cached_beside(
    checkpoint: Path, cache: Path, digest_key: str, reusable: Callable[[dict[str, Any]], bool],
    measure: Callable[[], dict[str, Any]] | None,
) -> dict[str, Any] | None:
    """A measurement of ``checkpoint`` kept in the JSON file ``cache``, which names it by its SHA-256.

    The cache is reused when it names this very file under ``digest_key`` and
    ``reusable(cache)``; else ``measure()`` is taken, saved with the digest and returned.
    Without the checkpoint (an unsolved run, a clone without checkpoints) there is nothing
    to check the cache against or to measure: it is returned as it is.

    Args:
        checkpoint: the file measured, e.g. a run's ``winner.pt``.
        cache: the JSON file beside it.
        digest_key: the cache's key for the checkpoint's digest, e.g. ``"winner_sha256"``.
        reusable: whether a cache of this checkpoint answers the question asked now.
        measure: the measurement, ``None`` to only read the cache.

    Returns:
        the cached or new measurement; ``None`` when there is none to give.

    Example:
        >>> import tempfile
        >>> run_dir = Path(tempfile.mkdtemp())
        >>> _ = (run_dir / "winner.pt").write_bytes(b"weights")
        >>> ask = lambda: cached_beside(run_dir / "winner.pt", run_dir / "eval.json", "winner_sha256",
        ...                             lambda cached: True, lambda: {"mean": -100.0})
        >>> ask()["mean"], ask() == json.loads((run_dir / "eval.json").read_text())
        (-100.0, True)
    """
    cached = json.loads(cache.read_text()) if cache.is_file() else None
    if not checkpoint.is_file():
        return cached
    digest = checkpoint_sha256(checkpoint)
    if cached is not None and cached.get(digest_key) == digest and reusable(cached):
        return cached
    if measure is None:
        return None
    result = {**measure(), digest_key: digest}
    cache.write_text(json.dumps(result) + "\n")
    return result


def find_checkpoint(path: str | os.PathLike, names: tuple[str, ...] = (WINNER_FILE, LAST_FILE)) -> Path:
    """``path`` itself if it is a file, else the first of ``names`` inside the run dir ``path``."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise FileNotFoundError(f"{path} is neither a checkpoint file nor a run directory")
    for name in names:
        if (path / name).is_file():
            return path / name
    raise FileNotFoundError(f"no {' or '.join(names)} in {path}")


def save_resumable(run_dir: str | os.PathLike, payload: dict[str, Any], buffer: ReplayBuffer | None) -> Path:
    """Writes ``run_dir/last.pt`` and the replay buffer it resumes with, as one step.

    The buffer is dumped to a new ``buffer-*/`` directory first; ``last.pt``, renamed into
    place, names it; only then are the other buffer directories removed. A save cut off
    anywhere leaves either the previous ``last.pt`` with its buffer or the new pair.

    Args:
        run_dir: the run's directory.
        payload: what :func:`save_checkpoint` stores; the buffer directory's name is added as ``"buffer"``.
        buffer: the replay buffer to keep, or ``None`` (a solved run keeps none).

    Returns:
        the path of ``last.pt``.

    Example:
        >>> import tempfile, torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(8))
        >>> _ = buffer.extend(TensorDict({"x": torch.arange(3)}, [3]))
        >>> run_dir = tempfile.mkdtemp()
        >>> last = save_resumable(run_dir, {"kind": "training"}, buffer)
        >>> [path.name for path in buffer_dirs(run_dir)] == [load_checkpoint(last)["buffer"]]
        True
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    name = None
    if buffer is not None:
        directory = Path(tempfile.mkdtemp(prefix="buffer-", dir=run_dir))
        buffer.dumps(str(directory))
        name = directory.name
    last = save_checkpoint(run_dir / LAST_FILE, {**payload, "buffer": name})
    for stale in buffer_dirs(run_dir):
        if stale.name != name:
            shutil.rmtree(stale, ignore_errors=True)
    return last


def buffer_dir(run_dir: str | os.PathLike, checkpoint: dict[str, Any]) -> Path | None:
    """The replay buffer directory that ``checkpoint`` (read from ``run_dir/last.pt``) resumes with.

    ``None`` when it kept none, or when that directory is gone.
    """
    name = checkpoint["buffer"]
    if name is None or not (Path(run_dir) / name).is_dir():
        return None
    return Path(run_dir) / name


def buffer_dirs(run_dir: str | os.PathLike) -> list[Path]:
    """Every replay buffer directory in ``run_dir``: the one ``last.pt`` names, and any a cut-off save left."""
    return sorted(path for path in Path(run_dir).glob("buffer*") if path.is_dir())


def discard_earlier_outputs(run_dir: str | os.PathLike, continuing: bool) -> None:
    """Removes from ``run_dir`` what a run starting there would otherwise be taken to have written.

    A continuation loses its earlier ``summary.json`` until it ends (the report would read it as
    the outcome of a running run). A fresh run in a used dir also loses the earlier run's
    ``winner.pt``, ``last.pt`` with its buffer directories, ``best.pt``, ``greedy_eval.csv``, the cached
    evaluations and ``overrides.yaml`` (the caller writes the new run's).

    Args:
        run_dir: the run's directory.
        continuing: whether the starting run resumes the one whose ``last.pt`` is there.
    """
    run_dir = Path(run_dir)
    names = (SUMMARY_FILE,) if continuing else (SUMMARY_FILE, WINNER_FILE, LAST_FILE, BEST_FILE, GREEDY_EVAL_FILE,
                                                 EVAL_FILE, EVAL_WINNING_FILE, EVAL_BEST_FILE, OVERRIDES_FILE)
    for name in names:
        (run_dir / name).unlink(missing_ok=True)
    if not continuing:
        for directory in buffer_dirs(run_dir):
            shutil.rmtree(directory)


def continuation_problem(run_dir: str | os.PathLike, checkpoint: dict[str, Any]) -> str | None:
    """Why the run in ``run_dir``, stopped by its budget, cannot go on under a larger one; ``None`` if it can.

    A run continues only from an episode's end (a cap that fell mid-episode lost what the rest of
    that episode would have been) and with the replay buffer its ``last.pt`` names. The reason reads
    on from the run dir's name: ``f"{run_dir} {problem}"``.

    Args:
        run_dir: the run's directory.
        checkpoint: its ``last.pt``, as :func:`load_checkpoint` reads it.

    Example:
        >>> progress = {"episode": 750, "frames": 150000, "episode_end_frame": 149850}
        >>> continuation_problem("runs/seed2", {"progress": progress, "buffer": None}).split(";")[0]
        'stopped at frame 150000, 150 frames into episode 751'
    """
    progress = Progress(**checkpoint["progress"])
    frames, episode_end = progress.frames, progress.episode_end_frame
    if frames != episode_end:
        return (f"stopped at frame {frames}, {frames - episode_end} frames into episode "
                f"{progress.episode + 1}; only a run stopped at an episode's end continues under a larger budget")
    if buffer_dir(run_dir, checkpoint) is None:
        return "kept no replay buffer; it cannot continue under a larger budget"
    return None


def save_overrides(run_dir: str | Path, overrides: Sequence[str]) -> None:
    """Writes the command-line overrides a run is started with to its :data:`OVERRIDES_FILE`."""
    (Path(run_dir) / OVERRIDES_FILE).write_text(OmegaConf.to_yaml(list(overrides)))


def saved_overrides(run_dir: str | Path) -> list[str]:
    """The command-line overrides a run was started with (its :data:`OVERRIDES_FILE`); ``[]`` without one."""
    path = Path(run_dir) / OVERRIDES_FILE
    return list(OmegaConf.load(path)) if path.is_file() else []


def read_summary(run_dir: str | Path) -> dict[str, Any] | None:
    """The run's ``summary.json``; ``None`` while it runs (or after it died)."""
    path = Path(run_dir) / SUMMARY_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def write_summary(run_dir: str | Path, summary: dict[str, Any]) -> None:
    """Writes ``summary.json``, one line."""
    (Path(run_dir) / SUMMARY_FILE).write_text(json.dumps(summary) + "\n")


def seed_dir(run_dir: str | Path, seed: int) -> Path:
    """The run dir of ``seed`` in the dir of a list of seeds."""
    return Path(run_dir) / f"seed_{seed}"


def seed_overrides(overrides: Sequence[str], seed: int) -> list[str]:
    """The overrides of a list-of-seeds launch as one seed's run: ``seeds``, ``slots`` and ``seed`` become ``seed=<seed>``.

    Example:
        >>> seed_overrides(["env=acrobot", "seeds=[0,1,2]", "slots=2"], 1)
        ['env=acrobot', 'seed=1']
    """
    kept = [item for item in overrides if item.lstrip("+~").split("=", 1)[0] not in ("seeds", "slots", "seed")]
    return [*kept, f"seed={seed}"]


def write_seeds(run_dir: str | Path, cfg: DictConfig, overrides: Sequence[str]) -> None:
    """Writes :data:`SEEDS_FILE` (``cfg`` without its ``resume``) and :data:`OVERRIDES_FILE` in a list of seeds' dir."""
    config = OmegaConf.to_container(cfg, resolve=True)
    config["resume"] = None
    (Path(run_dir) / SEEDS_FILE).write_text(OmegaConf.to_yaml({"config": config, "overrides": list(overrides)}))
    save_overrides(run_dir, overrides)


def read_seeds(run_dir: str | Path) -> tuple[DictConfig, list[str]]:
    """The config and the overrides a list of seeds in ``run_dir`` was started with (:func:`write_seeds`)."""
    path = Path(run_dir) / SEEDS_FILE
    if not path.is_file():
        if (Path(run_dir) / LAST_FILE).is_file():
            raise CheckpointError(f"resume: {run_dir} is one run's dir (it holds a {LAST_FILE}, no {SEEDS_FILE}): "
                                  "resume it without seeds")
        raise CheckpointError(f"resume: {run_dir} holds neither a {LAST_FILE} nor a {SEEDS_FILE} (a list of seeds' dir)")
    saved = OmegaConf.load(path)
    return saved.config, list(saved.overrides)
