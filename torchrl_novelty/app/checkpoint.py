"""Checkpoint files: written atomically, read back with ``torch.load(weights_only=True)``."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

__all__ = ["CheckpointError", "FORMAT", "Progress", "load_checkpoint", "save_checkpoint"]

#: Tag stored in every checkpoint this package writes; bumped when the payload changes.
FORMAT = "torchrl_novelty.checkpoint/2"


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
    #: the first training episode above the threshold (the paper's success): its index, last frame and score
    first_win_episode: int | None = None
    first_win_frames: int | None = None
    winning_score: float | None = None


class CheckpointError(ValueError):
    """A file is not a readable torchrl_novelty checkpoint."""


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
    found = payload.get("format") if isinstance(payload, dict) else None
    if isinstance(found, str) and found.startswith("torchrl_novelty") and found != FORMAT:
        raise CheckpointError(f"{path} was written by another version of torchrl_novelty (format {found!r}, "
                              f"this one reads {FORMAT!r}): train the run again with this version")
    if found != FORMAT:
        raise CheckpointError(f"{path} is not a torchrl_novelty checkpoint (expected format {FORMAT!r})")
    return payload
