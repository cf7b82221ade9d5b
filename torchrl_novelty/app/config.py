"""Validation of the composed Hydra config, before anything is built."""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from torchrl_novelty.app.envs import check_env_id, env_threshold
from torchrl_novelty.objectives import LOSS_FUNCTIONS, REWARD_MODES

__all__ = ["ABSENT", "BUDGET_STOPS", "CONF_DIR", "FINISHED_STOPS", "LOGGERS", "NOVELTY_DETECTORS", "OUTCOME_STOPS",
           "IGNORED_BY_REWARD_MODE", "TIMINGS", "ConfigError", "StopReason", "budget_left", "reward_mode_ignores",
           "validate"]

#: The app's config groups (``conf/`` of the repository, shipped inside the package).
CONF_DIR = Path(__file__).resolve().parent / "conf"
NOVELTY_DETECTORS = ("autoencoder", "rnd", "counts")
TIMINGS = ("stored", "update")
PRECISIONS = ("fp32", "bf16", "bf16_large")
#: logger backend -> the package it needs
LOGGERS = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow", "none": None}
#: What ``OmegaConf.select(cfg, key, default=ABSENT)`` returns for a key ``cfg`` lacks (a key may hold None).
ABSENT = object()
#: reward.mode -> the keys (a trailing dot: a whole group) its loss and components never read. A ``novelty=...``
#: choice reads as ``novelty.``: the extrinsic baseline builds no detector, so when it would score does not matter.
IGNORED_BY_REWARD_MODE = {
    "extrinsic": ("reward.beta", "reward.gamma_intrinsic", "reward.intrinsic_episodic", "novelty.", "timing."),
    "intrinsic": ("agent.gamma", "reward.beta", "reward.intrinsic_episodic"),
    "sum": ("reward.gamma_intrinsic", "reward.intrinsic_episodic"),
    "dual": (),
}


class StopReason:
    """Why a run stopped: ``summary.json``'s ``stop_reason``, kept as plain strings so that the JSON and
    the checkpoints (read with ``weights_only=True``) hold them as they are.

    Example:
        >>> StopReason.MAX_FRAMES in BUDGET_STOPS, StopReason.INTERRUPTED in FINISHED_STOPS
        (True, False)
    """

    SOLVED = "solved"  #: an episode's extrinsic score beat the env's threshold
    MAX_EPISODES = "max_episodes"
    MAX_FRAMES = "max_frames"
    INTERRUPTED = "interrupted"  #: SIGINT or SIGTERM; the run can resume
    NON_FINITE = "non_finite"  #: a NaN or inf in a reward, a loss or the action values


#: Stop reasons of a run its budget stopped: it can continue under a larger one.
BUDGET_STOPS = (StopReason.MAX_EPISODES, StopReason.MAX_FRAMES)
#: Stop reasons of a finished run (not interrupted, not broken by a NaN).
FINISHED_STOPS = (StopReason.SOLVED, *BUDGET_STOPS)
#: Stop reasons of a run whose outcome is known: finished, or diverged (a NaN is a failure of the method).
OUTCOME_STOPS = (*FINISHED_STOPS, StopReason.NON_FINITE)


class ConfigError(ValueError):
    """A config value is invalid; the message names the key, the value and what is allowed."""


def budget_left(budget: Mapping[str, Any], episodes: int, frames: int) -> bool:
    """Whether a run at ``episodes`` and ``frames`` is within ``budget`` (``max_episodes``, ``max_frames``).

    Example:
        >>> budget_left({"max_episodes": 2000, "max_frames": 150000}, 750, 150000)
        False
        >>> budget_left({"max_episodes": 2000, "max_frames": None}, 750, 150000)
        True
    """
    return episodes < budget["max_episodes"] and frames < (budget["max_frames"] or float("inf"))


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


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _positive_ints(value: Any) -> bool:
    return all(_is_int(v) and v >= 1 for v in value)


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


def validate(cfg: DictConfig) -> None:
    """Checks every value the run uses; raises :class:`ConfigError` on the first bad one.

    Args:
        cfg: the composed config (``conf/config.yaml`` and its groups).

    Raises:
        ConfigError: with a one-line message naming the key, the value and the valid choices.
    """
    _require(cfg, "seed", lambda v: _is_int(v) and 0 <= v < 2**32, "an integer in [0, 2**32 - 1]")
    _require(cfg, "threads", lambda v: _is_int(v) and v >= 1, "an integer >= 1")
    gpus = torch.cuda.device_count()  # 0 where torch has no CUDA or sees no GPU
    _require(cfg, "device", lambda v: isinstance(v, str) and _is_device(v, gpus),
             f"'cpu' or 'cuda[:N]' with N below the {gpus} CUDA device(s) this torch sees")
    _require(cfg, "budget.max_episodes", lambda v: _is_int(v) and v >= 1, "an integer >= 1")
    _require(cfg, "budget.max_frames", lambda v: v is None or (_is_int(v) and v >= 1), "null or an integer >= 1")

    _require(cfg, "reward.mode", lambda v: v in REWARD_MODES, f"one of {', '.join(REWARD_MODES)}")
    _require(cfg, "reward.beta", lambda v: _is_number(v) and v >= 0, "a number >= 0")
    unit = "a number in (0, 1]"
    _require(cfg, "reward.gamma_intrinsic", lambda v: _is_number(v) and 0 < v <= 1, unit)
    _require(cfg, "reward.intrinsic_episodic", lambda v: isinstance(v, bool), "true or false")

    _require(cfg, "agent.hidden", lambda v: len(v) >= 1 and _positive_ints(v), "a non-empty list of integers >= 1")
    _require(cfg, "agent.lr", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "agent.grad_clip", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "agent.tau", lambda v: _is_number(v) and 0 < v <= 1, unit)
    _require(cfg, "agent.gamma", lambda v: _is_number(v) and 0 < v <= 1, unit)
    _require(cfg, "agent.double_dqn", lambda v: isinstance(v, bool), "true or false")
    loss_function = _require(cfg, "agent.loss_function", lambda v: v in LOSS_FUNCTIONS,
                             f"one of {', '.join(LOSS_FUNCTIONS)}")
    delta = _require(cfg, "agent.huber_delta", lambda v: _is_number(v) and v > 0, "a number > 0")
    if loss_function != "smooth_l1" and delta != 1.0:
        raise ConfigError(f"agent.huber_delta applies to agent.loss_function=smooth_l1 only; "
                          f"got agent.huber_delta={delta} with agent.loss_function={loss_function}")
    _require(cfg, "agent.target_init", lambda v: v in ("copy", "independent"), "one of copy, independent")

    batch_size = _require(cfg, "buffer.batch_size", lambda v: _is_int(v) and v >= 1, "an integer >= 1")
    _require(cfg, "buffer.size", lambda v: _is_int(v) and v >= batch_size, f"an integer >= buffer.batch_size ({batch_size})")
    _require(cfg, "collector.frames_per_batch", lambda v: _is_int(v) and v >= 1, "an integer >= 1")
    _require(cfg, "collector.updates_per_batch", lambda v: v is None or (_is_int(v) and v >= 0), "null or an integer >= 0")

    min_t = _require(cfg, "exploration.min_temperature", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "exploration.init_temperature", lambda v: _is_number(v) and v >= min_t, f"a number >= exploration.min_temperature ({min_t})")
    _require(cfg, "exploration.decay", lambda v: _is_number(v) and v >= 0, "a number >= 0")

    detector = _require(cfg, "novelty.name", lambda v: v in NOVELTY_DETECTORS, f"one of {', '.join(NOVELTY_DETECTORS)}")
    if detector in ("autoencoder", "rnd"):
        _require(cfg, "novelty.hidden", _positive_ints, "a list of integers >= 1")
    if detector == "autoencoder":
        _require(cfg, "novelty.latent_size", lambda v: v is None or (_is_int(v) and v >= 1), "null or an integer >= 1")
    if detector == "rnd":
        _require(cfg, "novelty.embedding_size", lambda v: _is_int(v) and v >= 1, "an integer >= 1")
    if detector == "counts":
        _require(cfg, "novelty.n_bits", lambda v: _is_int(v) and 1 <= v <= 24, "an integer in [1, 24]")
    _require(cfg, "novelty.normalize_obs", lambda v: isinstance(v, bool), "true or false")
    _require(cfg, "novelty.lr", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "novelty.grad_clip", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "novelty.max_reward", lambda v: _is_number(v) and v > 0, "a number > 0")
    _require(cfg, "novelty.stats_window", lambda v: v is None or (_is_int(v) and v >= 1), "null or an integer >= 1")
    _require(cfg, "timing.name", lambda v: v in TIMINGS, f"one of {', '.join(TIMINGS)}")
    _require(cfg, "timing.score_next_state", lambda v: isinstance(v, bool), "true or false")
    _require(cfg, "timing.detector_step_first", lambda v: isinstance(v, bool), "true or false")

    _require(cfg, "perf.fused_adam", lambda v: isinstance(v, bool), "true or false")
    _require(cfg, "perf.precision", lambda v: v in PRECISIONS, f"one of {', '.join(PRECISIONS)}")
    _require(cfg, "perf.compile", lambda v: isinstance(v, bool), "true or false")

    backend = _require(cfg, "logger.backend", lambda v: v in LOGGERS, f"one of {', '.join(LOGGERS)}")
    package = LOGGERS[backend]
    if package is not None and importlib.util.find_spec(package) is None:
        raise ConfigError(f"logger.backend={backend} needs the {package} package: pip install {package}")
    _require(cfg, "logger.checkpoint_every", lambda v: _is_int(v) and v >= 0, "an integer >= 0")

    env_id = _require(cfg, "env.id", lambda v: isinstance(v, str) and v, "a gymnasium env id")
    try:
        check_env_id(env_id).close()
        threshold = _get(cfg, "env.threshold")
        if threshold is not None and not _is_number(threshold):
            raise ValueError(f"env.threshold must be a number or null; got {threshold!r}")
        env_threshold(env_id, threshold)
    except ValueError as err:
        raise ConfigError(str(err)) from None
