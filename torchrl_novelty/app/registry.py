"""What the app offers by name: the detectors (``novelty=<name>``) and the reward modes (``reward=<mode>``).

One registry each, read by the config schema, the builders and the docs. A detector's entry is
its config node (a :mod:`~torchrl_novelty.app.schema` dataclass, registered with Hydra here) and
the function that builds it from that node; ``conf/novelty/<name>.yaml`` holds its values.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from torchrl_novelty.app.schema import (AutoEncoderConfig, Config, CountsConfig, EnvConfig, NoveltyConfig, RNDConfig,
                                        RewardConfig, TimingConfig)
from torchrl_novelty.detectors import AutoEncoder, NoveltyDetector, RandomNetworkDistillation, SimHashCounts
from torchrl_novelty.objectives import REWARD_MODES

__all__ = ["DETECTORS", "IGNORED_BY_REWARD_MODE", "REWARD_MODES", "DetectorOption", "register_schema"]


@dataclass(frozen=True)
class DetectorOption:
    """A ``novelty=`` option: its config node and how a detector is built from it."""

    schema: type[NoveltyConfig]
    #: ``(the novelty node, n_features, seed) -> detector``
    make: Callable[[DictConfig, int, int], NoveltyDetector]


#: ``novelty=<name>`` -> its option.
DETECTORS: dict[str, DetectorOption] = {
    "autoencoder": DetectorOption(AutoEncoderConfig, lambda node, n_features, seed: AutoEncoder(
        n_features, latent_size=node.latent_size, hidden=tuple(node.hidden))),
    "rnd": DetectorOption(RNDConfig, lambda node, n_features, seed: RandomNetworkDistillation(
        n_features, embedding_size=node.embedding_size, hidden=tuple(node.hidden))),
    "counts": DetectorOption(CountsConfig, lambda node, n_features, seed: SimHashCounts(
        n_features, n_bits=node.n_bits, seed=seed)),
}

#: ``reward=<mode>`` (the loss's :data:`~torchrl_novelty.objectives.REWARD_MODES`) -> the keys (a trailing dot: a
#: whole group) its loss and components never read. A ``novelty=...`` choice reads as ``novelty.``: the extrinsic
#: baseline builds no detector, so when it would score does not matter.
IGNORED_BY_REWARD_MODE = {
    "extrinsic": ("reward.beta", "reward.gamma_intrinsic", "reward.intrinsic_episodic", "novelty.", "timing."),
    "intrinsic": ("agent.gamma", "reward.beta", "reward.intrinsic_episodic"),
    "sum": ("reward.gamma_intrinsic", "reward.intrinsic_episodic"),
    "dual": (),
}


def register_schema(store: ConfigStore | None = None) -> None:
    """Puts the schema in Hydra's ConfigStore, in a group of its own (``schema/``, so that no group lists it
    among its options): ``schema/config`` for the root, ``schema/<group>`` for ``env``, ``reward`` and
    ``timing``, ``schema/novelty_<name>`` per detector; each yaml's defaults list names its own."""
    store = store or ConfigStore.instance()
    store.store(group="schema", name="config", node=Config)
    for group, node in (("env", EnvConfig), ("reward", RewardConfig), ("timing", TimingConfig)):
        store.store(group="schema", name=group, node=node)
    for name, option in DETECTORS.items():
        store.store(group="schema", name=f"novelty_{name}", node=option.schema)


register_schema()
