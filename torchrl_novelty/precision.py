"""bfloat16 matmuls where they pay: the large linear layers, on batches (``perf.precision=bf16_large``).

On a CPU with AMX a bf16 256x512x256 matmul runs about 5x faster than fp32, but
casting the operands costs about 0.4 ns per element: an autocast of whole
networks (``perf.precision=bf16``) casts every activation, and bf16 matmuls with
a small inner dimension (an observation of 2 to 8 numbers) are slower than fp32.
So only layers with many weights (the paper's 512x256 trunk layer) run in bf16,
and only on batches: below about 64 rows the weight's cast costs more than the
matmul saves (measured on the machine of ``benchmarks/results/throughput_knobs.md``).
Inputs, outputs, parameters and gradients stay fp32.
"""

from __future__ import annotations

import torch
from torch import nn

from torchrl_novelty.checks import check_positive_int

__all__ = ["BF16Linear", "bf16_large_linears"]

#: Layers with fewer weights stay fp32 (the autoencoder's, the heads, the input layer).
MIN_WEIGHTS = 65_536
#: Smaller batches (acting on one observation) stay fp32.
MIN_ROWS = 128


class BF16Linear(nn.Linear):
    """An ``nn.Linear`` whose matmul runs in bfloat16 on batches of at least ``MIN_ROWS`` rows.

    Same parameters and ``state_dict`` as ``nn.Linear``; the output is fp32. A layer cast to
    another dtype (a loss cast to float64) runs as ``nn.Linear`` does, in that dtype.
    Made by :func:`bf16_large_linears`, which swaps the class of existing layers.

    Examples:
        >>> import torch
        >>> from torch import nn
        >>> from torchrl_novelty.precision import BF16Linear
        >>> _ = torch.manual_seed(0)
        >>> layer = nn.Linear(512, 256)
        >>> layer.__class__ = BF16Linear
        >>> x = torch.randn(256, 512)
        >>> fp32 = nn.functional.linear(x, layer.weight, layer.bias)
        >>> layer(x).dtype  # a large batch runs in bfloat16 and comes back as fp32
        torch.float32
        >>> torch.allclose(layer(x), fp32, atol=1e-5), torch.allclose(layer(x[:1]), fp32[:1], atol=1e-5)
        (False, True)
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[:-1].numel() < MIN_ROWS or self.weight.dtype != torch.float32:
            return super().forward(x)
        with torch.autocast(x.device.type, dtype=torch.bfloat16):
            return super().forward(x).float()


def bf16_large_linears(module: nn.Module, min_weights: int = MIN_WEIGHTS) -> int:
    """Makes each ``nn.Linear`` of ``module`` with at least ``min_weights`` weights a :class:`BF16Linear`.

    In place: the same parameters, ``state_dict`` keys and submodule tree; a
    deepcopy keeps the swap. Apply it before anything copies the network (the
    DQN loss copies it as its target).

    Args:
        module: the network.
        min_weights: the smallest weight matrix (``in_features * out_features``) to run in bf16.

    Returns:
        how many layers were swapped.

    Examples:
        >>> from torchrl_novelty.modules import DuelingQNetwork
        >>> from torchrl_novelty.precision import bf16_large_linears
        >>> bf16_large_linears(DuelingQNetwork(2, 3))  # the 512x256 trunk layer
        1
    """
    check_positive_int("min_weights", min_weights)
    swapped = 0
    for layer in module.modules():
        if type(layer) is nn.Linear and layer.weight.numel() >= min_weights:
            layer.__class__ = BF16Linear
            swapped += 1
    return swapped
