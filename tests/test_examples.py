"""The examples run (on tiny budgets)."""

from conftest import ROOT, load_script


def _load(name):
    return load_script(ROOT / "examples" / f"{name}.py")


def test_ppo_with_the_novelty_bonus_runs_two_batches():
    result = _load("ppo_novelty").train(frames=512, frames_per_batch=256, epochs=1, minibatch=64)
    # two 200-step MountainCar episodes end within 512 frames, neither reaching the flag
    assert result == {"best_mean_return": -200.0, "last_mean_return": -200.0}
