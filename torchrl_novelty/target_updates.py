"""Target-network updates: TorchRL's soft (Polyak) update in one fused call per step."""

from __future__ import annotations

import torch
from torchrl.objectives import LossModule, SoftUpdate

__all__ = ["ForeachSoftUpdate"]


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's :class:`~torchrl.objectives.SoftUpdate` done in one fused call per step.

    Same rule, ``target <- target + tau * (source - target)`` for every target
    parameter, the same state and the same checks at construction. ``SoftUpdate``
    walks its parameter tensordicts in Python at every step; with one step per env
    frame that costs several times the arithmetic. This one keeps flat lists of
    the source and target tensors and calls ``torch._foreach_lerp_`` once; they
    follow the loss through a later ``.to(device)`` or cast, as ``SoftUpdate`` does.

    Args:
        loss_module: a loss with target parameters (e.g. :class:`~torchrl_novelty.objectives.DualRewardDQNLoss`).
        tau: the Polyak weight of the source.

    Examples:
        >>> import torch
        >>> from torchrl.data import Categorical
        >>> from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
        >>> from torchrl_novelty.objectives import DualRewardDQNLoss
        >>> from torchrl_novelty.target_updates import ForeachSoftUpdate
        >>> loss = DualRewardDQNLoss(DuelingQValueActor(DuelingQNetwork(4, 2), Categorical(2)), "intrinsic")
        >>> updater = ForeachSoftUpdate(loss, tau=0.5)
        >>> with torch.no_grad():
        ...     _ = loss.value_network_params.apply(lambda p: p.add_(1.0))
        >>> updater.step()
        >>> source = loss.value_network_params["module", "trunk", "0", "bias"]
        >>> target = loss.target_value_network_params["module", "trunk", "0", "bias"]
        >>> torch.allclose(target, source - 0.5)
        True
    """

    def __init__(self, loss_module: LossModule, *, tau: float) -> None:
        super().__init__(loss_module, tau=tau)
        keys = list(self._sources.keys(True, True))
        # The leaves themselves, not their .data: a later loss.to(...) or cast swaps the leaves' data in place.
        self._source_leaves = [self._sources.get(key) for key in keys]
        self._target_leaves = [self._targets.get(("target_" + key[0], *key[1:])) for key in keys]

    @torch.no_grad()
    def step(self) -> None:
        """Moves every target parameter ``tau`` of the way to its source."""
        torch._foreach_lerp_(self._target_leaves, self._source_leaves, 1 - self.eps)  # SoftUpdate's weight
