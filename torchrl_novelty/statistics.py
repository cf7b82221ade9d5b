"""Running statistics that stay float64 when the module holding them is cast."""

from __future__ import annotations

import torch
from torchrl.envs.transforms.rnd import RunningMeanStd

__all__ = ["Float64RunningMeanStd"]


class Float64RunningMeanStd(RunningMeanStd):
    """TorchRL's :class:`~torchrl.envs.transforms.rnd.RunningMeanStd` in float64, from a count of 0.

    A cast of the module that holds it (``.to(torch.bfloat16)``, ``.half()``, ``.double()``) leaves
    it in float64 and only moves it to the new device: in bfloat16 the count would stop growing at
    256 (or, counting whole batches, soon after) and the mean would drift.

    Args:
        shape: the shape of one sample's statistics, ``()`` for scalars.

    Examples:
        >>> import torch
        >>> from torchrl_novelty.statistics import Float64RunningMeanStd
        >>> holder = torch.nn.Module()
        >>> holder.stats = Float64RunningMeanStd()
        >>> _ = holder.to(torch.bfloat16)
        >>> holder.stats.update(torch.arange(512.0))
        >>> holder.stats.count.item(), holder.stats.count.dtype
        (512.0, torch.float64)
    """

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        super().__init__(shape=shape, epsilon=0.0)
        super()._apply(lambda tensor: tensor.double())

    def _apply(self, fn, recurse: bool = True) -> Float64RunningMeanStd:
        device = fn(torch.zeros((), dtype=torch.float64, device=self.mean.device)).device
        return super()._apply(lambda tensor: tensor.to(device), recurse)
