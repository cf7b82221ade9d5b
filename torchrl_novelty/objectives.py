"""Losses: the DQN loss with a novelty reward (four reward modes) and the novelty detector's training loss."""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey, unravel_key
from torchrl.objectives import LossModule
from torchrl.objectives.utils import distance_loss

from torchrl_novelty.detectors import NoveltyDetector
from torchrl_novelty.modules import HEAD_KEYS, check_beta

__all__ = ["DualRewardDQNLoss", "NoveltyDQNLoss", "NoveltyLoss", "REWARD_MODES", "LOSS_FUNCTIONS"]

#: Which rewards the Q-network learns from (see :class:`NoveltyDQNLoss`).
REWARD_MODES = ("extrinsic", "intrinsic", "sum", "dual")
#: Distances between the predicted and the target Q-value.
LOSS_FUNCTIONS = ("l2", "smooth_l1", "logcosh")


def _check_gamma(name: str, value: float) -> float:
    if not 0.0 < value <= 1.0:
        raise ValueError(f"{name} must be in (0, 1]; got {value!r}")
    return float(value)


def _log_cosh(diff: torch.Tensor) -> torch.Tensor:
    # log(cosh(x)) = |x| + log1p(exp(-2|x|)) - log 2, which does not overflow.
    abs_diff = diff.abs()
    return abs_diff + torch.nn.functional.softplus(-2.0 * abs_diff) - math.log(2.0)


class NoveltyDQNLoss(LossModule):
    """DQN loss on the extrinsic reward, the intrinsic reward, their sum, or both heads.

    The reward modes follow Kubovčik et al., "Signal Novelty Detection as an
    Intrinsic Reward for Robotics" (Sensors 2023):

    - ``"extrinsic"``: standard DQN on ``("next", "reward")``, the baseline;
    - ``"intrinsic"``: DQN on ``("next", "intrinsic_reward")`` only, the paper's experiments;
    - ``"sum"`` (eq. 4): one head on ``reward + beta * intrinsic_reward``;
    - ``"dual"`` (eq. 5): a two-head network (:data:`~torchrl_novelty.modules.HEAD_KEYS`).
      The next action is ``a* = argmax_a (Q_ext + beta * Q_int)(s', a)``; each head
      bootstraps on its own reward with its own discount. With
      ``intrinsic_episodic=False`` the intrinsic head bootstraps through
      termination (non-episodic, as in RND).

    The target is one-step: ``y = r + gamma * (1 - terminated) * Q_target(s', a*)``.
    Only ``terminated`` stops bootstrapping; a ``truncated`` transition bootstraps.
    ``a*`` is the target network's argmax, or the online network's with
    ``double_dqn=True``. The target network starts as a copy of the online one and
    follows it through :class:`~torchrl.objectives.SoftUpdate` (or ``HardUpdate``).

    Args:
        value_network: a :class:`~torchrl_novelty.modules.DuelingQValueActor` (the loss runs
            its ``q_network``, sharing its parameters), or any TensorDictModule writing
            ``action_value`` (both heads under :data:`~torchrl_novelty.modules.HEAD_KEYS`
            in ``dual`` mode).
        mode: one of :data:`REWARD_MODES`.

    Keyword Args:
        gamma: discount of the extrinsic (or only) head, in ``(0, 1]``.
        gamma_intrinsic: discount of the intrinsic head (``intrinsic`` and ``dual`` modes).
        beta: weight of the intrinsic reward (``sum``) or head (``dual``), ``>= 0``; by
            default ``value_network``'s ``beta`` (a :class:`~torchrl_novelty.modules.DuelingQValueActor`
            acts on ``Q_ext + beta * Q_int``), else 1. In ``dual`` mode a value other than the
            network's is refused: ``a*`` would weigh the heads unlike the actions taken.
        double_dqn: pick ``a*`` with the online network.
        loss_function: one of :data:`LOSS_FUNCTIONS` (the authors' code used ``"logcosh"``).
        huber_delta: ``smooth_l1`` only (other losses reject a value other than 1): the
            error past which a sample's gradient stops growing (Huber's delta, ``> 0``); below
            it the loss is ``0.5 * error ** 2``. At 1 this is torchrl's ``smooth_l1``.
        intrinsic_episodic: whether termination stops the intrinsic bootstrap (``dual``).
        action_space: ``"categorical"`` or ``"one-hot"``; read from ``value_network``
            when it has an ``action_space`` attribute.

    Returns (from ``forward``):
        a TensorDict with the differentiable ``loss`` and, where they apply, the
        detached components ``loss_extrinsic`` / ``loss_intrinsic`` (for logging;
        do not add them to ``loss``). It writes ``td_error`` (``|y - Q|``, summed
        over heads) into the input for prioritized replay.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl.objectives import SoftUpdate
        >>> from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
        >>> from torchrl_novelty.objectives import NoveltyDQNLoss
        >>> actor = DuelingQValueActor(DuelingQNetwork(4, 2, num_heads=2), Categorical(2))
        >>> loss_fn = NoveltyDQNLoss(actor, "dual", gamma_intrinsic=0.9)
        >>> target_updater = SoftUpdate(loss_fn, tau=0.01)
        >>> batch = TensorDict({
        ...     "observation": torch.randn(8, 4),
        ...     "action": torch.randint(2, (8,)),
        ...     ("next", "observation"): torch.randn(8, 4),
        ...     ("next", "reward"): torch.randn(8, 1),
        ...     ("next", "intrinsic_reward"): torch.rand(8, 1),
        ...     ("next", "terminated"): torch.zeros(8, 1, dtype=torch.bool),
        ... }, batch_size=[8])
        >>> out = loss_fn(batch)
        >>> sorted(out.keys())
        ['loss', 'loss_extrinsic', 'loss_intrinsic']
        >>> optimizer = torch.optim.Adam(loss_fn.parameters(), lr=1e-3)
        >>> out["loss"].backward()
        >>> optimizer.step()
        >>> target = loss_fn.target_value_network_params.clone()
        >>> target_updater.step()  # the target moves tau of the way to the stepped online network
        >>> bool((loss_fn.target_value_network_params != target).any())
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads and writes; remap them with ``set_keys``.

        Attributes:
            action: the action taken. Default ``"action"``.
            action_value: the Q-values of a one-head network. Default ``"action_value"``.
            action_value_extrinsic: the extrinsic head (``dual``). Default ``"action_value_extrinsic"``.
            action_value_intrinsic: the intrinsic head (``dual``). Default ``"action_value_intrinsic"``.
            reward: the extrinsic reward, under ``"next"``. Default ``"reward"``.
            intrinsic_reward: the intrinsic reward, under ``"next"``. Default ``"intrinsic_reward"``.
            terminated: stops bootstrapping, under ``"next"``. Default ``"terminated"``.
            priority: where ``td_error`` is written. Default ``"td_error"``.
        """

        action: NestedKey = "action"
        action_value: NestedKey = "action_value"
        action_value_extrinsic: NestedKey = HEAD_KEYS[0]
        action_value_intrinsic: NestedKey = HEAD_KEYS[1]
        reward: NestedKey = "reward"
        intrinsic_reward: NestedKey = "intrinsic_reward"
        terminated: NestedKey = "terminated"
        priority: NestedKey = "td_error"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = ["loss", "loss_extrinsic", "loss_intrinsic"]

    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(
        self,
        value_network: TensorDictModule,
        mode: str,
        *,
        gamma: float = 0.99,
        gamma_intrinsic: float = 0.99,
        beta: float | None = None,
        double_dqn: bool = False,
        loss_function: str = "smooth_l1",
        huber_delta: float = 1.0,
        intrinsic_episodic: bool = True,
        action_space: str | None = None,
    ) -> None:
        if mode not in REWARD_MODES:
            raise ValueError(f"mode must be one of {', '.join(REWARD_MODES)}; got {mode!r}")
        if loss_function not in LOSS_FUNCTIONS:
            raise ValueError(
                f"loss_function must be one of {', '.join(LOSS_FUNCTIONS)}; got {loss_function!r}"
            )
        network_beta = getattr(value_network, "beta", None)
        if beta is None:
            beta = 1.0 if network_beta is None else network_beta
        check_beta(beta)
        if mode == "dual" and network_beta is not None and beta != network_beta:
            raise ValueError(
                f"beta={beta!r} differs from the value network's beta={network_beta!r}, which combines "
                "the heads when acting; pass the same or leave beta out"
            )
        if not huber_delta > 0:
            raise ValueError(f"huber_delta must be > 0; got {huber_delta!r}")
        if loss_function != "smooth_l1" and huber_delta != 1.0:
            raise ValueError(
                f"huber_delta applies to loss_function='smooth_l1' only; got huber_delta={huber_delta!r} "
                f"with loss_function={loss_function!r}"
            )
        action_space = action_space or getattr(value_network, "action_space", None)
        if action_space not in ("categorical", "one-hot"):
            raise ValueError(
                "action_space must be 'categorical' or 'one-hot' (or read from the value "
                f"network's action_space attribute); got {action_space!r}"
            )
        num_heads = getattr(value_network, "num_heads", None)
        if mode == "dual" and num_heads not in (None, 2):
            raise ValueError(
                f"mode 'dual' needs a two-head Q-network (num_heads=2); got num_heads={num_heads}"
            )
        if mode != "dual" and num_heads not in (None, 1):
            raise ValueError(
                f"mode {mode!r} needs a one-head Q-network (num_heads=1); got num_heads={num_heads}"
            )
        super().__init__()
        self.mode = mode
        self.gamma = _check_gamma("gamma", gamma)
        self.gamma_intrinsic = _check_gamma("gamma_intrinsic", gamma_intrinsic)
        # dual mode: the actor combines the heads when acting, so its beta is the loss's, kept in one place
        self.__dict__["_acting"] = value_network if mode == "dual" and network_beta is not None else None
        self.beta = float(beta)
        self.double_dqn = bool(double_dqn)
        self.loss_function = loss_function
        self.huber_delta = float(huber_delta)
        self.intrinsic_episodic = bool(intrinsic_episodic)
        self.action_space = action_space
        q_network = getattr(value_network, "q_network", value_network)
        self.convert_to_functional(q_network, "value_network", create_target_params=True)
        # The target parameters run in a copy of the network, bound to it when they change,
        # instead of being swapped in with to_module at every forward (~0.1 ms each).
        self.__dict__["_target_value_network"] = copy.deepcopy(q_network)
        self._probe_key = next(iter(TensorDict.from_module(q_network).keys(True, True)))
        self.__dict__["_bound_leaf"] = self.value_network_params.get(self._probe_key)

    def _module_leaf(self, network: torch.nn.Module) -> torch.Tensor:
        for name in self._probe_key:
            network = getattr(network, name)
        return network

    @property
    def beta(self) -> float:
        """Weight of the intrinsic reward (``sum``) or head (``dual``); in ``dual`` mode with a
        :class:`~torchrl_novelty.modules.DuelingQValueActor` it is the actor's, set here or there."""
        acting = self.__dict__["_acting"]
        return acting.beta if acting is not None else self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        acting = self.__dict__["_acting"]
        if acting is not None:  # held by the actor only, so the two cannot differ
            acting.beta = value
        else:
            self._beta = check_beta(value)

    @property
    def online_value_network(self) -> TensorDictModule:
        """The value network, running with ``value_network_params`` (the tensors ``parameters()`` yields).

        They are its own tensors; after a deepcopy or a ``load_state_dict(assign=True)`` of the loss,
        which give ``value_network_params`` new tensors, they are bound to it again.

        Raises:
            RuntimeError: the network's parameters were replaced behind the loss (a
                ``load_state_dict(assign=True)`` on the actor): the loss would train tensors the actor no
                longer uses.
        """
        network, params = self.value_network, self.value_network_params
        leaf = params.get(self._probe_key)
        module_leaf = self._module_leaf(network)
        if module_leaf is not leaf:
            if leaf is self.__dict__["_bound_leaf"]:
                raise RuntimeError(
                    "NoveltyDQNLoss: the value network's parameters were replaced after the loss was built "
                    "(a load_state_dict(..., assign=True) on the actor?), so the loss would train tensors the actor "
                    "no longer uses; load without assign=True, or into the loss, or build the loss again"
                )
            params.to_module(network)
            self.__dict__["_bound_leaf"] = leaf
        return network

    @property
    def target_value_network(self) -> TensorDictModule:
        """A copy of the value network that runs with ``target_value_network_params``.

        The parameters are bound to it again whenever the tensors held in
        ``target_value_network_params`` are new ones (after a cast, a deepcopy, a
        ``load_state_dict(assign=True)``); in-place updates need nothing.
        """
        params = self.target_value_network_params  # TorchRL warns here if no updater is associated
        network = self.__dict__["_target_value_network"]
        if self._module_leaf(network).data_ptr() != params.get(self._probe_key).data_ptr():
            params.to_module(network)
        return network

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def make_value_estimator(self, value_type: Any = None, **hyperparams: Any) -> None:
        """Refused: the loss computes its one-step targets itself, one per head (eq. 4/5)."""
        raise NotImplementedError(
            "NoveltyDQNLoss computes its one-step TD targets itself (one per reward head, eq. 4/5) and takes "
            "no value estimator; set the discounts with NoveltyDQNLoss(..., gamma=..., gamma_intrinsic=...)"
        )

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        obs_keys = list(self.value_network.in_keys)
        return [
            keys.action,
            *obs_keys,
            *[("next", k) for k in obs_keys],
            *[("next", k) for k in self._reward_keys()],
            ("next", keys.terminated),
        ]

    def _reward_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        return {
            "extrinsic": [keys.reward],
            "intrinsic": [keys.intrinsic_reward],
        }.get(self.mode, [keys.reward, keys.intrinsic_reward])

    def _q_heads(self, tensordict: TensorDictBase) -> list[torch.Tensor]:
        keys = self.tensor_keys
        if self.mode == "dual":
            return [tensordict.get(keys.action_value_extrinsic), tensordict.get(keys.action_value_intrinsic)]
        return [tensordict.get(keys.action_value)]

    def _combined(self, heads: list[torch.Tensor]) -> torch.Tensor:
        return heads[0] if len(heads) == 1 else heads[0] + self.beta * heads[1]

    def _take(self, q: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        batch, n_actions = tuple(q.shape[:-1]), q.shape[-1]
        expected = [(*batch, n_actions)] if self.action_space == "one-hot" else [batch, (*batch, 1)]
        if tuple(action.shape) not in expected:
            other = "categorical" if self.action_space == "one-hot" else "one-hot"
            raise ValueError(
                f"NoveltyDQNLoss: {self.tensor_keys.action!r} has shape {tuple(action.shape)}; expected "
                f"{' or '.join(map(str, expected))} for action_space={self.action_space!r} ({n_actions} actions); "
                f"{other} actions need a loss built with action_space={other!r}"
            )
        if self.action_space == "one-hot":
            return (q * action.to(q.dtype)).sum(-1, keepdim=True)
        index = action.long() if action.ndim == q.ndim else action.long().unsqueeze(-1)
        try:
            return q.gather(-1, index)
        except RuntimeError:  # gather's own bounds check: naming the key costs nothing on the way that works
            raise ValueError(f"NoveltyDQNLoss: {self.tensor_keys.action!r} holds an action index outside "
                             f"[0, {n_actions}) (values {int(index.min())} to {int(index.max())})") from None

    def _run(self, network: TensorDictModule, tensordict: TensorDictBase) -> list[torch.Tensor]:
        tensordict = network(tensordict.select(*network.in_keys, strict=False))
        # at least fp32: fp32 targets under a bf16 autocast, fp64 ones for a loss cast to float64
        return [q.to(torch.promote_types(q.dtype, torch.float32)) for q in self._q_heads(tensordict)]

    def _rewards_and_gammas(self, next_td: TensorDictBase, terminated: torch.Tensor, dtype: torch.dtype):
        not_terminated = (~terminated.bool()).to(dtype)  # an int or float 0/1 flag too
        # in the Q-values' dtype: a float64 reward (a NoveltyReward cast to float64) would make float64
        # targets for float32 predictions, which smooth L1's backward refuses
        rewards = [next_td.get(key).to(dtype) for key in self._reward_keys()]
        if self.mode == "extrinsic":
            return [(rewards[0], self.gamma * not_terminated)]
        if self.mode == "intrinsic":
            return [(rewards[0], self.gamma_intrinsic * not_terminated)]
        reward, intrinsic = rewards
        if self.mode == "sum":
            return [(reward + self.beta * intrinsic, self.gamma * not_terminated)]
        intrinsic_continues = not_terminated if self.intrinsic_episodic else torch.ones_like(not_terminated)
        return [
            (reward, self.gamma * not_terminated),
            (intrinsic, self.gamma_intrinsic * intrinsic_continues),
        ]

    def _missing(self, tensordict: TensorDictBase) -> list[NestedKey]:
        present = {unravel_key(key) for key in tensordict.keys(True, True)}
        return [key for key in self.in_keys if unravel_key(key) not in present]

    def _check_shapes(self, next_td: TensorDictBase, expected: torch.Size) -> None:
        # A [B] reward would broadcast against the [B, 1] Q-values into a [B, B] target, silently.
        for key in (*self._reward_keys(), self.tensor_keys.terminated):
            shape = next_td.get(key).shape
            if shape != expected:
                raise ValueError(
                    f"NoveltyDQNLoss: ('next', {key!r}) has shape {tuple(shape)}; expected "
                    f"{tuple(expected)}, the batch shape then 1, as TorchRL envs write it"
                )

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes the loss on a batch of transitions sampled from a replay buffer."""
        missing = self._missing(tensordict)
        if missing:
            raise KeyError(f"NoveltyDQNLoss (mode {self.mode!r}) is missing keys {missing}")
        if not tensordict.batch_size.numel():  # (TensorDict.numel() of an empty batch is 1)
            raise ValueError(f"NoveltyDQNLoss: an empty batch (batch size {tuple(tensordict.batch_size)}) has no loss")
        keys = self.tensor_keys
        next_td = tensordict.get("next")
        q_taken = [
            self._take(q, tensordict.get(keys.action))
            for q in self._run(self.online_value_network, tensordict)
        ]
        self._check_shapes(next_td, q_taken[0].shape)
        with torch.no_grad():
            target_heads = self._run(self.target_value_network, next_td)
            selector = self._run(self.online_value_network, next_td) if self.double_dqn else target_heads
            next_action = self._combined(selector).argmax(dim=-1, keepdim=True)
            terminated = next_td.get(keys.terminated)
            targets = [
                reward + discount * q.gather(-1, next_action)
                for (reward, discount), q in zip(
                    self._rewards_and_gammas(next_td, terminated, target_heads[0].dtype), target_heads
                )
            ]
        losses = [self._distance(q, y) for q, y in zip(q_taken, targets)]
        with torch.no_grad():
            td_error = sum((q - y).abs() for q, y in zip(q_taken, targets))
        tensordict.set(keys.priority, td_error)
        out = TensorDict(loss=sum(losses))
        if self.mode in ("extrinsic", "dual"):
            out.set("loss_extrinsic", losses[0].detach())
        if self.mode in ("intrinsic", "dual"):
            out.set("loss_intrinsic", losses[-1].detach())
        return out

    def _distance(self, prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.loss_function == "logcosh":
            return _log_cosh(prediction - target).mean()
        if self.loss_function == "smooth_l1":
            return torch.nn.functional.huber_loss(prediction, target, delta=self.huber_delta)
        return distance_loss(prediction, target, self.loss_function).mean()


class DualRewardDQNLoss(NoveltyDQNLoss):
    """The former name of :class:`NoveltyDQNLoss` (it serves all four reward modes, not only ``dual``).

    Deprecated: it warns once per construction and will be removed; use :class:`NoveltyDQNLoss`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        warnings.warn("DualRewardDQNLoss is now NoveltyDQNLoss (it serves every reward mode); the old name will be "
                      "removed", DeprecationWarning, stacklevel=2)
        super().__init__(*args, **kwargs)


class NoveltyLoss(LossModule):
    """Trains a novelty detector on the observations ``s_t`` of a sampled batch.

    The loss is the detector's own (the autoencoder's mean squared
    reconstruction error, eq. 1 of Kubovčik et al., Sensors 2023).

    Args:
        detector: a :class:`~torchrl_novelty.detectors.NoveltyDetector`; the loss
            trains the very module the :class:`~torchrl_novelty.transforms.NoveltyReward`
            holds (no copy).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_novelty.detectors import AutoEncoder
        >>> from torchrl_novelty.objectives import NoveltyLoss
        >>> loss_fn = NoveltyLoss(AutoEncoder(4))
        >>> out = loss_fn(TensorDict(observation=torch.randn(16, 4), batch_size=[16]))
        >>> out["loss_novelty"].shape
        torch.Size([])
        >>> loss_fn.set_keys(observation="state")
        >>> loss_fn.in_keys
        ['state']
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads; remap them with ``set_keys``.

        Attributes:
            observation: the observation the detector learns. Default ``"observation"``.
        """

        observation: NestedKey = "observation"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = ["loss_novelty"]

    def __init__(self, detector: NoveltyDetector) -> None:
        if not callable(getattr(detector, "loss", None)):
            raise TypeError(
                f"detector must have a loss(obs) method (see torchrl_novelty.detectors); got {type(detector).__name__}"
            )
        super().__init__()
        self.detector = detector

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self) -> list[NestedKey]:
        return [self.tensor_keys.observation]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Returns ``TensorDict(loss_novelty=...)`` on the batch's observations."""
        obs = tensordict.get(self.tensor_keys.observation, None)
        if obs is None:
            raise KeyError(
                f"NoveltyLoss: key {self.tensor_keys.observation!r} not found; got keys "
                f"{sorted(map(str, tensordict.keys(True, True)))}"
            )
        if not obs.shape[:-1].numel():
            raise ValueError(f"NoveltyLoss: an empty batch (observations of shape {tuple(obs.shape)}) has no loss")
        return TensorDict(loss_novelty=self.detector.loss(obs))
