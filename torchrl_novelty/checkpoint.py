"""Checkpoint files: written atomically, read back with ``torch.load(weights_only=True)``."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # Windows: runs are not locked
    fcntl = None

import torch
from torchrl.data import ReplayBuffer

from torchrl_novelty.runs import OVERRIDES_FILE

__all__ = ["CheckpointError", "FORMAT", "Progress", "RunDirInUse", "buffer_dir", "buffer_dirs", "cached_beside",
           "checkpoint_sha256", "continuation_problem", "discard_earlier_outputs", "find_checkpoint", "hydra_override",
           "load_checkpoint", "resume_override", "run_dir_lock", "save_checkpoint", "save_resumable"]

#: Tag stored in every checkpoint this package writes.
FORMAT = "torchrl_novelty.checkpoint/1"


@dataclass
class Progress:
    """Counters of a run, saved in every checkpoint (``dataclasses.asdict``)."""

    episode: int = 0
    frames: int = 0
    updates: int = 0
    wall_time: float = 0.0
    stop_reason: str | None = None
    #: the frame count when the last finished episode ended (a run stopped mid-episode cannot continue exactly)
    episode_end_frame: int = 0


class CheckpointError(ValueError):
    """A file is not a readable torchrl_novelty checkpoint."""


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
        torchrl_novelty.checkpoint.RunDirInUse: ... is in use by another run (pid ...); ...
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


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Writes ``payload`` (tensors, state dicts, numbers, strings) to ``path``.

    The file is written next to its destination and renamed, so an interrupted
    save never leaves a truncated checkpoint behind.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    return path


def checkpoint_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a checkpoint file, hex: what a result cached beside it names it by."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def cached_beside(
    checkpoint: Path, cache: Path, digest_key: str, reusable: Callable[[dict[str, Any]], bool],
    measure: Callable[[], dict[str, Any]] | None,
) -> dict[str, Any] | None:
    """A measurement of ``checkpoint`` kept in the JSON file ``cache``, which names it by its SHA-256.

    The cache is reused when it names this very file under ``digest_key`` (a cache without
    the key, written before caches named their checkpoint, is taken as it is) and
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
    if cached is not None and cached.get(digest_key, digest) == digest and reusable(cached):
        return cached
    if measure is None:
        return None
    result = {**measure(), digest_key: digest}
    cache.write_text(json.dumps(result) + "\n")
    return result


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`save_checkpoint`.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        CheckpointError: if the file is corrupt, not a checkpoint, or another program's.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch.load fails in many ways on a corrupt or foreign file
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path} is not a readable checkpoint ({type(err).__name__}: {first_line})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a torchrl_novelty checkpoint (expected format {FORMAT!r})")
    return payload


def find_checkpoint(path: str | os.PathLike, names: tuple[str, ...] = ("winner.pt", "last.pt")) -> Path:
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
    last = save_checkpoint(run_dir / "last.pt", {**payload, "buffer": name})
    for stale in buffer_dirs(run_dir):
        if stale.name != name:
            shutil.rmtree(stale, ignore_errors=True)
    return last


def buffer_dir(run_dir: str | os.PathLike, checkpoint: dict[str, Any]) -> Path | None:
    """The replay buffer directory that ``checkpoint`` (read from ``run_dir/last.pt``) resumes with.

    ``None`` when it kept none, or when that directory is gone. Checkpoints written before
    buffer directories were named resume with ``buffer/``.
    """
    name = checkpoint.get("buffer", "buffer")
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
    ``winner.pt``, ``last.pt`` with its buffer directories, the cached evaluations and
    ``overrides.yaml`` (the caller writes the new run's).

    Args:
        run_dir: the run's directory.
        continuing: whether the starting run resumes the one whose ``last.pt`` is there.
    """
    run_dir = Path(run_dir)
    names = ("summary.json",) if continuing else ("summary.json", "winner.pt", "last.pt", "eval.json",
                                                  "eval_winning.json", OVERRIDES_FILE)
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
        return "kept no replay buffer (written by an older version?); it cannot continue under a larger budget"
    return None


def hydra_override(key: str, value: str | Path) -> str:
    """``key=value`` for Hydra's override parser, with ``value`` read back as this very string.

    A value Hydra reads back unchanged stays bare; any other (a sweep's job dir holds ``=`` and
    ``,``; ``10`` or ``null`` would come back as a number or ``None``) is double-quoted, escaped as
    Hydra's grammar wants: a ``"`` and the backslashes before it or at the end of the value, and
    ``${`` (which Hydra would interpolate).

    Example:
        >>> print(hydra_override("resume", "runs/seed0"), hydra_override("resume", "sweep/0_env=cartpole,seed=0"))
        resume=runs/seed0 resume="sweep/0_env=cartpole,seed=0"
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    text = str(value)
    bare = f"{key}={text}"
    try:
        if re.fullmatch(r"[A-Za-z0-9_/.-]+", text) and OverridesParser.create().parse_override(bare).value() == text:
            return bare
    except HydraException:
        pass
    # the backslashes before a '"', a '${' or the end are doubled, and the '"' or '${' escaped
    escaped = re.sub(r'(\\*)("|\$\{|\Z)', lambda m: m.group(1) * 2 + ("\\" + m.group(2) if m.group(2) else ""), text)
    return f'{key}="{escaped}"'


def resume_override(run_dir: str | Path) -> str:
    """``resume=<run_dir>`` as one shell argument that Hydra reads back as ``run_dir``.

    The Hydra quoting is :func:`hydra_override`'s; the shell quotes (single ones) keep ``$`` and spaces.

    Example:
        >>> print(resume_override("runs/seed0"), resume_override("sweep/0_env=cartpole,seed=0"))
        resume=runs/seed0 'resume="sweep/0_env=cartpole,seed=0"'
    """
    return shlex.quote(hydra_override("resume", run_dir))
