"""The agent's networks: dueling Q-values, the Q-value actor and Boltzmann exploration."""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data.tensor_specs import Categorical, Composite, OneHot, TensorSpec
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import QValueModule

from torchrl_novelty.checks import check_layer_sizes, check_positive_int

__all__ = [
    "DuelingQNetwork",
    "DuelingQValueActor",
    "BoltzmannExploration",
    "NonFiniteActionValues",
    "HEAD_KEYS",
]

#: Keys of the two heads of a dual (extrinsic + intrinsic) Q-network.
HEAD_KEYS = ("action_value_extrinsic", "action_value_intrinsic")


class NonFiniteActionValues(RuntimeError):
    """:class:`BoltzmannExploration` was given a NaN or inf action value to sample from (a diverged Q-network)."""


def _discrete_action_spec(action_spec: TensorSpec, action_key: NestedKey) -> TensorSpec:
    if isinstance(action_spec, Composite):
        action_spec = action_spec[action_key]
    if not isinstance(action_spec, (OneHot, Categorical)):
        raise TypeError(
            "action_spec must be a discrete spec (OneHot or Categorical); got "
            f"{type(action_spec).__name__}. DQN needs a Discrete gymnasium action space."
        )
    event_dims = 1 if isinstance(action_spec, OneHot) else 0
    while action_spec.ndim > event_dims:  # a batched env's spec: one sample's is the same at every index
        action_spec = action_spec[0]
    return action_spec


class _DuelingHead(nn.Module):
    def __init__(self, in_features: int, n_actions: int) -> None:
        super().__init__()
        self.value = nn.Linear(in_features, 1)
        self.advantage = nn.Linear(in_features, n_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        advantage = self.advantage(features)
        return self.value(features) + advantage - advantage.mean(dim=-1, keepdim=True)


class DuelingQNetwork(nn.Module):
    """Dueling Q-network (Wang et al., 2016): ``Q = V + A - mean(A)``.

    A shared ELU trunk feeds one dueling head, or two (extrinsic, intrinsic) for
    the dual-reward mode of eq. 5 in Kubovčik et al. (Sensors 2023). Trunk layers
    are initialised orthogonally with gain ``sqrt(2)``, head layers with gain
    0.01, all biases at zero (the paper's Table 2 and its authors' code).

    Args:
        n_observations: size of the observation vector.
        n_actions: number of discrete actions.
        hidden: trunk sizes. Default: the paper's ``(512, 256)``.
        num_heads: 1 returns one ``[*B, n_actions]`` tensor; 2 returns a tuple
            ``(q_extrinsic, q_intrinsic)``.

    Examples:
        >>> import torch
        >>> from torchrl_novelty.modules import DuelingQNetwork
        >>> net = DuelingQNetwork(4, 2)
        >>> net(torch.zeros(3, 4)).shape
        torch.Size([3, 2])
        >>> q_ext, q_int = DuelingQNetwork(4, 2, num_heads=2)(torch.zeros(3, 4))
        >>> q_ext.shape, q_int.shape
        (torch.Size([3, 2]), torch.Size([3, 2]))
    """

    def __init__(
        self,
        n_observations: int,
        n_actions: int,
        hidden: Sequence[int] = (512, 256),
        num_heads: int = 1,
    ) -> None:
        super().__init__()
        check_positive_int("n_observations", n_observations)
        check_positive_int("n_actions", n_actions)
        if num_heads not in (1, 2):
            raise ValueError(f"num_heads must be 1 or 2; got {num_heads!r}")
        hidden = check_layer_sizes("hidden", hidden)
        layers: list[nn.Module] = []
        for n_in, n_out in zip((n_observations, *hidden[:-1]), hidden):
            layers += [nn.Linear(n_in, n_out), nn.ELU()]
        self.trunk = nn.Sequential(*layers)
        self.heads = nn.ModuleList(_DuelingHead(hidden[-1], n_actions) for _ in range(num_heads))
        self.n_observations = n_observations
        self.n_actions = n_actions
        self.num_heads = num_heads
        for module in self.trunk.modules():
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=math.sqrt(2.0))
                nn.init.zeros_(module.bias)
        for module in self.heads.modules():
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=0.01)
                nn.init.zeros_(module.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        if obs.shape[-1:] != (self.n_observations,):
            raise ValueError(f"DuelingQNetwork expects observations of {self.n_observations} features "
                             f"(shape [*B, {self.n_observations}]); got shape {tuple(obs.shape)}")
        weight = self.trunk[0].weight
        if obs.dtype != weight.dtype:  # float64 or integer observations (torch.autocast casts on its own)
            obs = obs.to(weight.dtype)
        features = self.trunk(obs)
        if self.num_heads == 1:
            return self.heads[0](features)
        return tuple(head(features) for head in self.heads)


def check_beta(beta: float) -> float:
    """``beta`` as a float, refused unless finite and ``>= 0`` (the actor's and the loss's weight of the intrinsic part).

    Example:
        >>> check_beta(0.5)
        0.5
        >>> check_beta(float("inf"))
        Traceback (most recent call last):
        ...
        ValueError: beta must be a finite number >= 0; got inf
    """
    if not (isinstance(beta, (int, float)) and not isinstance(beta, bool) and 0 <= beta < math.inf):
        raise ValueError(f"beta must be a finite number >= 0; got {beta!r}")
    return float(beta)


class _CombineHeads(nn.Module):
    def __init__(self, beta: float) -> None:
        super().__init__()
        self.beta = beta

    def forward(self, q_extrinsic: torch.Tensor, q_intrinsic: torch.Tensor) -> torch.Tensor:
        return q_extrinsic + self.beta * q_intrinsic


class DuelingQValueActor(TensorDictSequential):
    """Greedy Q-value actor over a :class:`DuelingQNetwork`, ready for TorchRL collectors.

    Reads ``in_keys`` (default ``observation``) and writes ``action_value``,
    ``chosen_action_value`` and ``action`` (greedy; chain a
    :class:`BoltzmannExploration` after it to explore). With a two-head network
    it also writes both heads under :data:`HEAD_KEYS` and acts on
    ``action_value = Q_ext + beta * Q_int`` (eq. 5).

    Args:
        network: the Q-network.
        action_spec: the env's action spec (``OneHot`` or ``Categorical``; a
            ``Composite`` is looked up at ``action_key``; a batched env's leading
            batch dims are dropped).
        in_keys: the observation key(s) fed to the network.
        beta: weight of the intrinsic head (two-head networks only).
        action_key: where the action is written.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
        >>> actor = DuelingQValueActor(DuelingQNetwork(4, 3, num_heads=2), Categorical(3), beta=0.5)
        >>> td = actor(TensorDict(observation=torch.randn(5, 4), batch_size=[5]))
        >>> td["action"].shape, td["action_value"].shape, td["action_value_intrinsic"].shape
        (torch.Size([5]), torch.Size([5, 3]), torch.Size([5, 3]))
    """

    def __init__(
        self,
        network: DuelingQNetwork,
        action_spec: TensorSpec,
        *,
        in_keys: Sequence[NestedKey] = ("observation",),
        beta: float = 1.0,
        action_key: NestedKey = "action",
    ) -> None:
        action_spec = _discrete_action_spec(action_spec, action_key)
        n_actions = action_spec.space.n
        num_heads = getattr(network, "num_heads", 1)
        network_actions = getattr(network, "n_actions", n_actions)
        if network_actions != n_actions:
            raise ValueError(
                f"the network has {network_actions} actions, the action spec {n_actions}; "
                f"build it with n_actions={n_actions}"
            )
        check_beta(beta)
        if num_heads == 2:
            modules = [
                TensorDictModule(network, in_keys=list(in_keys), out_keys=list(HEAD_KEYS)),
                TensorDictModule(
                    _CombineHeads(beta), in_keys=list(HEAD_KEYS), out_keys=["action_value"]
                ),
            ]
        else:
            modules = [TensorDictModule(network, in_keys=list(in_keys), out_keys=["action_value"])]
        modules.append(
            QValueModule(
                action_space=None,
                spec=action_spec,
                action_value_key="action_value",
                out_keys=[action_key, "action_value", "chosen_action_value"],
            )
        )
        super().__init__(*modules)
        self.action_space = "one-hot" if isinstance(action_spec, OneHot) else "categorical"
        self.n_actions = n_actions
        self.num_heads = num_heads
        self._beta = float(beta)

    @property
    def beta(self) -> float:
        """Weight of the intrinsic head in ``action_value`` (two-head networks); settable."""
        return self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        self._beta = check_beta(value)
        if self.num_heads == 2:
            self.module[1].module.beta = self._beta

    @property
    def q_network(self) -> TensorDictModule:
        """The module writing the Q-values (both heads in dual mode): what the loss runs."""
        return self.module[0]

    def exploring(self, exploration: TensorDictModuleBase) -> TensorDictSequential:
        """This actor's Q-values with ``exploration`` choosing the action instead of the argmax.

        The greedy choice is left out, since ``exploration`` would overwrite its
        action. The modules are shared, not copied.

        Args:
            exploration: a module reading ``action_value`` and writing the action,
                such as :class:`BoltzmannExploration`.

        Returns:
            a :class:`~tensordict.nn.TensorDictSequential` for a collector.

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import Categorical
            >>> actor = DuelingQValueActor(DuelingQNetwork(4, 2), Categorical(2))
            >>> policy = actor.exploring(BoltzmannExploration(Categorical(2)))
            >>> sorted(policy(TensorDict(observation=torch.randn(3, 4), batch_size=[3])).keys())
            ['action', 'action_value', 'observation']
        """
        return TensorDictSequential(*self.module[:-1], exploration)


class BoltzmannExploration(TensorDictModuleBase):
    """Boltzmann (softmax) exploration with a linearly annealed temperature.

    Under ``ExplorationType.RANDOM`` (the collectors' default) the action is
    sampled from ``softmax(action_value / T)``; under any other exploration type
    it is the greedy ``argmax``. ``T`` starts at ``init_temperature`` and
    :meth:`step` lowers it by ``decay`` per frame down to ``min_temperature``
    (paper, Table 2: 1.0, 0.01, 1e-5). The frame count and ``T`` are buffers,
    so they are saved in ``state_dict()``.

    Args:
        action_spec: the env's action spec (``OneHot`` or ``Categorical``).
        init_temperature: initial temperature.
        min_temperature: floor of the temperature.
        decay: temperature decrement per frame.
        action_key: where the action is written.
        action_value_key: the Q-values to sample from.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl_novelty.modules import BoltzmannExploration
        >>> explore = BoltzmannExploration(Categorical(2), decay=0.1)
        >>> explore.step(5)
        >>> round(explore.temperature.item(), 4)
        0.5
        >>> td = explore(TensorDict(action_value=torch.tensor([[0.0, 10.0]]), batch_size=[1]))
        >>> td["action"]
        tensor([1])
    """

    def __init__(
        self,
        action_spec: TensorSpec,
        *,
        init_temperature: float = 1.0,
        min_temperature: float = 0.01,
        decay: float = 1e-5,
        action_key: NestedKey = "action",
        action_value_key: NestedKey = "action_value",
    ) -> None:
        super().__init__()
        self.action_spec = _discrete_action_spec(action_spec, action_key)
        if not min_temperature > 0:
            raise ValueError(f"min_temperature must be > 0; got {min_temperature!r}")
        if not init_temperature >= min_temperature:
            raise ValueError(
                f"init_temperature must be >= min_temperature ({min_temperature}); "
                f"got {init_temperature!r}"
            )
        if not decay >= 0:
            raise ValueError(f"decay must be >= 0; got {decay!r}")
        self.in_keys = [action_value_key]
        self.out_keys = [action_key]
        self.init_temperature = float(init_temperature)
        self.min_temperature = float(min_temperature)
        self.decay = float(decay)
        self.register_buffer("frames", torch.zeros((), dtype=torch.int64))
        self.register_buffer("temperature", torch.tensor(self.init_temperature))

    def step(self, frames: int = 1) -> None:
        """Advances the schedule by ``frames`` env frames."""
        try:  # an int, a numpy int, a one-element integer tensor
            count = None if isinstance(frames, bool) else operator.index(frames)
        except TypeError:  # a float, a float tensor, a tensor of several elements
            count = None
        if count is None or count < 0:
            raise ValueError(f"frames must be an integer >= 0; got {frames!r}")
        self.frames += count
        temperature = max(
            self.min_temperature, self.init_temperature - self.decay * int(self.frames)
        )
        self.temperature.fill_(temperature)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action_value = tensordict.get(self.in_keys[0])
        if exploration_type() in (ExplorationType.RANDOM, None):
            probs = torch.softmax(action_value / self.temperature, dim=-1)
            # what Categorical(logits).sample() draws, without its per-call argument checks
            try:
                index = torch.multinomial(probs.reshape(-1, probs.shape[-1]), 1).reshape(probs.shape[:-1])
            except RuntimeError:  # multinomial's own check; looking only on failure keeps the step free of a sync
                if probs.isfinite().all():
                    raise
                raise NonFiniteActionValues(
                    f"BoltzmannExploration: {self.in_keys[0]!r} holds NaN or inf values, or values too large for "
                    f"temperature {self.temperature.item():g} (a diverged Q-network?); there is no distribution "
                    "to sample an action from"
                ) from None
        else:
            index = action_value.argmax(dim=-1)
        if isinstance(self.action_spec, OneHot):
            action = nn.functional.one_hot(index, action_value.shape[-1]).to(self.action_spec.dtype)
        else:
            action = index.to(self.action_spec.dtype)
        return tensordict.set(self.out_keys[0], action)
