"""The app's config schema: one dataclass per config node, registered in Hydra's ConfigStore.

``conf/*.yaml`` holds the values and the groups; these classes hold the keys and their types, so
Hydra refuses an unknown key, a misspelled one added with ``+`` and a value of the wrong type by
name, before anything is built. A node's values are checked by the constructor that owns them
(see :mod:`torchrl_novelty.app.builders`); rules across nodes are :func:`~torchrl_novelty.app.config.validate`'s.
Each detector option has its own node, so a key of another detector is refused; they are
registered with Hydra by :mod:`torchrl_novelty.app.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

__all__ = ["AgentConfig", "AutoEncoderConfig", "BudgetConfig", "BufferConfig", "CollectorConfig", "Config",
           "CountsConfig", "EnvConfig", "EvalConfig", "ExplorationConfig", "LoggerConfig", "NoveltyConfig", "PerfConfig",
           "RewardConfig", "RNDConfig", "TimingConfig"]


@dataclass
class EnvConfig:
    name: str = MISSING
    id: str = MISSING
    threshold: Optional[float] = MISSING


@dataclass
class RewardConfig:
    mode: str = MISSING
    beta: float = MISSING
    gamma_intrinsic: float = MISSING
    intrinsic_episodic: bool = MISSING


@dataclass
class NoveltyConfig:
    """What every detector option has."""

    name: str = MISSING
    normalize_obs: bool = MISSING
    lr: float = MISSING
    grad_clip: float = MISSING
    max_reward: float = MISSING
    stats_window: Optional[int] = MISSING


@dataclass
class AutoEncoderConfig(NoveltyConfig):
    hidden: list[int] = MISSING
    latent_size: Optional[int] = MISSING


@dataclass
class RNDConfig(NoveltyConfig):
    hidden: list[int] = MISSING
    embedding_size: int = MISSING


@dataclass
class CountsConfig(NoveltyConfig):
    n_bits: int = MISSING


@dataclass
class TimingConfig:
    name: str = MISSING
    score_next_state: bool = MISSING
    detector_step_first: bool = MISSING


@dataclass
class BudgetConfig:
    max_episodes: int = MISSING
    max_frames: Optional[int] = MISSING


@dataclass
class AgentConfig:
    hidden: list[int] = MISSING
    lr: float = MISSING
    grad_clip: float = MISSING
    tau: float = MISSING
    gamma: float = MISSING
    double_dqn: bool = MISSING
    loss_function: str = MISSING
    huber_delta: float = MISSING
    target_init: str = MISSING


@dataclass
class BufferConfig:
    size: int = MISSING
    batch_size: int = MISSING


@dataclass
class CollectorConfig:
    frames_per_batch: int = MISSING
    updates_per_batch: Optional[int] = MISSING


@dataclass
class ExplorationConfig:
    init_temperature: float = MISSING
    min_temperature: float = MISSING
    decay: float = MISSING


@dataclass
class PerfConfig:
    fused_adam: bool = MISSING
    precision: str = MISSING
    compile: bool = MISSING


@dataclass
class LoggerConfig:
    backend: str = MISSING
    progress: bool = MISSING
    checkpoint_every: int = MISSING


@dataclass
class EvalConfig:
    """Greedy evaluation during training (:mod:`torchrl_novelty.app.greedy_eval`)."""

    every: Optional[int] = MISSING
    episodes: int = MISSING
    confirm_episodes: Optional[int] = MISSING


@dataclass
class Config:
    """The whole config of a run (``conf/config.yaml`` and its groups)."""

    env: EnvConfig = MISSING
    reward: RewardConfig = MISSING
    novelty: Any = MISSING  # the node of the novelty= choice (registry.DETECTORS)
    timing: TimingConfig = MISSING
    seed: int = MISSING
    seeds: Optional[list[int]] = MISSING
    slots: Optional[int] = MISSING
    device: str = MISSING
    threads: int = MISSING
    resume: Optional[str] = MISSING
    stop: str = MISSING
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    perf: PerfConfig = field(default_factory=PerfConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
