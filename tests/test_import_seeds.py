"""benchmarks/tools/import_seeds.py: a launch's finished seeds join a committed cell, compact."""

import pytest

from benchmarks.tools import import_seeds
from conftest import run_summary, write_run


def _seed(root, name, seed, summary, env="MountainCar-v0"):
    path = write_run(root, name, {"seed": seed, "env": {"id": env}}, summary, [f"seed={seed}"])
    for extra in ("metrics.csv", "winner.pt", "last.pt", "run.log"):
        (path / extra).write_text("x")
    (path / "buffer-0").mkdir()
    return path


def test_finished_seeds_are_copied_without_checkpoints_and_the_others_named(tmp_path, monkeypatch):
    played = []
    monkeypatch.setattr(import_seeds, "cached_evaluation",
                        lambda run, episodes, temperature=None, policy="winner": played.append(
                            (run.name, temperature, policy)) or {"mean": -105.0})
    cell = tmp_path / "cell"
    _seed(tmp_path, "cell/seed0", 0, run_summary(True, 100, 20_000, -100.0))
    _seed(tmp_path, "launch/seed_0", 0, run_summary(True, 90, 18_000, -100.0))
    _seed(tmp_path, "launch/seed_1", 1, run_summary(True, 100, 20_000, -100.0))
    _seed(tmp_path, "launch/seed_2", 2, run_summary(False, 2000, 400_000))
    _seed(tmp_path, "launch/seed_3", 3, run_summary(False, 5, 1000, stop="interrupted"))
    lines = import_seeds.import_seeds(tmp_path / "launch", cell, episodes=7)
    assert lines[0] == f"seed 0: the cell has it already ({cell / 'seed0'}); left alone"
    assert lines[1] == f"seed 1: solved at 20000 frames, best.pt -105.0 greedy -> {cell / 'seed1'}"
    assert lines[3] == "seed 3: not finished (interrupted)"
    assert sorted(p.name for p in (cell / "seed1").iterdir()) == ["config.yaml", "metrics.csv", "overrides.yaml",
                                                                  "summary.json"]
    assert not (cell / "seed3").exists() and (cell / "seed2" / "summary.json").is_file()
    # the winner replayed greedily and at its temperature, best.pt greedily; an unsolved run has no winner
    assert played == [("seed_1", None, "winner"), ("seed_1", "winning", "winner"), ("seed_1", None, "best"),
                      ("seed_2", None, "best")]


def test_a_launch_of_another_env_is_refused_in_one_line(tmp_path, capsys):
    _seed(tmp_path, "cell/seed0", 0, run_summary(True, 100, 20_000, -100.0))
    _seed(tmp_path, "launch/seed_1", 1, run_summary(True, 10, 2000, -90.0), env="Acrobot-v1")
    assert import_seeds.main([str(tmp_path / "launch"), str(tmp_path / "cell")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Acrobot-v1" in err and "MountainCar-v0" in err and err.count("\n") == 1
    assert not (tmp_path / "cell" / "seed1").exists()


def test_with_no_replays_the_seeds_are_copied_with_the_caches_they_hold(tmp_path, capsys):
    path = _seed(tmp_path, "launch/seed_1", 1, run_summary(True, 10, 2000, -90.0))
    (path / "eval_best.json").write_text("{}")
    assert import_seeds.main([str(tmp_path / "launch"), str(tmp_path / "cell"), "--episodes", "0"]) == 0
    assert sorted(p.name for p in (tmp_path / "cell" / "seed1").iterdir()) == [
        "config.yaml", "eval_best.json", "metrics.csv", "overrides.yaml", "summary.json"]
    assert capsys.readouterr().out.startswith("seed 1: solved at 2000 frames")
    with pytest.raises(SystemExit, match="2"):
        import_seeds.main([str(tmp_path / "launch"), str(tmp_path / "cell"), "--episodes", "-1"])
    assert "--episodes must be >= 0; got -1" in capsys.readouterr().err
