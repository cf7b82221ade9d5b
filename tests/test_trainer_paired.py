"""benchmarks/studies/trainer_paired.py: the Trainer's seeds against the committed runs, seed by seed."""

import pytest

from benchmarks.studies import trainer_paired
from conftest import run_summary, write_run


def _run(root, name, seed, episodes, scores, intrinsic=None):
    """A finished run (``episodes=None``: unsolved after 2000) whose metrics.csv holds ``scores``."""
    summary = run_summary(True, episodes, 200 * episodes, -100.0) if episodes else run_summary(False, 2000, 400000)
    path = write_run(root, name, {"seed": seed}, summary, [f"seed={seed}"])
    intrinsic = intrinsic or [0.5] * len(scores)
    rows = "".join(f"{i + 1},{score},{bonus}\n" for i, (score, bonus) in enumerate(zip(scores, intrinsic)))
    (path / "metrics.csv").write_text("episode,score,intrinsic_score\n" + rows)


def _report(tmp_path):
    out = tmp_path / "paired.md"
    pair = f"{tmp_path / 'committed'}={tmp_path / 'trainer'}"
    assert trainer_paired.main([pair, "--out", str(out)]) == 0
    return out.read_text()


def test_same_runs_are_reported_the_same_and_a_changed_column_is_caught(tmp_path):
    _run(tmp_path, "committed/seed0", 0, 3, [-200.0, -150.0, -100.0])
    _run(tmp_path, "trainer/seed_0", 0, 3, [-200.0, -150.0, -100.0], intrinsic=[0.5, 0.25, 0.5])
    _run(tmp_path, "committed/seed1", 1, 2, [-200.0, -100.0])
    _run(tmp_path, "trainer/seed_1", 1, None, [-200.0, -101.0, -200.0])
    text = _report(tmp_path)
    assert "| 0 | 3 (600) | 3 (600) | 3 | yes | no |" in text
    assert "| 1 | 2 (400) | – | 2 | no | yes |" in text
    assert "committed 2/2" in text and "the Trainer 1/2" in text and "only the committed run 1" in text
    assert "Whole runs with every training column of every episode the same: 1." in text


def test_seeds_only_one_side_ran_are_left_out(tmp_path):
    _run(tmp_path, "committed/seed0", 0, 3, [-200.0] * 3)
    _run(tmp_path, "committed/seed5", 5, 3, [-200.0] * 3)
    _run(tmp_path, "trainer/seed_0", 0, 3, [-200.0] * 3)
    text = _report(tmp_path)
    assert "| 0 |" in text and "| 5 |" not in text and "On the 1 seeds both finished" in text


def test_a_bad_pair_is_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        trainer_paired.main([str(tmp_path)])
    assert "expected COMMITTED_CELL_DIR=TRAINER_LAUNCH_DIR" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        trainer_paired.main([f"{tmp_path}={tmp_path / 'missing'}"])
    assert "missing is not a directory" in capsys.readouterr().err
