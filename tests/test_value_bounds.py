"""benchmarks/studies/value_bounds.py: Q-values outside what the rewards allow are found and counted per cell."""

import json

import pytest
from omegaconf import OmegaConf

from benchmarks.studies import value_bounds
from conftest import TINY, make_config
from torchrl_novelty.app.builders import build, components_state
from torchrl_novelty.app.checkpoint import save_checkpoint

CELL = "CartPole-v1 intrinsic update"


def _run(root, seed, q_value, solved, reward="intrinsic", checkpoint=True):
    """A finished run whose Q-network answers ``q_value`` for every state and action."""
    path = root / "cell" / f"seed{seed}"
    path.mkdir(parents=True)
    cfg = make_config("env=cartpole", f"reward={reward}", f"seed={seed}", *TINY)
    OmegaConf.save(cfg, path / "config.yaml")
    (path / "summary.json").write_text(json.dumps({
        "solved": solved, "stop_reason": "solved" if solved else "max_episodes", "episodes": 10 + seed,
        "frames": 200, "winning_score": 500.0 if solved else None, "wall_time": 1.0, "format": 2}))
    if checkpoint:
        state = components_state(build(cfg))
        for key, value in state["dqn_loss"].items():
            if ".heads." in key:  # Q = V + A - mean(A) = the value head's bias
                value.fill_(q_value if key.endswith("value.bias") else 0.0)
        save_checkpoint(path / "last.pt", {"kind": "training", "config": OmegaConf.to_yaml(cfg, resolve=True), "state": state})
    return path


def test_q_values_outside_zero_to_max_reward_over_one_minus_gamma_are_out_of_range(tmp_path):
    _run(tmp_path, 0, -5.0, solved=True)  # inside the margin: 10% of 6 / (1 - 0.99) = 600
    _run(tmp_path, 1, 700.0, solved=False)
    _run(tmp_path, 2, -100.0, solved=False)
    cells = value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1)
    ranges = {record.seed: q for record, q in cells[CELL]}
    assert ranges[0]["bound"] == pytest.approx(600.0)
    assert ranges[0]["outside"] == 0.0 and ranges[0]["max"] == pytest.approx(-5.0)
    assert ranges[1]["outside"] == 1.0 and ranges[2]["outside"] == 1.0 and ranges[2]["min"] == pytest.approx(-100.0)
    assert f"| {CELL} | 0 / 1 | 2 / 2 | -5 (600) |" in value_bounds.table(cells, tolerance=0.01)
    strict = value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.0)
    assert {record.seed: q for record, q in strict[CELL]}[0]["outside"] == 1.0


def test_runs_without_an_intrinsic_only_reward_or_a_checkpoint_are_left_out(tmp_path):
    _run(tmp_path, 0, 50.0, solved=False, reward="extrinsic")
    _run(tmp_path, 1, 50.0, solved=False, checkpoint=False)
    assert value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1) == {}


def test_the_file_lists_each_run(tmp_path):
    _run(tmp_path, 0, 700.0, solved=True)
    out = tmp_path / "value_bounds.md"
    assert value_bounds.main([str(tmp_path), "--episodes", "2", "--out", str(out)]) == 0
    assert "| cell/seed0 | yes | 10 | 700 | 700 | 100.0% |" in out.read_text()


def test_a_run_measured_once_keeps_its_row_without_its_checkpoint(tmp_path):
    path = _run(tmp_path, 0, 700.0, solved=True)
    value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1)
    (path / "last.pt").unlink()  # a clone: the checkpoint is not committed, value_bounds.json is
    cells = value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1)
    assert [(record.seed, q["max"], q["outside"]) for record, q in cells[CELL]] == [(0, pytest.approx(700.0), 1.0)]
    assert value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=3, margin=0.1) == {}  # other settings


def test_a_run_trained_further_since_its_cache_is_measured_again(tmp_path):
    path = _run(tmp_path, 0, 700.0, solved=False)
    value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1)
    summary = json.loads((path / "summary.json").read_text())
    (path / "summary.json").write_text(json.dumps({**summary, "frames": 400}))  # resumed under a larger budget
    (path / "last.pt").unlink()
    assert value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1) == {}


def test_bad_arguments_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        value_bounds.main([str(tmp_path), "--margin", "-1"])
    assert exit_info.value.code == 2 and "--margin -1" in capsys.readouterr().err


def test_a_new_run_that_ends_at_the_same_frame_is_measured_again(tmp_path):
    path = _run(tmp_path, 0, 700.0, solved=False)
    value_bounds.probe(value_bounds.collect_runs([tmp_path]), episodes=2, margin=0.1)
    other = _run(tmp_path / "other", 0, 100.0, solved=False)
    (other / "last.pt").replace(path / "last.pt")  # a fresh run in the dir, stopped at the same frame
    cells = value_bounds.probe(value_bounds.collect_runs([tmp_path / "cell"]), episodes=2, margin=0.1)
    assert [q["max"] for _, q in cells[CELL]] == [pytest.approx(100.0)]  # the old run's 700 was served
