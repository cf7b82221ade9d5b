"""Checkpoint files: written atomically, read back with ``torch.load(weights_only=True)``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

__all__ = ["CheckpointError", "FORMAT", "save_checkpoint", "load_checkpoint", "find_checkpoint"]

#: Tag stored in every checkpoint this package writes.
FORMAT = "torchrl_novelty.checkpoint/1"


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
