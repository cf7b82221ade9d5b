import json
import subprocess
import sys

import pytest
import torch

from conftest import TINY, make_config
from torchrl_novelty.app.evaluate import evaluate, main
from torchrl_novelty.app.train import train


def test_evaluate_plays_the_winner_greedily(tmp_path):
    train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", *TINY), tmp_path)
    result = evaluate(tmp_path, episodes=3)
    assert result["checkpoint"].endswith("winner.pt") and len(result["returns"]) == 3
    assert result["mean"] == pytest.approx(sum(result["returns"]) / 3)
    assert result["above_threshold"] == (result["mean"] > 20)
    assert result["temperature"] is None
    assert evaluate(tmp_path, episodes=3)["returns"] == result["returns"]  # seeded
    # greedy: what sampling from softmax(Q / T) plays as T -> 0, the argmax of Q
    assert evaluate(tmp_path, episodes=3, temperature=1e-6)["returns"] == result["returns"]


def test_evaluate_samples_at_the_winning_temperature_reproducibly(tmp_path):
    from torchrl_novelty.app.evaluate import winning_temperature

    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", "exploration.decay=0.001", *TINY)
    train(cfg, tmp_path)
    winner = torch.load(tmp_path / "winner.pt", weights_only=True)
    expected = max(cfg.exploration.min_temperature, 1.0 - 0.001 * winner["frames"])
    assert winning_temperature(winner) == pytest.approx(expected)
    rng = torch.get_rng_state()
    result = evaluate(tmp_path, episodes=4, temperature="winning")
    assert torch.equal(torch.get_rng_state(), rng)  # the caller's generator is left alone
    assert result["temperature"] == pytest.approx(expected)
    assert result["success_rate"] == sum(r > 20 for r in result["returns"]) / 4
    assert evaluate(tmp_path, episodes=4, temperature="winning")["returns"] == result["returns"]
    assert evaluate(tmp_path, episodes=4, temperature=1e3)["returns"] != evaluate(tmp_path, episodes=4)["returns"]


def test_cached_evaluation_plays_once_and_keeps_the_result_without_returns(tmp_path, monkeypatch):
    import torchrl_novelty.app.evaluate as evaluate_module

    train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", *TINY), tmp_path)
    played = []
    monkeypatch.setattr(evaluate_module, "evaluate", lambda *a, **k: played.append(k) or evaluate(*a, **k))
    first = evaluate_module.cached_evaluation(tmp_path, episodes=3)
    assert "returns" not in first and json.loads((tmp_path / "eval.json").read_text()) == first
    assert evaluate_module.cached_evaluation(tmp_path, episodes=2) == first  # enough episodes cached
    assert evaluate_module.cached_evaluation(tmp_path, episodes=0) == first  # cache only
    warm = evaluate_module.cached_evaluation(tmp_path, episodes=3, temperature="winning")
    assert warm["temperature"] > 0 and (tmp_path / "eval_winning.json").is_file()
    assert evaluate_module.cached_evaluation(tmp_path, episodes=4)["episodes"] == 4  # more episodes: played again
    assert [k["episodes"] for k in played] == [3, 3, 4]
    (tmp_path / "eval.json").write_text(json.dumps({k: v for k, v in first.items() if k != "success_rate"}))
    assert "success_rate" in evaluate_module.cached_evaluation(tmp_path, episodes=3)  # an old cache is renewed
    (tmp_path / "winner.pt").unlink()  # a clone without checkpoints: the cache as it is, or nothing
    assert evaluate_module.cached_evaluation(tmp_path, episodes=100)["episodes"] == 3
    assert evaluate_module.cached_evaluation(tmp_path / "elsewhere") is None
    with pytest.raises(ValueError, match="temperature must be None \\(greedy\\) or 'winning' for the winner; got 0.5"):
        evaluate_module.cached_evaluation(tmp_path, temperature=0.5)


@pytest.mark.parametrize("temperature", [0, -1.0, "hot"])
def test_evaluate_rejects_bad_temperatures(tmp_path, temperature):
    with pytest.raises(ValueError, match="temperature must be None \\(greedy\\), a number > 0 or 'winning'"):
        evaluate(tmp_path, temperature=temperature)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, True])
def test_evaluate_rejects_bad_seeds_by_name(tmp_path, seed):
    # numpy's "expected non-negative integer" or torch's "Overflow when unpacking long long" named no --seed
    with pytest.raises(ValueError, match=f"seed must be None or an integer in \\[0, 2\\*\\*63\\); got {seed!r}"):
        evaluate(tmp_path, seed=seed)


def test_winning_temperature_needs_a_winner(tiny_cfg, tmp_path):
    train(tiny_cfg("budget.max_episodes=1"), tmp_path)
    with pytest.raises(ValueError, match="needs a winner.pt"):
        evaluate(tmp_path / "last.pt", episodes=1, temperature="winning")


def test_evaluate_reads_the_online_network_of_last_pt(tiny_cfg, tmp_path):
    train(tiny_cfg("budget.max_episodes=2"), tmp_path)
    result = evaluate(tmp_path / "last.pt", episodes=2)
    assert result["checkpoint"].endswith("last.pt") and len(result["returns"]) == 2


@pytest.mark.parametrize("episodes", [0, True, 2.0])
def test_evaluate_rejects_bad_episode_counts(tmp_path, episodes):
    with pytest.raises(ValueError, match=f"episodes must be an integer >= 1; got {episodes!r}"):
        evaluate(tmp_path, episodes=episodes)


def test_evaluate_command_prints_mean_and_std(tmp_path, capsys):
    train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", *TINY), tmp_path)
    assert main([str(tmp_path), "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "±" in out and "over 3 greedy episodes" in out and "threshold 20" in out
    assert main([str(tmp_path), "--episodes", "3", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["returns"]) == 3


def test_evaluate_command_explains_a_corrupt_checkpoint(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"not a checkpoint")
    result = subprocess.run([sys.executable, "-m", "torchrl_novelty.app.evaluate", str(bad)],
                            capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert result.returncode == 1
    assert result.stderr.startswith(f"error: {bad} is not a readable checkpoint")
