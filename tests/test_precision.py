"""torchrl_novelty/precision.py: bf16 matmuls in the large layers, on batches only."""

import copy

import pytest
import torch
from torch import nn

from conftest import make_config
from torchrl_novelty.app.builders import build
from torchrl_novelty.modules import DuelingQNetwork
from torchrl_novelty.precision import MIN_ROWS, BF16Linear, bf16_large_linears


def _network() -> DuelingQNetwork:
    torch.manual_seed(0)
    return DuelingQNetwork(2, 3)


def test_only_the_large_layers_are_swapped_and_the_state_dict_is_unchanged():
    network = _network()
    keys = list(network.state_dict())
    assert bf16_large_linears(network) == 1
    swapped = [name for name, layer in network.named_modules() if isinstance(layer, BF16Linear)]
    assert swapped == ["trunk.2"]  # 512x256; the 2x512 input layer and the heads stay fp32
    assert list(network.state_dict()) == keys
    assert isinstance(copy.deepcopy(network).trunk[2], BF16Linear)


def test_a_batch_runs_in_bf16_and_a_single_observation_in_fp32():
    fp32, bf16 = _network(), _network()
    bf16_large_linears(bf16)
    batch = torch.randn(MIN_ROWS, 2)
    q_fp32, q_bf16 = fp32(batch), bf16(batch)
    assert q_bf16.dtype == torch.float32 and not torch.equal(q_fp32, q_bf16)
    torch.testing.assert_close(q_bf16, q_fp32, atol=1e-3, rtol=2e-2)
    assert torch.equal(bf16(batch[:1]), fp32(batch[:1]))  # acting: bit-identical to fp32


def test_a_network_cast_to_float64_runs_its_batches_in_float64():
    # a loss cast to float64 casts its networks: the swapped layer returned fp32 to the float64 next one
    float64, swapped = _network().double(), _network()
    bf16_large_linears(swapped)
    swapped.double()
    batch = torch.randn(MIN_ROWS, 2, dtype=torch.float64)
    assert torch.equal(swapped(batch), float64(batch))


def test_gradients_reach_every_parameter_in_fp32():
    network = _network()
    bf16_large_linears(network)
    network(torch.randn(256, 2)).sum().backward()
    assert all(p.grad is not None and p.grad.dtype == torch.float32 and p.grad.abs().sum() > 0
               for p in network.trunk.parameters())


@pytest.mark.parametrize("min_weights", [0, 1.5, "many", True])
def test_bad_thresholds_are_refused(min_weights):
    with pytest.raises(ValueError, match=f"min_weights must be an integer >= 1; got {min_weights!r}"):
        bf16_large_linears(nn.Linear(2, 2), min_weights=min_weights)


def test_the_builder_swaps_the_online_network_and_its_target_copy():
    parts = build(make_config("env=mountaincar", "perf.precision=bf16_large", "logger.progress=false"))
    assert isinstance(parts.actor.q_network.module.trunk[2], BF16Linear)
    assert isinstance(parts.dqn_loss.target_value_network.module.trunk[2], BF16Linear)
    plain = build(make_config("env=mountaincar", "logger.progress=false"))
    assert not any(isinstance(m, BF16Linear) for m in plain.dqn_loss.modules())
