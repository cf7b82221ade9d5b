"""FixedDtypeRunningMeanStd: TorchRL's running statistics, in their own dtype through a cast of their holder."""

import pytest
import torch
from torch import nn
from torchrl.envs.transforms.rnd import RunningMeanStd

from torchrl_novelty.statistics import FixedDtypeRunningMeanStd


@pytest.mark.parametrize("stats_dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("cast, dtype", [(lambda m: m.to(torch.bfloat16), torch.bfloat16),
                                         (lambda m: m.half(), torch.float16), (lambda m: m.double(), torch.float64)])
def test_a_cast_of_the_holder_leaves_the_statistics_in_their_dtype(cast, dtype, stats_dtype):
    holder = nn.Module()
    holder.linear, holder.stats = nn.Linear(2, 2), FixedDtypeRunningMeanStd(shape=(2,), dtype=stats_dtype)
    cast(holder)
    assert holder.linear.weight.dtype == dtype
    assert {t.dtype for t in holder.stats.buffers()} == {stats_dtype}


def test_what_is_not_a_cast_reaches_the_statistics():
    holder = nn.Module()
    holder.stats = FixedDtypeRunningMeanStd(shape=(2,))
    holder.share_memory()
    assert all(t.is_shared() for t in holder.stats.buffers())


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_statistics_are_torchrls_from_a_count_of_zero(dtype):
    torch.manual_seed(0)
    ours = FixedDtypeRunningMeanStd(shape=(3,), dtype=dtype)
    reference = RunningMeanStd(shape=(3,), epsilon=0.0).to(dtype)
    assert ours.count.item() == 0
    for batch in torch.randn(5, 16, 3):
        ours.update(batch)
        reference.update(batch)
    for name in ("mean", "var", "count"):
        torch.testing.assert_close(getattr(ours, name), getattr(reference, name), rtol=0, atol=0)


def test_a_float32_state_dict_of_torchrls_statistics_loads():
    # checkpoints saved before the statistics were this class
    saved = RunningMeanStd(shape=(2,), epsilon=0.0)
    saved.update(torch.tensor([[0.0, 1.0], [2.0, 3.0]]))
    stats = FixedDtypeRunningMeanStd(shape=(2,))
    stats.load_state_dict(saved.state_dict())
    assert stats.mean.dtype == torch.float64 and stats.mean.tolist() == [1.0, 2.0] and stats.count.item() == 2
