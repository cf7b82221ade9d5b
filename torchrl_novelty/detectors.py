"""Novelty detectors: modules that score how unfamiliar an observation is.

Every detector implements the same two-method interface so that
:class:`~torchrl_novelty.transforms.NoveltyReward` and
:class:`~torchrl_novelty.objectives.NoveltyLoss` work with any of them:

- ``novelty(obs) -> Tensor[..., 1]``: a non-negative score per observation,
  large for observations unlike those the detector was trained on;
- ``loss(obs) -> Tensor[]``: the scalar training loss on a batch of observations.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["NoveltyDetector", "AutoEncoder"]


class NoveltyDetector(nn.Module, abc.ABC):
    """Interface of a novelty detector.

    Subclasses implement :meth:`novelty` and :meth:`loss`. Both accept any
    leading batch shape ``[*B, n_features]``.
    """

    n_features: int

    @abc.abstractmethod
    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the novelty score of each observation, shape ``[*B, 1]``."""

    @abc.abstractmethod
    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the scalar training loss on a batch of observations."""

    def _check_features(self, obs: torch.Tensor) -> None:
        if obs.ndim == 0 or obs.shape[-1] != self.n_features:
            raise ValueError(
                f"{type(self).__name__} expects observations with {self.n_features} "
                f"features in the last dim; got shape {tuple(obs.shape)}"
            )


def _mlp(sizes: Sequence[int], activate_last: bool) -> list[nn.Module]:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if activate_last or i < len(sizes) - 2:
            layers.append(nn.ELU())
    return layers


class AutoEncoder(NoveltyDetector):
    """The paper's autoencoder novelty detector (Kubovčik et al., Sensors 2023, sec. 2.2).

    The encoder maps an observation through ``hidden`` to a linear latent code of
    ``latent_size`` units; the decoder mirrors it back to ``n_features`` linear
    outputs. Hidden layers use ELU; every linear layer is initialised orthogonally
    with gain ``sqrt(2)`` and zero bias.

    The novelty of an observation is its reconstruction error summed over
    features (paper eq. 2): averaging would hide one sensor far from its usual
    value among many typical ones. The training loss is the mean squared error
    (paper eq. 1).

    Args:
        n_features: number of observation features (last dim of the input).
        latent_size: units of the latent code. Defaults to ``max(1, n_features // 2)``
            (the paper's "LS").
        hidden: encoder hidden sizes, from the input towards the latent code;
            the decoder uses them reversed. Defaults to the paper's ``(128, 64, 32, 16)``.

    Examples:
        >>> import torch
        >>> from torchrl_novelty.detectors import AutoEncoder
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> ae = AutoEncoder(n_features=4)
        >>> ae.latent_size
        2
        >>> obs = torch.randn(8, 3, 4)
        >>> ae(obs).shape, ae.encode(obs).shape, ae.novelty(obs).shape
        (torch.Size([8, 3, 4]), torch.Size([8, 3, 2]), torch.Size([8, 3, 1]))
        >>> bool((ae.novelty(obs) >= 0).all())
        True
    """

    def __init__(
        self,
        n_features: int,
        latent_size: int | None = None,
        hidden: Sequence[int] = (128, 64, 32, 16),
    ) -> None:
        super().__init__()
        if not isinstance(n_features, int) or n_features < 1:
            raise ValueError(f"n_features must be an integer >= 1; got {n_features!r}")
        if latent_size is None:
            latent_size = max(1, n_features // 2)
        if not isinstance(latent_size, int) or latent_size < 1:
            raise ValueError(f"latent_size must be an integer >= 1; got {latent_size!r}")
        hidden = tuple(hidden)
        if any(not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"hidden sizes must be integers >= 1; got {hidden!r}")
        self.n_features = n_features
        self.latent_size = latent_size
        self.hidden = hidden
        self.encoder = nn.Sequential(
            *_mlp((n_features, *hidden), activate_last=True),
            nn.Linear(hidden[-1] if hidden else n_features, latent_size),
        )
        self.decoder = nn.Sequential(
            *_mlp((latent_size, *reversed(hidden), n_features), activate_last=False)
        )
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=math.sqrt(2.0))
                nn.init.zeros_(module.bias)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the latent code of each observation, shape ``[*B, latent_size]``."""
        self._check_features(obs)
        return self.encoder(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the reconstruction of each observation, shape ``[*B, n_features]``."""
        return self.decoder(self.encode(obs))

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """Sum over features of the squared reconstruction error, shape ``[*B, 1]``."""
        return (obs - self(obs)).pow(2).sum(dim=-1, keepdim=True)

    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean squared reconstruction error over the batch and the features."""
        return (obs - self(obs)).pow(2).mean()
