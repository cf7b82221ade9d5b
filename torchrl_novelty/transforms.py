"""The novelty intrinsic reward as a TorchRL transform."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data.tensor_specs import Composite, Unbounded
from torchrl.envs.transforms import Transform

from torchrl_novelty.detectors import NoveltyDetector
from torchrl_novelty.statistics import FixedDtypeRunningMeanStd

__all__ = ["NoveltyReward"]


class NoveltyReward(Transform):
    """Writes a detector's novelty, standardised and capped, as an intrinsic reward.

    Implements eq. 2-3 of Kubovčik et al., "Signal Novelty Detection as an
    Intrinsic Reward for Robotics" (Sensors 2023):

    .. math::

        r = \\mathrm{clamp}\\left(\\frac{err(s) - \\mu}{\\max(\\sigma, \\epsilon)}, 0, r_{max}\\right)

    where ``err(s) = detector.novelty(s)`` and ``mu``, ``sigma`` are the exact
    population mean and standard deviation of every error seen so far (counted
    from zero; the current batch is included before it is standardised). With
    ``max_reward=6`` the clamp is the paper's ReLU6.

    All-time statistics remember the untrained detector's large early errors. A
    detector that learns fast (RND) then scores every later state below the old
    mean, and the reward stays 0. ``stats_window=N`` makes the statistics forget:
    the count is capped at ``N`` before each update, so a batch of ``b`` errors
    has weight ``b / (N + b)``. That is an exponential moving average with a
    memory of about ``N`` errors. ``None``, the default, keeps the paper's statistics.
    The autoencoder suffers the same, more slowly: the early errors keep the std
    several times the trained detector's spread (``+experiment=update_window`` and
    ``+experiment=stored_window`` in the app set a window).

    By default the reward of a transition is the novelty of its next state
    ``("next", in_key)``; ``from_next=False`` scores the state the step started
    from, ``in_key`` at the root (what the authors' code stored). The transform
    works in two places (the paper's Table 4):

    - inside an env (:class:`~torchrl.envs.TransformedEnv`, ``Compose``, batched
      envs): the reward is computed at collection time and stored with the data. Around a
      batched env, ``TransformedEnv(ParallelEnv(n, make_env), transform)``: a transform
      inside ``make_env`` runs as a copy in each worker process, which the training
      of the detector in the main process never reaches;
    - appended to a replay buffer: ``forward`` recomputes ``("next", out_key)``
      from ``("next", in_key)`` with the current detector on every sampled batch.
      Use ``t.clone()`` to get a second transform sharing the detector and stats
      (not :meth:`freeze`: each transform has its own switch).

    In both places the statistics are updated with each batch of errors, unless
    :meth:`freeze` was called. TorchRL puts transforms in ``eval()`` mode inside
    envs and buffers, so the update does not depend on ``self.training``.

    Args:
        detector: the novelty detector (e.g. :class:`~torchrl_novelty.detectors.AutoEncoder`).
            It is a submodule: its weights are in ``state_dict()``.
        in_keys: the observation key, read under ``"next"``: a key, or a list of one key (a tuple
            is one nested key, as in TorchRL). Default ``"observation"``.
        out_keys: the reward key, written under ``"next"`` and registered in the
            reward spec; one key, as ``in_keys``. Default ``"intrinsic_reward"``.
        max_reward: upper cap of the reward (6 is ReLU6).
        eps: floor of the standard deviation, so the first batches stay finite.
        from_next: score ``("next", in_key)`` (``True``) or ``in_key`` of the step's start.
        stats_window: forget errors older than about this many (``None``: never).

    Examples:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> from torchrl_novelty.detectors import AutoEncoder
        >>> from torchrl_novelty.transforms import NoveltyReward
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> env = TransformedEnv(GymEnv("CartPole-v1"), NoveltyReward(AutoEncoder(4)))
        >>> td = env.rollout(5)
        >>> td["next", "intrinsic_reward"].shape
        torch.Size([5, 1])
        >>> bool(((td["next", "intrinsic_reward"] >= 0) & (td["next", "intrinsic_reward"] <= 6)).all())
        True
        >>> int(env.transform.count)
        5
    """

    def __init__(
        self,
        detector: NoveltyDetector,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_keys: NestedKey | Sequence[NestedKey] = "intrinsic_reward",
        max_reward: float = 6.0,
        eps: float = 1e-7,
        from_next: bool = True,
        stats_window: int | None = None,
    ) -> None:
        if not callable(getattr(detector, "novelty", None)):
            raise TypeError(
                "detector must have a novelty(obs) method (see torchrl_novelty.detectors); "
                f"got {type(detector).__name__}"
            )
        super().__init__(in_keys=in_keys, out_keys=out_keys)  # a str or tuple is one (nested) key
        if len(self.in_keys) != 1 or len(self.out_keys) != 1:
            raise ValueError(
                f"NoveltyReward takes exactly one in_key and one out_key; got in_keys={self.in_keys}, "
                f"out_keys={self.out_keys}"
            )
        if not max_reward > 0:
            raise ValueError(f"max_reward must be > 0; got {max_reward!r}")
        if not eps > 0:
            raise ValueError(f"eps must be > 0; got {eps!r}")
        if stats_window is not None and (not isinstance(stats_window, int) or isinstance(stats_window, bool)
                                         or stats_window < 1):
            raise ValueError(f"stats_window must be None or an integer >= 1; got {stats_window!r}")
        self.detector = detector
        # float64 keeps the running stats from drifting over millions of errors, through a cast of the
        # transform (each batch's moments are float32: TorchRL's update casts the batch)
        self.stats = FixedDtypeRunningMeanStd(dtype=torch.float64)
        self.max_reward = float(max_reward)
        self.eps = float(eps)
        self.from_next = bool(from_next)
        self.stats_window = stats_window
        self._frozen = False

    def _apply(self, fn, recurse: bool = True) -> NoveltyReward:
        # A cast (.to(torch.bfloat16), .half()) reaches the detector; the statistics stay float64.
        super()._apply(fn, recurse)
        self._drop_env_specs()
        return self

    def _drop_env_specs(self) -> None:
        # The reward spec's dtype is the detector's: after a cast the env must build its specs again.
        try:
            env = self.container
        except ValueError:  # appended to a replay buffer: there are no env specs
            return
        if env is not None:
            env.empty_cache()

    @property
    def mean(self) -> torch.Tensor:
        """Running mean of the novelty errors seen so far."""
        return self.stats.mean

    @property
    def std(self) -> torch.Tensor:
        """Running (population) standard deviation of the novelty errors."""
        return self.stats.var.sqrt()

    @property
    def count(self) -> torch.Tensor:
        """Number of novelty errors the statistics have seen."""
        return self.stats.count

    @property
    def frozen(self) -> bool:
        """Whether the running statistics are held fixed."""
        return self._frozen

    def freeze(self) -> NoveltyReward:
        """Stops updating the running statistics (e.g. for evaluation)."""
        self._frozen = True
        return self

    def unfreeze(self) -> NoveltyReward:
        """Resumes updating the running statistics."""
        self._frozen = False
        return self

    @torch.no_grad()
    def intrinsic_reward(self, obs: torch.Tensor) -> torch.Tensor:
        """Updates the statistics with ``obs``'s errors (unless frozen) and returns the rewards.

        Args:
            obs: observations of shape ``[*B, n_features]``.

        Returns:
            the rewards, shape ``[*B, 1]``, in ``[0, max_reward]``; NaN where the error is not finite
            (a NaN or inf observation, a diverged detector), whose errors the statistics leave out.
        """
        err = self.detector.novelty(obs.to(self._detector_dtype()))
        finite = err.isfinite()
        all_finite = bool(finite.all())
        if not self._frozen:
            counted = err if all_finite else err[finite]  # a NaN or inf error would poison the mean for good
            if counted.numel():  # so would an empty batch
                if self.stats_window is not None:
                    self.stats.count.clamp_(max=self.stats_window)
                self.stats.update(counted)
        sigma = self.stats.var.sqrt().clamp_min(self.eps)
        reward = ((err - self.stats.mean) / sigma).clamp(0.0, self.max_reward)
        if not all_finite:
            reward = reward.masked_fill(~finite, float("nan"))
        return reward.to(err.dtype)

    def _detector_dtype(self) -> torch.dtype:
        param = next(self.detector.parameters(), None)
        return torch.get_default_dtype() if param is None else param.dtype

    def _write_reward(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        in_key, out_key = self.in_keys[0], self.out_keys[0]
        source, where = (next_tensordict, "under 'next'") if self.from_next else (tensordict, "at the root")
        obs = source.get(in_key, None)
        if obs is None:
            raise KeyError(
                f"NoveltyReward: in_key {in_key!r} not found {where}; available keys: "
                f"{sorted(map(str, source.keys(True, True)))}"
            )
        return next_tensordict.set(out_key, self.intrinsic_reward(obs))

    def _step(
        self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> TensorDictBase:
        return self._write_reward(tensordict, next_tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        # Nothing to write outside a step: a reset has no reward.
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Recomputes ``("next", out_key)`` of a batch of transitions (replay-buffer use)."""
        next_tensordict = tensordict.get("next", None)
        if next_tensordict is None:
            raise KeyError(
                "NoveltyReward.forward expects transitions with a 'next' entry holding "
                f"{self.in_keys[0]!r}; got keys {sorted(map(str, tensordict.keys()))}"
            )
        self._write_reward(tensordict, next_tensordict)
        return tensordict

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        # One reward per observation: a per-group observation (shape [*B, n_agents, n]) gets a reward per
        # group ([*B, n_agents, 1]) whatever the shape of the env's own reward.
        shape, device = reward_spec.shape + (1,), reward_spec.device
        parent = self.parent
        observation = None if parent is None else parent.full_observation_spec.get(self.in_keys[0], None)
        if observation is not None:
            shape, device = observation.shape[:-1] + (1,), observation.device
        reward_spec[self.out_keys[0]] = Unbounded(
            shape=shape, device=device, dtype=self._detector_dtype()
        )
        return reward_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(detector={type(self.detector).__name__}, "
            f"in_keys={self.in_keys}, out_keys={self.out_keys}, max_reward={self.max_reward}, "
            f"stats_window={self.stats_window}, frozen={self._frozen})"
        )
