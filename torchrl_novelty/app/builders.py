"""Builds the training components from a validated config."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from omegaconf import DictConfig
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv

from torchrl_novelty.detectors import NormalizedObservations, NoveltyDetector
from torchrl_novelty.app.config import ConfigError
from torchrl_novelty.app.envs import check_env_id, env_threshold, make_env
from torchrl_novelty.app.registry import DETECTORS
from torchrl_novelty.modules import BoltzmannExploration, DuelingQNetwork, DuelingQValueActor, check_beta
from torchrl_novelty.objectives import NoveltyDQNLoss, NoveltyLoss
from torchrl_novelty.precision import bf16_large_linears
from torchrl_novelty.target_updates import ForeachSoftUpdate
from torchrl_novelty.transforms import NoveltyReward

__all__ = ["Components", "build", "components_state", "config_keys", "load_components_state", "make_actor", "make_detector"]


@dataclass
class Components:
    """Everything a training run is made of.

    ``novelty`` is the transform that computes the rewards used for learning:
    in the env when ``timing=stored``, in the replay buffer when ``timing=update``.
    With ``timing=update`` the env computes no reward; ``episode_scorer``, a
    frozen clone sharing the detector and statistics, scores each finished
    episode's next states in one batch. Both are ``None`` for ``reward=extrinsic``.
    """

    env: TransformedEnv
    actor: DuelingQValueActor
    exploration: BoltzmannExploration
    policy: TensorDictSequential
    dqn_loss: NoveltyDQNLoss
    target_updater: ForeachSoftUpdate
    dqn_optimizer: torch.optim.Optimizer
    buffer: TensorDictReplayBuffer
    threshold: float
    novelty: NoveltyReward | None = None
    novelty_loss: NoveltyLoss | None = None
    novelty_optimizer: torch.optim.Optimizer | None = None
    episode_scorer: NoveltyReward | None = None


@contextmanager
def config_keys(group: str, *names: str) -> Iterator[None]:
    """Names the config key in a constructor's refusal of a value: ``ValueError("beta must be ...")`` raised
    inside becomes ``ConfigError("reward.beta must be ...")`` for ``config_keys("reward", "beta")``.

    Each value is checked once, by the constructor that takes it; the app only says which key it came from.

    Example:
        >>> with config_keys("reward", "beta"):
        ...     check_beta(float("inf"))
        Traceback (most recent call last):
        ...
        torchrl_novelty.app.config.ConfigError: reward.beta must be a finite number >= 0; got inf
    """
    keys = {name.rsplit(".", 1)[-1]: name if "." in name else f"{group}.{name}" for name in names}
    try:
        yield
    except ValueError as err:
        text = str(err)
        if text.split(" ", 1)[0] not in keys:
            raise
        # every parameter the message names reads as its key: "huber_delta applies to loss_function=..."
        pattern = r"(?<![.\w])(" + "|".join(map(re.escape, keys)) + r")\b"
        raise ConfigError(re.sub(pattern, lambda match: keys[match.group(1)], text)) from None


def make_detector(cfg: DictConfig, n_features: int) -> NoveltyDetector:
    """The novelty detector named by ``cfg.novelty.name`` (:data:`~torchrl_novelty.app.registry.DETECTORS`),
    behind observation standardisation if asked."""
    novelty = cfg.novelty
    with config_keys("novelty", *novelty.keys()):
        detector = DETECTORS[novelty.name].make(novelty, n_features, cfg.seed)
    return NormalizedObservations(detector) if novelty.normalize_obs else detector


def make_actor(cfg: DictConfig, env: TransformedEnv) -> DuelingQValueActor:
    """The greedy dueling Q-value actor for ``env`` (two heads when ``reward.mode=dual``)."""
    with config_keys("agent", "hidden"):
        network = DuelingQNetwork(
            env.observation_spec["observation"].shape[-1],
            env.action_spec.space.n,
            hidden=tuple(cfg.agent.hidden),
            num_heads=2 if cfg.reward.mode == "dual" else 1,
        )
    with config_keys("reward", "beta"):
        return DuelingQValueActor(network, env.action_spec, beta=cfg.reward.beta)


def build(cfg: DictConfig, first_episode: int = 0) -> Components:
    """Builds env, agent, losses, optimizers and replay buffer for ``cfg``.

    Args:
        cfg: a config that passed :func:`torchrl_novelty.app.config.validate`.
        first_episode: index of the first episode (a resumed run continues the
            per-episode seeds where it stopped).
    """
    env_id, device = cfg.env.id, torch.device(cfg.device)
    novelty = None
    if cfg.reward.mode != "extrinsic":
        probe = check_env_id(env_id)
        n_features = probe.observation_space.shape[0]
        probe.close()
        detector = make_detector(cfg, n_features).to(device)
        with config_keys("novelty", "max_reward", "stats_window"):
            novelty = NoveltyReward(
                detector, max_reward=cfg.novelty.max_reward, stats_window=cfg.novelty.stats_window,
                from_next=cfg.timing.name == "update" or cfg.timing.score_next_state,
            ).to(device)
    in_env = novelty if cfg.timing.name == "stored" else None
    env = make_env(env_id, seed=cfg.seed, novelty=in_env, episode=first_episode, device=cfg.device)

    actor = make_actor(cfg, env).to(device)
    if cfg.perf.precision == "bf16_large":  # before the loss copies the network as its target
        bf16_large_linears(actor.q_network)
    with config_keys("exploration", "init_temperature", "min_temperature", "decay"):
        exploration = BoltzmannExploration(
            env.action_spec,
            init_temperature=cfg.exploration.init_temperature,
            min_temperature=cfg.exploration.min_temperature,
            decay=cfg.exploration.decay,
        ).to(device)
    with config_keys("agent", "reward.mode", "gamma", "reward.gamma_intrinsic", "reward.beta", "loss_function",
                     "huber_delta"):
        dqn_loss = NoveltyDQNLoss(
            actor,
            cfg.reward.mode,
            gamma=cfg.agent.gamma,
            gamma_intrinsic=cfg.reward.gamma_intrinsic,
            beta=cfg.reward.beta,
            double_dqn=cfg.agent.double_dqn,
            loss_function=cfg.agent.loss_function,
            huber_delta=cfg.agent.huber_delta,
            intrinsic_episodic=cfg.reward.intrinsic_episodic,
        )
    with config_keys("agent", "tau"):
        target_updater = ForeachSoftUpdate(dqn_loss, tau=cfg.agent.tau)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.buffer.size, device=device),
        batch_size=cfg.buffer.batch_size,
    )
    parts = Components(
        env=env,
        actor=actor,
        exploration=exploration,
        policy=actor.exploring(exploration),
        dqn_loss=dqn_loss,
        target_updater=target_updater,
        dqn_optimizer=torch.optim.Adam(dqn_loss.parameters(), lr=cfg.agent.lr, fused=cfg.perf.fused_adam),
        buffer=buffer,
        threshold=env_threshold(env_id, cfg.env.threshold),
    )
    if cfg.agent.target_init == "independent":  # the authors' target: its own random initialisation
        fresh = make_actor(cfg, env).to(device)  # (after the updater, whose constructor copies online -> target)
        with torch.no_grad():
            dqn_loss.target_value_network_params.update_(TensorDict.from_module(fresh.q_network))
    if cfg.perf.compile:  # in place: the same modules, state_dict keys unchanged
        actor.q_network.module.compile()  # the loss runs this very module online, and a copy as target
        dqn_loss.target_value_network.module.compile()
        if novelty is not None:
            novelty.detector.compile()
    if novelty is not None:
        if cfg.timing.name == "update" and not cfg.timing.detector_step_first:
            buffer.append_transform(novelty)  # else the training loop scores each batch after the detector step
        parts.novelty = novelty
        if cfg.timing.name == "update":
            parts.episode_scorer = novelty.clone().freeze()
        parts.novelty_loss = NoveltyLoss(novelty.detector)
        trainable = [p for p in novelty.detector.parameters() if p.requires_grad]
        if trainable:  # a counting detector has nothing to optimise
            parts.novelty_optimizer = torch.optim.Adam(trainable, lr=cfg.novelty.lr, fused=cfg.perf.fused_adam)
    return parts


def components_state(parts: Components) -> dict:
    """The learnable state of ``parts`` (networks, target, detector, stats, schedule, optimizers)."""
    state = {
        "dqn_loss": parts.dqn_loss.state_dict(),
        "exploration": parts.exploration.state_dict(),
        "dqn_optimizer": parts.dqn_optimizer.state_dict(),
    }
    if parts.novelty is not None:
        state["novelty"] = parts.novelty.state_dict()
    if parts.novelty_optimizer is not None:
        state["novelty_optimizer"] = parts.novelty_optimizer.state_dict()
    return state


def load_components_state(parts: Components, state: dict) -> None:
    """Restores what :func:`components_state` saved."""
    parts.dqn_loss.load_state_dict(state["dqn_loss"])
    parts.exploration.load_state_dict(state["exploration"])
    parts.dqn_optimizer.load_state_dict(state["dqn_optimizer"])
    if parts.novelty is not None:
        parts.novelty.load_state_dict(state["novelty"])
    if parts.novelty_optimizer is not None:
        parts.novelty_optimizer.load_state_dict(state["novelty_optimizer"])
