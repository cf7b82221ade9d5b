"""Running statistics that keep their dtype when the module holding them is cast."""

from __future__ import annotations

import torch
from torchrl.envs.transforms.rnd import RunningMeanStd

__all__ = ["FixedDtypeRunningMeanStd"]


class FixedDtypeRunningMeanStd(RunningMeanStd):
    """TorchRL's :class:`~torchrl.envs.transforms.rnd.RunningMeanStd` from a count of 0, in a dtype of its own.

    A cast of the module that holds it (``.to(torch.bfloat16)``, ``.half()``, ``.double()``) only
    moves it to the new device: in bfloat16 the count would stop growing at 256 (or, counting whole
    batches, soon after) and the mean would drift. Anything else (``.to(device)``,
    ``share_memory()``) reaches it as it reaches any module. ``dtype`` is the dtype of the running
    mean, variance and count, which accumulate across batches; each batch's own mean and variance
    are computed in float32, as TorchRL's ``update`` casts the batch to float32 first.

    Args:
        shape: the shape of one sample's statistics, ``()`` for scalars.
        dtype: the statistics' dtype. Default float64; TorchRL's own is float32.

    Examples:
        >>> import torch
        >>> from torchrl_novelty.statistics import FixedDtypeRunningMeanStd
        >>> holder = torch.nn.Module()
        >>> holder.stats = FixedDtypeRunningMeanStd()
        >>> _ = holder.to(torch.bfloat16)
        >>> holder.stats.update(torch.arange(512.0))
        >>> holder.stats.count.item(), holder.stats.count.dtype
        (512.0, torch.float64)
    """

    def __init__(self, shape: tuple[int, ...] = (), dtype: torch.dtype = torch.float64) -> None:
        super().__init__(shape=shape, epsilon=0.0)
        super()._apply(lambda tensor: tensor.to(dtype))

    def _apply(self, fn, recurse: bool = True) -> FixedDtypeRunningMeanStd:
        moved = fn(torch.zeros((), dtype=self.mean.dtype, device=self.mean.device))
        if moved.dtype != self.mean.dtype:  # a cast: follow only its device
            return super()._apply(lambda tensor: tensor.to(moved.device), recurse)
        return super()._apply(fn, recurse)
