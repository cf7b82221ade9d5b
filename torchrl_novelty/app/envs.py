"""Environment construction: a gymnasium task wrapped for TorchRL with episode sums."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from torchrl.envs import Compose, GymWrapper, RewardSum, StepCounter, TransformedEnv

from torchrl_novelty.transforms import NoveltyReward

__all__ = ["SeedEachEpisode", "check_env_id", "env_threshold", "make_env"]


class SeedEachEpisode(gym.Wrapper):
    """Reseeds the wrapped env at every reset from ``(seed, episode index)``.

    Each episode's randomness then depends on the run's seed and the episode's
    index only, so a run resumed at an episode boundary replays exactly what an
    uninterrupted run would have seen. A reset with a seed ``s`` starts the sequence again: it is
    episode 0 of seed ``s``. TorchRL's ``env.set_seed(s)`` makes such a reset, so, as with a plain
    gymnasium env, the next ``reset()`` is episode 1.

    Args:
        env: the gymnasium env.
        seed: the run's seed.
        episode: index of the next episode to start (non-zero when resuming).
    """

    def __init__(self, env: gym.Env, seed: int, episode: int = 0) -> None:
        super().__init__(env)
        self.base_seed = int(seed)
        self.episode = int(episode)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.base_seed, self.episode = int(seed), 0
        episode_seed = int(np.random.SeedSequence([self.base_seed, self.episode]).generate_state(1)[0])
        self.episode += 1
        return self.env.reset(seed=episode_seed, options=options)


def check_env_id(env_id: str) -> gym.Env:
    """Makes the gymnasium env ``env_id``, or raises a one-line ``ValueError``.

    The env must have a ``Box`` observation space and a ``Discrete`` action space.
    """
    try:
        env = gym.make(env_id)
    except gym.error.Error as err:
        raise ValueError(f"env.id: gymnasium cannot make {env_id!r} ({err})") from None
    if not isinstance(env.action_space, gym.spaces.Discrete):
        env.close()
        raise ValueError(
            f"env.id: {env_id!r} has a {type(env.action_space).__name__} action space; "
            "DQN needs a Discrete one"
        )
    if not isinstance(env.observation_space, gym.spaces.Box) or len(env.observation_space.shape) != 1:
        env.close()
        raise ValueError(
            f"env.id: {env_id!r} has observation space {env.observation_space}; "
            "a 1-D Box (a vector of sensor readings) is needed"
        )
    return env


def env_threshold(env_id: str, threshold: float | None) -> float:
    """The success threshold: ``threshold`` if given, else gymnasium's ``reward_threshold``."""
    if threshold is not None:
        return float(threshold)
    spec_threshold = gym.spec(env_id).reward_threshold
    if spec_threshold is None:
        raise ValueError(
            f"env.threshold: {env_id!r} has no reward_threshold in gymnasium; set env.threshold=<score>"
        )
    return float(spec_threshold)


def make_env(
    env_id: str,
    *,
    seed: int,
    novelty: NoveltyReward | None = None,
    episode: int = 0,
    device: str = "cpu",
) -> TransformedEnv:
    """Builds the training env: gymnasium -> TorchRL with step count and episode sums.

    Args:
        env_id: a registered gymnasium id with a Box observation and Discrete actions.
        seed: seeds every episode's reset (see :class:`SeedEachEpisode`).
        novelty: a :class:`NoveltyReward` to compute ``("next", "intrinsic_reward")``
            at collection time; its episode sum is ``episode_intrinsic_reward``.
        episode: index of the first episode (to resume a run).
        device: the env's device.

    Returns:
        a :class:`~torchrl.envs.TransformedEnv` with categorical actions.

    Examples:
        >>> from torchrl_novelty.app.envs import make_env
        >>> env = make_env("CartPole-v1", seed=0)
        >>> td = env.rollout(3)
        >>> td["next", "episode_reward"][-1].item()
        3.0
    """
    base = GymWrapper(
        SeedEachEpisode(check_env_id(env_id), seed, episode),
        categorical_action_encoding=True,
        device=device,
    )
    transforms = [StepCounter()]
    reward_keys = ["reward"]
    if novelty is not None:
        transforms.append(novelty)
        reward_keys.append(novelty.out_keys[0])
    transforms.append(RewardSum(in_keys=reward_keys))
    return TransformedEnv(base, Compose(*transforms))
