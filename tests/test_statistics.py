"""Float64RunningMeanStd: TorchRL's running statistics, kept float64 through a cast of their holder."""

import pytest
import torch
from torch import nn
from torchrl.envs.transforms.rnd import RunningMeanStd

from torchrl_novelty.statistics import Float64RunningMeanStd


@pytest.mark.parametrize("cast, dtype", [(lambda m: m.to(torch.bfloat16), torch.bfloat16),
                                         (lambda m: m.half(), torch.float16), (lambda m: m.float(), torch.float32)])
def test_a_cast_of_the_holder_leaves_the_statistics_float64(cast, dtype):
    holder = nn.Module()
    holder.linear, holder.stats = nn.Linear(2, 2).double(), Float64RunningMeanStd(shape=(2,))
    cast(holder)
    assert holder.linear.weight.dtype == dtype
    assert {t.dtype for t in holder.stats.buffers()} == {torch.float64}


def test_the_statistics_are_torchrls_from_a_count_of_zero():
    torch.manual_seed(0)
    ours, reference = Float64RunningMeanStd(shape=(3,)), RunningMeanStd(shape=(3,), epsilon=0.0).double()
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
    stats = Float64RunningMeanStd(shape=(2,))
    stats.load_state_dict(saved.state_dict())
    assert stats.mean.dtype == torch.float64 and stats.mean.tolist() == [1.0, 2.0] and stats.count.item() == 2
