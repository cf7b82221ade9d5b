"""benchmarks/studies/winner_replay.py: the cached replays and the per-cell shares (no training here)."""

import json

import pytest
from omegaconf import OmegaConf

import torchrl_novelty.app.evaluate as evaluate_module
from benchmarks.studies import winner_replay as winner_replay_script
from conftest import make_config


@pytest.fixture
def winner_replay(monkeypatch):
    module = winner_replay_script
    calls = []

    def fake_evaluate(path, episodes, temperature):
        calls.append((path.parent.name, temperature))
        returns = [-90.0, -120.0] if temperature is None else [-95.0, -99.0]
        return {"episodes": episodes, "threshold": -100.0, "returns": returns, "temperature": temperature and 0.5,
                "mean": sum(returns) / 2, "success_rate": sum(r > -100.0 for r in returns) / len(returns)}

    monkeypatch.setattr(evaluate_module, "evaluate", fake_evaluate)
    monkeypatch.setattr(module, "calls", calls, raising=False)  # for the tests to read; gone after each
    return module


def _run(path, solved):
    path.mkdir(parents=True)
    OmegaConf.save(make_config("env=acrobot"), path / "config.yaml")
    (path / "summary.json").write_text(json.dumps({"solved": solved, "format": 2}))
    if solved:
        (path / "winner.pt").write_bytes(b"")


def test_summary_counts_episodes_and_winners_above_the_threshold(winner_replay):
    results = [{"threshold": -100.0, "mean": -95.0, "success_rate": 0.5},
               {"threshold": -100.0, "mean": -120.0, "success_rate": 0.25}]
    assert winner_replay.summarise(results) == "38% | -107.5 | 1/2"


def test_each_winner_is_replayed_once_both_ways_then_read_from_its_cache(winner_replay, tmp_path):
    for seed in (0, 1):
        _run(tmp_path / "cell" / f"seed{seed}", solved=True)
    _run(tmp_path / "cell" / "seed2", solved=False)
    out = tmp_path / "replay.md"
    for _ in range(2):
        winner_replay.main([str(tmp_path / "cell"), "--episodes", "2", "--out", str(out)])
    assert winner_replay.calls == [("seed0", None), ("seed0", "winning"), ("seed1", None), ("seed1", "winning")]
    cached = json.loads((tmp_path / "cell" / "seed0" / "eval_winning.json").read_text())
    assert cached["temperature"] == 0.5 and "returns" not in cached
    assert "| cell | 2 | 0.50 | 50% | -105.0 | 0/2 | 100% | -97.0 | 2/2 |" in out.read_text()


def test_a_cell_whose_winners_are_neither_cached_nor_here_is_left_out(winner_replay, tmp_path):
    _run(tmp_path / "cell" / "seed0", solved=True)
    (tmp_path / "cell" / "seed0" / "winner.pt").unlink()  # a clone: checkpoints are not committed
    out = tmp_path / "replay.md"
    winner_replay.main([str(tmp_path / "cell"), "--out", str(out)])
    assert "| cell | 1 |" not in out.read_text() and winner_replay.calls == []


def test_a_cell_with_some_winners_gone_reports_the_replayable_ones_of_all(winner_replay, tmp_path):
    for seed in (0, 1):
        _run(tmp_path / "cell" / f"seed{seed}", solved=True)
    (tmp_path / "cell" / "seed1" / "winner.pt").unlink()
    out = tmp_path / "replay.md"
    winner_replay.main([str(tmp_path / "cell"), "--episodes", "2", "--out", str(out)])
    assert "| cell | 1 of 2 | 0.50 | 50% | -105.0 | 0/1 | 100% | -97.0 | 1/1 |" in out.read_text()
