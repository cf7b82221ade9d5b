"""The checks of a composed config that no constructor owns, before anything is built."""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from torchrl_novelty.app.envs import check_env_id, env_threshold
from torchrl_novelty.app.registry import DETECTORS, IGNORED_BY_REWARD_MODE
from torchrl_novelty.app.stops import STOP_RULES

__all__ = ["ABSENT", "CONF_DIR", "LOGGERS", "PRECISIONS", "TARGET_INITS", "TIMINGS", "ConfigError",
           "reward_mode_ignores", "validate"]

#: The app's config groups (``conf/`` of the repository, shipped inside the package).
CONF_DIR = Path(__file__).resolve().parent / "conf"
TIMINGS = ("stored", "update")
TARGET_INITS = ("copy", "independent")
PRECISIONS = ("fp32", "bf16", "bf16_large")
#: logger backend -> the package it needs
LOGGERS = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow", "none": None}
#: Logger backends whose library holds one active run per process (wandb.init, mlflow.start_run).
ONE_RUN_PER_PROCESS = ("wandb", "mlflow")
#: What ``OmegaConf.select(cfg, key, default=ABSENT)`` returns for a key ``cfg`` lacks (a key may hold None).
ABSENT = object()


def _integer_range(*bounds: str) -> list[int]:
    """``${range:0,100}`` in a config value: ``list(range(0, 100))`` (for ``seeds``)."""
    try:
        return list(range(*(int(bound) for bound in bounds)))
    except (TypeError, ValueError):
        raise ConfigError(f"${{range:{','.join(map(str, bounds))}}}: give one to three integers, as to Python's "
                          "range (${range:0,100})") from None


OmegaConf.register_new_resolver("range", _integer_range, replace=True)


class ConfigError(ValueError):
    """A config value is invalid; the message names the key, the value and what is allowed."""


def _get(cfg: DictConfig, key: str, allowed: str = "a value") -> Any:
    try:
        return OmegaConf.select(cfg, key, throw_on_missing=True)
    except MissingMandatoryValue:  # ``???`` in conf/
        raise ConfigError(f"{key} is not set: give it {allowed} ({key}=...)") from None
    except Exception as err:  # interpolation errors
        raise ConfigError(f"{key}: {err}".splitlines()[0]) from None


def _require(cfg: DictConfig, key: str, ok: Callable[[Any], bool], allowed: str) -> Any:
    value = _get(cfg, key, allowed)
    try:
        good = ok(value)
    except TypeError:
        good = False
    if not good:
        raise ConfigError(f"{key} must be {allowed}; got {value!r}")
    return value


def _is_device(value: Any, gpus: int) -> bool:
    """A device string naming the CPU or one of the ``gpus`` CUDA devices."""
    try:
        device = torch.device(value)
    except (RuntimeError, TypeError):
        return False
    return device.type == "cpu" or (device.type == "cuda" and (device.index or 0) < gpus)


def reward_mode_ignores(key: str, mode: str) -> bool:
    """Whether a run with ``reward.mode=mode`` never reads ``key`` (a config key or a group name).

    Example:
        >>> [key for key in ["agent.gamma", "agent.lr", "reward.gamma_intrinsic"] if reward_mode_ignores(key, "intrinsic")]
        ['agent.gamma']
        >>> [key for key in ["novelty", "novelty.lr", "seed"] if reward_mode_ignores(key, "extrinsic")]
        ['novelty', 'novelty.lr']
    """
    return any(key == name or (name.endswith(".") and f"{key}.".startswith(name))
               for name in IGNORED_BY_REWARD_MODE.get(mode, ()))


def _check_known_keys(node: DictConfig, path: str = "") -> None:
    """Refuses a key the schema does not declare (one added with ``+``, which Hydra lets through)."""
    schema = OmegaConf.get_type(node)
    if dataclasses.is_dataclass(schema):
        known = [field.name for field in dataclasses.fields(schema)]
        for key in node.keys():
            if key not in known:
                where = path.rstrip(".") or "the config"
                raise ConfigError(f"{path}{key} is not a config key; {where} has {', '.join(known)}")
    for key in node.keys():
        value = node._get_node(key)
        if isinstance(value, DictConfig) and not value._is_missing() and not value._is_none():
            _check_known_keys(value, f"{path}{key}.")


def validate(cfg: DictConfig) -> None:
    """Checks what no constructor owns, and the rules across keys; raises :class:`ConfigError` on the first bad one.

    Hydra has checked each key's type against :mod:`~torchrl_novelty.app.schema`; the values a library
    class takes are checked by its constructor when :func:`~torchrl_novelty.app.builders.build` builds
    it (the error then names the config key). Left here: keys added with ``+`` that the schema does not
    declare, a value left ``???``, the app's own keys (seed, seeds, slots, threads, device, budget, buffer, collector,
    learning rates and clips, target init, timing, precision, logger, evaluation, stop rule) and the env.

    Args:
        cfg: the composed config (``conf/config.yaml`` and its groups).

    Raises:
        ConfigError: with a one-line message naming the key, the value and the valid choices.
    """
    _check_known_keys(cfg)
    _require(cfg, "seed", lambda v: 0 <= v < 2**32, "an integer in [0, 2**32 - 1]")
    _require(cfg, "seeds", lambda v: v is None or (len(v) >= 1 and len(set(v)) == len(v)
                                                   and all(0 <= seed < 2**32 for seed in v)),
             "null or a non-empty list of distinct integers in [0, 2**32 - 1]")
    _require(cfg, "slots", lambda v: v is None or v >= 1, "null or an integer >= 1")
    if _get(cfg, "seeds") is not None and _get(cfg, "logger.backend") in ONE_RUN_PER_PROCESS:
        raise ConfigError(f"logger.backend={cfg.logger.backend} keeps one run per process, and seeds trains several: "
                          f"use one of {', '.join(b for b in LOGGERS if b not in ONE_RUN_PER_PROCESS)}")
    _require(cfg, "threads", lambda v: v >= 1, "an integer >= 1")
    gpus = torch.cuda.device_count()  # 0 where torch has no CUDA or sees no GPU
    _require(cfg, "device", lambda v: _is_device(v, gpus),
             f"'cpu' or 'cuda[:N]' with N below the {gpus} CUDA device(s) this torch sees")
    _require(cfg, "budget.max_episodes", lambda v: v >= 1, "an integer >= 1")
    _require(cfg, "budget.max_frames", lambda v: v is None or v >= 1, "null or an integer >= 1")
    _require(cfg, "agent.lr", lambda v: v > 0, "a number > 0")
    _require(cfg, "agent.grad_clip", lambda v: v > 0, "a number > 0")
    _require(cfg, "agent.target_init", lambda v: v in TARGET_INITS, f"one of {', '.join(TARGET_INITS)}")
    batch_size = _require(cfg, "buffer.batch_size", lambda v: v >= 1, "an integer >= 1")
    _require(cfg, "buffer.size", lambda v: v >= batch_size, f"an integer >= buffer.batch_size ({batch_size})")
    _require(cfg, "collector.frames_per_batch", lambda v: v >= 1, "an integer >= 1")
    _require(cfg, "collector.updates_per_batch", lambda v: v is None or v >= 0, "null or an integer >= 0")
    _require(cfg, "novelty.name", lambda v: v in DETECTORS, f"one of {', '.join(DETECTORS)}")
    _require(cfg, "novelty.lr", lambda v: v > 0, "a number > 0")
    _require(cfg, "novelty.grad_clip", lambda v: v > 0, "a number > 0")
    _require(cfg, "timing.name", lambda v: v in TIMINGS, f"one of {', '.join(TIMINGS)}")
    _require(cfg, "perf.precision", lambda v: v in PRECISIONS, f"one of {', '.join(PRECISIONS)}")
    backend = _require(cfg, "logger.backend", lambda v: v in LOGGERS, f"one of {', '.join(LOGGERS)}")
    package = LOGGERS[backend]
    if package is not None and importlib.util.find_spec(package) is None:
        raise ConfigError(f"logger.backend={backend} needs the {package} package: pip install {package}")
    _require(cfg, "logger.checkpoint_every", lambda v: v >= 0, "an integer >= 0")
    every = _require(cfg, "eval.every", lambda v: v is None or v >= 1, "null or an integer >= 1")
    _require(cfg, "eval.episodes", lambda v: v >= 1, "an integer >= 1")
    _require(cfg, "eval.confirm_episodes", lambda v: v is None or v >= 1, "null or an integer >= 1")
    _require(cfg, "stop", lambda v: v in STOP_RULES, f"one of {', '.join(STOP_RULES)}")
    if cfg.stop == "greedy_solved" and every is None:
        raise ConfigError("stop=greedy_solved needs greedy evaluations to stop on: set eval.every (got null)")
    env_id = _require(cfg, "env.id", lambda v: bool(v), "a gymnasium env id")
    try:
        check_env_id(env_id).close()
        env_threshold(env_id, cfg.env.threshold)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    for key in _leaf_keys(cfg):
        _get(cfg, key)  # a ``???`` left unset


def _leaf_keys(node: DictConfig, path: str = "") -> list[str]:
    keys = []
    for key in node.keys():
        value = node._get_node(key)
        if isinstance(value, DictConfig) and not value._is_missing() and not value._is_none():
            keys += _leaf_keys(value, f"{path}{key}.")
        else:
            keys.append(f"{path}{key}")
    return keys
