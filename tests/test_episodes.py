"""Episodes read back from the ring buffer: frame k at position k % capacity."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_novelty.app.episodes import (check_one_write_per_frame, episode_observations, episode_positions,
                                      winning_and_other_states)


def _buffer(capacity: int, frames: int) -> TensorDictReplayBuffer:
    """A buffer whose frame k holds observation [k, -k] and next observation [k + 1, -k - 1]."""
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity))
    k = torch.arange(float(frames)).unsqueeze(-1)
    buffer.extend(TensorDict({"observation": torch.cat([k, -k], -1),
                              "next": {"observation": torch.cat([k + 1, -k - 1], -1)}}, batch_size=[frames]))
    return buffer


def test_an_episode_that_wrapped_around_is_read_oldest_first():
    buffer = _buffer(capacity=8, frames=12)
    assert episode_positions(buffer, frames_end=12, length=5).tolist() == [7, 0, 1, 2, 3]
    assert episode_observations(buffer, 12, 5)[:, 0].tolist() == [7, 8, 9, 10, 11]
    assert episode_observations(buffer, 12, 5, ("next", "observation"))[:, 0].tolist() == [8, 9, 10, 11, 12]


def test_an_episode_longer_than_the_buffer_gives_the_frames_still_held():
    buffer = _buffer(capacity=8, frames=20)
    assert episode_observations(buffer, frames_end=20, length=15)[:, 0].tolist() == list(range(12, 20))


def test_positions_refuse_more_frames_than_were_written_or_held():
    buffer = _buffer(capacity=8, frames=5)
    with pytest.raises(ValueError, match=r"length must be in \[0, min\(capacity=8, frames_end=5\)\]; got 6"):
        episode_positions(buffer, frames_end=5, length=6)
    with pytest.raises(ValueError, match="got 9"):
        episode_positions(_buffer(8, 20), frames_end=20, length=9)


def test_other_states_come_from_before_the_episode_and_still_in_the_buffer():
    buffer = _buffer(capacity=16, frames=40)  # frames 24-39 held
    states = winning_and_other_states(buffer, frames_end=40, length=6, seed=0)
    assert states["winning"][:, 0].tolist() == list(range(34, 40))
    other = states["other"][:, 0].tolist()
    assert sorted(other) == list(range(24, 34))  # every held frame before the episode, each once
    assert torch.equal(states["other"][:, 1], -states["other"][:, 0])  # whole rows, not mixed frames


def test_other_states_are_a_seeded_sample_of_at_most_n_other():
    buffer = _buffer(capacity=64, frames=64)
    first = winning_and_other_states(buffer, frames_end=64, length=4, seed=3, n_other=10)
    again = winning_and_other_states(buffer, frames_end=64, length=4, seed=3, n_other=10)
    other_seed = winning_and_other_states(buffer, frames_end=64, length=4, seed=4, n_other=10)
    assert first["other"].shape == (10, 2) and set(first["other"][:, 0].tolist()) <= set(range(60))
    assert torch.equal(first["other"], again["other"]) and not torch.equal(first["other"], other_seed["other"])


def test_an_episode_filling_the_buffer_leaves_no_other_states():
    states = winning_and_other_states(_buffer(capacity=8, frames=30), frames_end=30, length=12, seed=0)
    assert states["winning"][:, 0].tolist() == list(range(22, 30)) and states["other"].shape == (0, 2)


def test_a_buffer_not_written_once_per_frame_is_refused():
    buffer = _buffer(capacity=8, frames=10)
    check_one_write_per_frame(buffer, 10)
    with pytest.raises(RuntimeError, match="counts 10 writes after 9 frames"):
        check_one_write_per_frame(buffer, 9)
