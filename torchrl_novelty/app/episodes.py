"""Episodes read back from the replay buffer the training loop fills.

The loop writes every frame once, in order, into a ring buffer, so frame ``k`` (counted
from 0 over the whole run) sits at position ``k % capacity`` while the buffer still holds
it. An episode that ended at frame ``frames_end`` after ``length`` frames is then the
positions of frames ``frames_end - length`` to ``frames_end - 1``: no episode ids need to
be stored beside the frames.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(4))
    >>> _ = buffer.extend(TensorDict({"observation": torch.arange(6.0).unsqueeze(-1)}, batch_size=[6]))
    >>> episode_positions(buffer, frames_end=6, length=3)
    tensor([3, 0, 1])
    >>> episode_observations(buffer, frames_end=6, length=3).squeeze(-1)
    tensor([3., 4., 5.])
"""

from __future__ import annotations

import torch
from tensordict import NestedKey
from torchrl.data import ReplayBuffer

__all__ = ["check_one_write_per_frame", "episode_observations", "episode_positions", "winning_and_other_states"]


def check_one_write_per_frame(buffer: ReplayBuffer, frames: int) -> None:
    """Raises a ``RuntimeError`` unless ``buffer`` was written once per frame of the ``frames`` collected.

    The lookups here hold only then; a buffer extended elsewhere (or twice for one batch) would give
    another episode's frames without any error.
    """
    written = buffer.write_count
    if written != frames:
        raise RuntimeError(
            f"the replay buffer counts {written} writes after {frames} frames; episode states are read "
            "as frame k at position k % capacity, so each frame must be written once, in order"
        )


def episode_positions(buffer: ReplayBuffer, frames_end: int, length: int) -> torch.Tensor:
    """Where the last ``length`` frames before ``frames_end`` sit in ``buffer`` (frame k at k % capacity).

    Args:
        buffer: the ring buffer every frame was written to, once, in order.
        frames_end: the number of frames written when the episode ended (its last frame is ``frames_end - 1``).
        length: how many frames to go back, at most the buffer's capacity.

    Returns:
        The storage positions of those frames, oldest first.
    """
    capacity = buffer.storage.max_size
    if not 0 <= length <= min(capacity, frames_end):
        raise ValueError(f"length must be in [0, min(capacity={capacity}, frames_end={frames_end})]; got {length}")
    return torch.arange(frames_end - length, frames_end) % capacity


def episode_observations(
    buffer: ReplayBuffer, frames_end: int, length: int, key: NestedKey = "observation"
) -> torch.Tensor:
    """The ``key`` entries of an episode's frames that ``buffer`` still holds (its last ``capacity`` when longer).

    Args:
        buffer: the ring buffer every frame was written to, once, in order.
        frames_end: the number of frames written when the episode ended.
        length: the episode's length in frames.
        key: what to read of each frame, e.g. ``("next", "observation")`` for the states it reached.

    Returns:
        A tensor of ``min(length, capacity)`` rows, oldest first.
    """
    positions = episode_positions(buffer, frames_end, min(length, buffer.storage.max_size))
    return buffer.storage[positions][key]


def winning_and_other_states(
    buffer: ReplayBuffer, frames_end: int, length: int, seed: int, n_other: int = 2000
) -> dict[str, torch.Tensor]:
    """An episode's observations and a seeded sample of those seen before it, for latent-space plots.

    Only what ``buffer`` still holds: the episode's last ``capacity`` states when it is longer than the
    buffer, and earlier states from the frames not yet overwritten.

    Args:
        buffer: the ring buffer every frame was written to, once, in order.
        frames_end: the number of frames written when the episode ended.
        length: the episode's length in frames.
        seed: seeds the sample of earlier states (the same run draws the same states).
        n_other: at most this many earlier states.

    Returns:
        ``{"winning": [min(length, capacity), *obs], "other": [n, *obs]}`` with ``n <= n_other``.
    """
    capacity = buffer.storage.max_size
    length = min(length, capacity)
    winning = episode_positions(buffer, frames_end, length)
    first_kept = max(0, frames_end - capacity)
    n_before = frames_end - length - first_kept
    generator = torch.Generator().manual_seed(seed)
    other = (first_kept + torch.randperm(n_before, generator=generator)[:n_other]) % capacity
    observations = buffer.storage[torch.cat([winning, other])]["observation"]
    return {"winning": observations[:length].clone(), "other": observations[length:].clone()}
