"""The examples run (on tiny budgets)."""

import importlib.util

from conftest import ROOT


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ppo_with_the_novelty_bonus_runs_two_batches():
    result = _load("ppo_novelty").train(frames=512, frames_per_batch=256, epochs=1, minibatch=64)
    # two 200-step MountainCar episodes end within 512 frames, neither reaching the flag
    assert result == {"best_mean_return": -200.0, "last_mean_return": -200.0}
