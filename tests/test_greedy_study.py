"""benchmarks/studies/greedy_study.py: greedy-solved runs per configuration against the study's target."""

import json

from benchmarks.studies import greedy_study
from conftest import run_summary, write_run


def _run(root, name, seed, greedy_frames, config=None, best_mean=None, env="MountainCar-v0"):
    """A finished ``stop=greedy_solved`` run: greedy solved at ``greedy_frames`` (``None``: its budget ran out)."""
    summary = {**run_summary(True, 50, greedy_frames or 60_000, -100.0,
                             stop="greedy_solved" if greedy_frames else "max_frames"),
               "first_win_frames": 10_000, "greedy_solved": greedy_frames is not None,
               "greedy_solved_frames": greedy_frames, "greedy_solved_confirmed_mean": -100.0 - seed if greedy_frames else None}
    path = write_run(root, name, {"seed": seed, "env": {"id": env}, **(config or {})}, summary, [f"seed={seed}"])
    if best_mean is not None:
        (path / "eval_best.json").write_text(json.dumps({"mean": best_mean, "above_threshold": best_mean > -110}))
    return path


def _row(text, env="| MountainCar-v0"):
    return next(line for line in text.splitlines() if line.startswith(env))


def test_a_run_greedy_solved_past_the_target_frames_does_not_count(tmp_path):
    for seed in range(9):
        _run(tmp_path, f"seed{seed}", seed, 20_000, best_mean=-105.0)
    _run(tmp_path, "seed9", 9, 70_000, best_mean=-120.0)  # solved, but after MountainCar's 60k
    row = _row(greedy_study.study([tmp_path]))
    assert "| 10 | 9/10 = 90% [60, 98] | 20000 [20000, 20000] | yes | -104.0 (-108.0) |" in row
    assert "| -106.5 (mean of 10); 9 above |" in row
    assert "| 10/10 = 100% [72, 100] | 10000 [10000, 10000] |" in row  # the first win of every run


def test_short_of_the_target_is_no_or_not_yet_known_by_its_interval(tmp_path):
    for seed in range(10):
        _run(tmp_path / "few", f"seed{seed}", seed, 20_000 if seed < 5 else None)
    for seed in range(2):
        _run(tmp_path / "two", f"seed{seed}", seed, 20_000 if seed else None, env="Acrobot-v1")
    assert "| 5/10 = 50% [24, 76] | 20000 [20000, 20000] | no |" in _row(greedy_study.study([tmp_path / "few"]))
    assert "| 1/2 = 50% [9, 91] | 20000 | not yet known |" in _row(greedy_study.study([tmp_path / "two"]),
                                                                     "| Acrobot-v1")


def test_runs_made_without_the_confirmation_are_named(tmp_path):
    _run(tmp_path, "seed0", 0, 20_000, {"eval": {"confirm_episodes": None}})
    _run(tmp_path, "seed1", 1, 20_000)
    assert "| 2/2 = 100% [34, 100] (1 unconfirmed) | 20000 [20000, 20000] | yes, unconfirmed | -101.0 (-101.0) |" in \
        _row(greedy_study.study([tmp_path]))


def test_each_env_has_its_section_the_zoos_figure_and_the_seeds(tmp_path):
    _run(tmp_path, "a/seed3", 3, 15_000)
    _run(tmp_path, "a/seed4", 4, None)
    text = greedy_study.study([tmp_path])
    assert "## MountainCar-v0 (threshold -110)" in text
    assert "rl-baselines3-zoo's tuned DQN (published, not rerun; one trained agent, played deterministically): " \
        "-100.8 at 120k steps." in text
    assert "- intrinsic update: 3: 15k, 4: –" in text


def test_the_command_writes_its_file_and_refuses_bad_input(tmp_path, capsys):
    _run(tmp_path / "runs", "seed0", 0, 20_000)
    out = tmp_path / "study.md"
    assert greedy_study.main([str(tmp_path / "runs"), "--out", str(out)]) == 0
    assert capsys.readouterr().out == out.read_text() + "\n"
    assert greedy_study.main([str(tmp_path / "nope")]) == 1
    assert "not a directory" in capsys.readouterr().err
    assert greedy_study.main([str(tmp_path / "runs"), "--evaluate", "-1"]) == 1
    assert "--evaluate must be >= 0; got -1" in capsys.readouterr().err
