"""Shared helpers: compose the app's config with Hydra and train tiny runs."""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

# One thread: deterministic numbers, and no spinning threads fighting on a shared 2-core box.
torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

#: Overrides that make a run take seconds: small networks, small batches.
TINY = [
    "agent.hidden=[32]",
    "novelty.hidden=[16]",
    "buffer.batch_size=16",
    "buffer.size=5000",
    "logger.progress=false",
]


def load_script(path: Path):
    """Imports a script that is not in a package (``examples/``) as a module."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_config(*overrides: str) -> DictConfig:
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose(config_name="config", overrides=list(overrides))


def run_app(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Runs ``python run.py ARGS`` in a subprocess, one torch thread."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        [sys.executable, str(ROOT / "run.py"), *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
    )


@functools.lru_cache(maxsize=1)
def _default_run_config() -> DictConfig:
    """The resolved config of ``python run.py`` (an intrinsic MountainCar run, seed 0), its threshold
    gymnasium's (``null``), so that a test giving another ``env.id`` gets that env's."""
    cfg = OmegaConf.create(OmegaConf.to_yaml(make_config(), resolve=True))
    cfg.env.threshold = None
    return cfg


def write_run(root: Path, name: str, config: dict | None = None, summary: dict | None = None,
              overrides: list[str] | None = None) -> Path:
    """A run dir as a run leaves it: ``config.yaml`` (``config`` merged over an intrinsic MountainCar
    run, seed 0), and where given ``summary.json`` and ``overrides.yaml``."""
    path = root / name
    path.mkdir(parents=True)
    OmegaConf.save(OmegaConf.merge(_default_run_config(), config or {}), path / "config.yaml")
    if summary is not None:
        (path / "summary.json").write_text(json.dumps(summary))
    if overrides is not None:
        (path / "overrides.yaml").write_text("".join(f"- {item}\n" for item in overrides))
    return path


def run_summary(solved: bool, episodes: int, frames: int, score: float | None = None, stop: str | None = None) -> dict:
    """A ``summary.json`` of a finished run (``stop`` overrides its stop reason)."""
    return {"solved": solved, "stop_reason": stop or ("solved" if solved else "max_episodes"),
            "episodes": episodes, "frames": frames, "winning_score": score, "wall_time": 10.0, "format": 2}


class ChainEnv(gym.Env):
    """A sparse chain: start at 0, actions left/right, reward 1 only on reaching the far end.

    A uniformly random policy almost never reaches the end within the time limit.
    """

    def __init__(self, length: int = 30) -> None:
        self.length = length
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(1,))
        self.action_space = gym.spaces.Discrete(2)
        self.position = 0

    def _obs(self):
        import numpy as np

        return np.array([self.position / (self.length - 1)], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = 0
        return self._obs(), {}

    def step(self, action):
        self.position = min(max(self.position + (1 if int(action) == 1 else -1), 0), self.length - 1)
        at_end = self.position == self.length - 1
        return self._obs(), float(at_end), at_end, False, {}


if "ChainTest-v0" not in gym.registry:
    gym.register("ChainTest-v0", entry_point=ChainEnv, max_episode_steps=50)


@pytest.fixture
def tiny_cfg(tmp_path):
    """A factory of tiny CartPole configs."""

    def factory(*overrides: str) -> DictConfig:
        return make_config("env=cartpole", *TINY, *overrides)

    return factory
