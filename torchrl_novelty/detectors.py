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
from torchrl.modules import MLP

from torchrl_novelty.checks import check_layer_sizes, check_positive_int
from torchrl_novelty.statistics import FixedDtypeRunningMeanStd

__all__ = ["NoveltyDetector", "AutoEncoder", "RandomNetworkDistillation", "SimHashCounts", "NormalizedObservations"]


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

    def _input(self, obs: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """The checked observations in the dtype of ``weight`` (float64 or integer observations)."""
        self._check_features(obs)
        return obs.to(weight.dtype)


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
        check_positive_int("n_features", n_features)
        if latent_size is None:
            latent_size = max(1, n_features // 2)
        check_positive_int("latent_size", latent_size)
        hidden = check_layer_sizes("hidden", hidden, allow_empty=True)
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
        return self.encoder(self._input(obs, self.encoder[0].weight))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the reconstruction of each observation, shape ``[*B, n_features]``."""
        return self.decoder(self.encode(obs))

    def _error(self, obs: torch.Tensor) -> torch.Tensor:
        obs = self._input(obs, self.encoder[0].weight)
        return (obs - self.decoder(self.encoder(obs))).pow(2)

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """Sum over features of the squared reconstruction error, shape ``[*B, 1]``."""
        return self._error(obs).sum(dim=-1, keepdim=True)

    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean squared reconstruction error over the batch and the features."""
        return self._error(obs).mean()


class RandomNetworkDistillation(NoveltyDetector):
    """Random network distillation (Burda et al., 2018) behind the detector interface.

    A frozen, randomly initialised *target* network embeds each observation; a
    *predictor* learns to reproduce the embedding on the states it is trained on.
    The novelty is the predictor's squared error summed over the embedding (as for
    the autoencoder, a sum: one surprising feature is not averaged away); the loss
    is its mean.

    Args:
        n_features: number of observation features.
        embedding_size: size of the target's embedding.
        hidden: hidden sizes of both networks (ELU, as the paper's networks).

    Examples:
        >>> import torch
        >>> from torchrl_novelty.detectors import RandomNetworkDistillation
        >>> rnd = RandomNetworkDistillation(4)
        >>> rnd.novelty(torch.randn(8, 4)).shape
        torch.Size([8, 1])
        >>> any(p.requires_grad for p in rnd.target.parameters())
        False
    """

    def __init__(self, n_features: int, embedding_size: int = 32, hidden: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        check_positive_int("n_features", n_features)
        check_positive_int("embedding_size", embedding_size)
        hidden = check_layer_sizes("hidden", hidden, allow_empty=True)
        self.n_features = n_features
        self.target = MLP(in_features=n_features, out_features=embedding_size, num_cells=list(hidden),
                          activation_class=nn.ELU).requires_grad_(False)
        self.predictor = MLP(in_features=n_features, out_features=embedding_size, num_cells=list(hidden),
                             activation_class=nn.ELU)

    def _error(self, obs: torch.Tensor) -> torch.Tensor:
        obs = self._input(obs, self.predictor[0].weight)
        with torch.no_grad():
            target = self.target(obs)
        return (self.predictor(obs) - target).pow(2)

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """Summed squared prediction error of the target embedding, shape ``[*B, 1]``."""
        return self._error(obs).sum(dim=-1, keepdim=True)

    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean squared prediction error on the batch."""
        return self._error(obs).mean()


class SimHashCounts(NoveltyDetector):
    """Count-based novelty on SimHash codes (Tang et al., 2017): ``1 / sqrt(n(code) + 1)``.

    An observation's code is the sign pattern of ``A @ obs`` for a fixed Gaussian
    projection ``A`` (``n_bits`` rows), i.e. one of ``2**n_bits`` cells; the
    detector counts how often each cell was seen. It learns by counting, not by
    gradient: :meth:`loss` adds the batch to the counts and returns a constant
    zero, so the training loop that trains the other detectors drives this one
    too (it has no parameters, so there is no optimizer step).

    Args:
        n_features: number of observation features.
        n_bits: bits of the hash (the table has ``2**n_bits`` counters).
        seed: seed of the projection (fixed, saved in ``state_dict``).

    Examples:
        >>> import torch
        >>> from torchrl_novelty.detectors import SimHashCounts
        >>> counts = SimHashCounts(2, n_bits=8)
        >>> obs = torch.tensor([[0.5, -1.0]])
        >>> counts.novelty(obs).item()
        1.0
        >>> _ = counts.loss(obs.expand(3, 2))
        >>> counts.novelty(obs).item()
        0.5
    """

    def __init__(self, n_features: int, n_bits: int = 16, seed: int = 0) -> None:
        super().__init__()
        check_positive_int("n_features", n_features)
        if not isinstance(n_bits, int) or isinstance(n_bits, bool) or not 1 <= n_bits <= 24:
            raise ValueError(f"n_bits must be an integer in [1, 24]; got {n_bits!r}")
        self.n_features = n_features
        generator = torch.Generator().manual_seed(seed)
        self.register_buffer("projection", torch.randn(n_bits, n_features, generator=generator))
        self.register_buffer("powers", 2 ** torch.arange(n_bits))
        self.register_buffer("counts", torch.zeros(2**n_bits, dtype=torch.int64))

    def code(self, obs: torch.Tensor) -> torch.Tensor:
        """The hash cell of each observation, shape ``[*B]``."""
        self._check_features(obs)
        bits = (obs.to(self.projection.dtype) @ self.projection.T) > 0
        return (bits.long() * self.powers).sum(dim=-1)

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """``1 / sqrt(count + 1)`` of each observation's cell, shape ``[*B, 1]``."""
        dtype = obs.dtype if obs.is_floating_point() else self.projection.dtype
        return (self.counts[self.code(obs)].to(dtype) + 1).rsqrt().unsqueeze(-1)

    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Counts the batch's cells; returns a zero (there is nothing to differentiate)."""
        cells = self.code(obs).reshape(-1)
        self.counts.index_add_(0, cells, torch.ones_like(cells))
        return torch.zeros((), device=obs.device)


class NormalizedObservations(NoveltyDetector):
    """Standardises observations with running statistics before another detector.

    Raw MountainCar velocity spans 0.14 while its position spans 1.8, so a
    squared error is dominated by position; standardising first gives every
    sensor the same weight. The statistics (TorchRL's ``RunningMeanStd``, float32 through a cast) are
    updated with the batches the detector is trained on (:meth:`loss`), so
    scoring never moves them.

    Args:
        detector: the detector to feed standardised observations.
        clip: standardised values are clipped to ``[-clip, clip]``.

    Examples:
        >>> import torch
        >>> from torchrl_novelty.detectors import AutoEncoder, NormalizedObservations
        >>> detector = NormalizedObservations(AutoEncoder(2))
        >>> _ = detector.loss(torch.tensor([[0.0, 0.0], [2.0, 0.2]]))
        >>> detector.stats.mean.tolist()
        [1.0, 0.10000000149011612]
    """

    def __init__(self, detector: NoveltyDetector, clip: float = 5.0) -> None:
        super().__init__()
        if not clip > 0:
            raise ValueError(f"clip must be > 0; got {clip!r}")
        self.detector = detector
        self.n_features = detector.n_features
        self.clip = float(clip)
        # float32, TorchRL's own dtype, which its runs used; a cast of the detector leaves it float32
        self.stats = FixedDtypeRunningMeanStd(shape=(detector.n_features,), dtype=torch.float32)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """Standardised, clipped observations (identity scale until some data is seen), in the dtype of
        floating ones (the statistics' float32 for integer ones)."""
        self._check_features(obs)
        if self.stats.count == 0:
            return obs if obs.is_floating_point() else obs.to(self.stats.mean.dtype)
        normalized = self.stats.normalize(obs).clamp(-self.clip, self.clip)
        return normalized.to(obs.dtype) if obs.is_floating_point() else normalized

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """The wrapped detector's latent code of the standardised observation."""
        return self.detector.encode(self.normalize(obs))

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        return self.detector.novelty(self.normalize(obs))

    def loss(self, obs: torch.Tensor) -> torch.Tensor:
        self._check_features(obs)  # before the update: a rejected batch must not move the statistics
        if obs.numel():
            self.stats.update(obs.detach().reshape(-1, self.n_features))
        return self.detector.loss(self.normalize(obs))
