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
    follow the loss through a later ``.to(device)`` or cast, as ``SoftUpdate`` does, and
    through a ``load_state_dict(assign=True)``, which ``SoftUpdate`` does not (it goes on
    updating the tensors the loss no longer holds; so does any optimizer built before it).
    Building it copies the online parameters into the target, as ``SoftUpdate`` does: build
    it before loading a checkpoint's target parameters, not after.

    Args:
        loss_module: a loss with target parameters (e.g. :class:`~torchrl_novelty.objectives.NoveltyDQNLoss`).
        tau: the Polyak weight of the source.

    Examples:
        >>> import torch
        >>> from torchrl.data import Categorical
        >>> from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
        >>> from torchrl_novelty.objectives import NoveltyDQNLoss
        >>> from torchrl_novelty.target_updates import ForeachSoftUpdate
        >>> loss = NoveltyDQNLoss(DuelingQValueActor(DuelingQNetwork(4, 2), Categorical(2)), "intrinsic")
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
        if not 0 <= tau <= 1:  # SoftUpdate's own message names its eps = 1 - tau
            raise ValueError(f"tau must be between 0 and 1; got {tau!r}")
        super().__init__(loss_module, tau=tau)
        # SoftUpdate's choice at construction, the keys its target view keeps: the targets of trained
        # parameters (not buffers such as BatchNorm's integer count), each a tensor of its own
        self._target_keys = [key if isinstance(key, tuple) else (key,) for key in self._targets.keys(True, True)]
        self._source_keys = [(key[0][len("target_"):], *key[1:]) for key in self._target_keys]
        self._bind()

    def _bind(self) -> None:
        """Takes the loss's source and target leaves as they are now."""
        self._sources = self._targets = None  # SoftUpdate's cached views, rebuilt from the loss on next use
        # The leaves themselves, not their .data: a later loss.to(...) or cast swaps the leaves' data in place.
        self._source_leaves = [self._sources.get(key) for key in self._source_keys]
        self._target_leaves = [self._targets.get(key) for key in self._target_keys]
        self._probe = self._source_keys[0]

    def _rebound(self) -> bool:
        """Whether the loss holds new leaves (``load_state_dict(assign=True)`` replaces every one)."""
        name, *rest = self._probe
        return (getattr(self.loss_module, name).get(tuple(rest)) is not self._source_leaves[0]
                or getattr(self.loss_module, "target_" + name).get(tuple(rest)) is not self._target_leaves[0])

    @torch.no_grad()
    def step(self) -> None:
        """Moves every target parameter ``tau`` of the way to its source."""
        if self._rebound():
            self._bind()
        torch._foreach_lerp_(self._target_leaves, self._source_leaves, 1 - self.eps)  # SoftUpdate's weight
