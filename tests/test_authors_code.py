"""benchmarks/tools/authors_code.py on a tiny notebook shaped like the authors' (no TensorFlow needed)."""

from __future__ import annotations

import csv
import json
import sys

import pytest

from benchmarks.tools.authors_code import Recorder, code_cells, main

CELLS = [
    "%env TF_FORCE_GPU_ALLOW_GROWTH=true\nimport wandb\nimport gymnasium\nimport numpy as np",
    "wandb.login()\nsweep_config = {'parameters': {'epochs': {'value': 2000}, 'temp_init': {'value': 0.5},\n"
    "                                'interrupt_at': {'value': INTERRUPT_AT}}}\n"
    "sweep_id = wandb.sweep(sweep_config, project='p')",
    """
def run(config=None):
    with wandb.init(config=config):
        config = wandb.config
        env = gymnasium.make('MountainCar-v0')
        for epoch in range(config.epochs):
            env.reset()
            done, truncated, steps, score = False, False, 0, 0.0
            while not (done or truncated):
                _, reward, done, truncated, _ = env.step(0)
                score += reward
                steps += 1
                wandb.log({'dqn_loss': 0.1}, commit=False)
            wandb.log({'score': score, 'int_score': 2.0 * epoch, 'steps': steps,
                       'temperature': config.temp_init}, commit=True, step=epoch)
            print(f'Int reward - Mean: [[{epoch}.5]], Stddev: [[1e-3]], Count: <tf.Variable \\'count:0\\' shape=() numpy={steps}>')
            print('an unrelated line')
            if score > env.spec.reward_threshold:
                break
            if epoch == config.interrupt_at:
                raise KeyboardInterrupt
""",
    "wandb.agent('sweep', run, count=74)",
]


def _notebook(path, interrupt_at=-1):
    cells = [{"cell_type": "markdown", "source": ["# title"]}]
    cells += [{"cell_type": "code", "source": [source.replace("INTERRUPT_AT", str(interrupt_at))]}
              for source in CELLS]
    path.write_text(json.dumps({"cells": cells}))
    return path


@pytest.fixture
def notebook(tmp_path):
    return _notebook(tmp_path / "nb.ipynb")


def test_code_cells_drop_ipython_and_wandb_service_lines(notebook):
    cells = code_cells(notebook)
    assert len(cells) == 4
    text = "\n".join(cells)
    for gone in ("%env", "wandb.login(", "wandb.sweep(", "wandb.agent("):
        assert gone not in text
    assert "sweep_config = " in text and "def run(" in text


def test_runs_the_notebook_on_the_requested_env_and_writes_its_episodes(notebook, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TF_USE_LEGACY_KERAS", "1")
    out = tmp_path / "run"
    summary = main([str(notebook), "--env", "CartPole-v1", "--episodes", "3", "--seed", "1", "--out", str(out)])
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    # CartPole pushed left falls within ~10 steps: the notebook's MountainCar id was replaced
    lengths = [int(r["length"]) for r in rows]
    assert len(rows) == 3 and all(n < 50 for n in lengths)
    assert [int(r["frames"]) for r in rows] == [sum(lengths[:i + 1]) for i in range(3)]
    assert [float(r["reward_mean"]) for r in rows] == [0.5, 1.5, 2.5]
    assert [float(r["reward_std"]) for r in rows] == [1e-3] * 3
    assert [int(float(r["reward_count"])) for r in rows] == lengths
    assert [float(r["intrinsic_score"]) for r in rows] == [0.0, 2.0, 4.0]
    assert [float(r["temperature"]) for r in rows] == [0.5] * 3
    walls = [float(r["wall_time"]) for r in rows]
    assert walls == sorted(walls) and walls[0] >= 0
    assert summary["solved"] is False and summary["winning_score"] is None
    assert summary["stop_reason"] == "max_episodes"
    assert summary["threshold"] == 475.0 and summary["episodes"] == 3 and summary["frames"] == sum(lengths)
    assert json.loads((out / "summary.json").read_text()) == summary
    printed = capsys.readouterr().out
    assert "an unrelated line" in printed
    assert "episode 2/3: score " in printed and "reward mean 1.5 std 0.001" in printed
    assert not isinstance(sys.modules.get("wandb"), Recorder)


def test_same_seed_same_episodes(notebook, tmp_path, monkeypatch):
    monkeypatch.setenv("TF_USE_LEGACY_KERAS", "1")
    runs = [main([str(notebook), "--env", "CartPole-v1", "--episodes", "2", "--seed", seed,
                  "--out", str(tmp_path / name)]) for name, seed in (("a", "4"), ("b", "4"), ("other", "5"))]
    assert runs[0]["frames"] == runs[1]["frames"]
    episodes = []
    for name in ("a", "b", "other"):
        with (tmp_path / name / "metrics.csv").open() as f:
            episodes.append([{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(f)])
    assert episodes[0] == episodes[1]
    assert episodes[2] != episodes[0]  # the seed reaches the env: equal episodes are not the notebook's constant


def test_interrupted_run_keeps_its_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("TF_USE_LEGACY_KERAS", "1")
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        main([str(_notebook(tmp_path / "nb.ipynb", interrupt_at=1)), "--env", "CartPole-v1", "--episodes", "5",
              "--out", str(out)])
    with (out / "metrics.csv").open() as f:
        assert [r["episode"] for r in csv.DictReader(f)] == ["1", "2"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted" and summary["episodes"] == 2


@pytest.mark.parametrize("args, message", [
    (["missing.ipynb", "--out", "x"], "notebook not found: missing.ipynb"),
    (["{nb}", "--episodes", "0", "--out", "x"], "--episodes must be >= 1; got 0"),
    (["{nb}", "--env", "NoSuchEnv-v9", "--out", "x"], "--env 'NoSuchEnv-v9'"),
])
def test_bad_arguments_name_the_value(notebook, args, message, capsys):
    with pytest.raises(SystemExit):
        main([a.format(nb=notebook) for a in args])
    assert message in capsys.readouterr().err
