"""Today's config for a run's group choices, composed from the app's ``conf/``."""

from __future__ import annotations

import functools

from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from torchrl_novelty.app.config import CONF_DIR

__all__ = ["ADDED_GROUPS", "GROUP_KEYS", "compose_defaults", "default_choices", "group_overrides"]

#: The config groups of the defaults list of conf/config.yaml, and where a resolved config names each one's choice.
GROUP_KEYS = {"env": "env.name", "reward": "reward.mode", "novelty": "novelty.name", "timing": "timing.name"}
#: Groups chosen with ``+group=option`` (merged into the root: a resolved config does not name their choice).
ADDED_GROUPS = ("experiment",)


def group_overrides(choices: dict[str, str]) -> tuple[str, ...]:
    """The Hydra overrides that pick these group choices, e.g. ``("+experiment=paper", "env=acrobot")``.

    Example:
        >>> group_overrides({"env": "acrobot", "experiment": "paper", "seed": "3"})
        ('+experiment=paper', 'env=acrobot')
    """
    return tuple(sorted([f"{k}={v}" for k, v in choices.items() if k in GROUP_KEYS]
                        + [f"+{k}={v}" for k, v in choices.items() if k in ADDED_GROUPS]))


@functools.lru_cache(maxsize=None)
def compose_defaults(overrides: tuple[str, ...] = ()) -> DictConfig | None:
    """Today's config for these group overrides (see :func:`group_overrides`); ``None`` for a choice that
    no longer exists."""
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            return compose(config_name="config", overrides=list(overrides))
    except (HydraException, OmegaConfBaseException):
        return None


def default_choices() -> dict[str, str]:
    """The option conf/config.yaml's defaults list picks in each config group, e.g. ``{"timing": "update", ...}``.

    Example:
        >>> default_choices()["novelty"]
        'autoencoder'
    """
    defaults = compose_defaults()
    return {group: str(OmegaConf.select(defaults, key)) for group, key in GROUP_KEYS.items()}
