"""benchmarks/studies/failure_modes.py: unsolved runs are told apart by whether their novelty reward went silent."""

import pytest

from benchmarks.studies import failure_modes
from conftest import run_summary, write_run


CELL = "MountainCar-v0 intrinsic update"


def _run(root, seed, intrinsic, solved=False, stop=None, cell="mountaincar-intrinsic-update", window=None):
    """A run dir whose episodes (200 steps each) earned the given intrinsic scores."""
    overrides = [f"seed={seed}"] + ([] if window is None else [f"novelty.stats_window={window}"])
    summary = run_summary(solved, len(intrinsic), 200 * len(intrinsic), -100.0 if solved else None, stop)
    path = write_run(root / cell, f"seed{seed}", {"seed": seed, "novelty": {"stats_window": window}}, summary, overrides)
    rows = "".join(f"{i + 1},200,{-200.0 if i < len(intrinsic) - 1 or not solved else -100.0},{s}\n"
                   for i, s in enumerate(intrinsic))
    (path / "metrics.csv").write_text("episode,length,score,intrinsic_score\n" + rows)
    return path


def test_silent_and_rewarded_runs_are_told_apart(tmp_path):
    _run(tmp_path, 0, [40.0] * 5, solved=True)
    _run(tmp_path, 1, [40.0] * 10 + [0.0] * 6 + [30.0] * 4)  # 6 of the last 10 episodes without reward
    _run(tmp_path, 2, [1.0] * 10)  # never 0, but 0.005 per step
    _run(tmp_path, 3, [0.0] * 5 + [100.0] * 10)  # 0.5 per step at the end
    _run(tmp_path, 4, [0.0] * 10, stop="interrupted")  # not finished: left out
    cells = failure_modes.classify(failure_modes.collect_runs([tmp_path]), last=10, silent=0.01)
    kinds = {kind: sorted(record.seed for record, _ in runs) for kind, runs in cells[CELL].items()}
    assert kinds == {"solved": [0], "silent": [1, 2], "rewarded": [3]}
    tail = dict((record.seed, tail) for record, tail in cells[CELL]["rewarded"])[3]
    assert tail["per_step"] == pytest.approx(0.5) and tail["zero_share"] == 0.0 and tail["best"] == -200.0


def test_runs_without_an_intrinsic_score_are_left_out(tmp_path):
    path = _run(tmp_path, 0, [0.0] * 3, cell="mountaincar-extrinsic-update")
    (path / "metrics.csv").write_text("episode,length,score,intrinsic_score\n1,200,-200.0,\n")
    assert failure_modes.classify(failure_modes.collect_runs([tmp_path]), last=10, silent=0.01) == {}


def test_the_table_counts_each_kind_and_lists_each_unsolved_run(tmp_path):
    _run(tmp_path, 0, [40.0] * 5, solved=True)
    _run(tmp_path, 1, [0.0] * 5)
    out = tmp_path / "failure_modes.md"
    assert failure_modes.main([str(tmp_path), "--last", "5", "--out", str(out)]) == 0
    text = out.read_text()
    assert f"| {CELL} | 2 | 1 | 1 | 0 | 0.200 / 0.000 / – |" in text
    assert "| mountaincar-intrinsic-update/seed1 | silent | max_episodes | 1000 | 0.000 | 100% | -200 |" in text
    assert f"Command: `python -m benchmarks.studies.failure_modes {tmp_path} --last 5 --out {out}` (last 5 episodes" in text


def test_cells_are_the_reports_groups_not_the_run_dirs(tmp_path):
    _run(tmp_path, 0, [40.0] * 5, solved=True, cell="multirun")
    _run(tmp_path, 1, [0.0] * 5, cell="multirun", window=25600)
    _run(tmp_path, 2, [0.0] * 5, cell="elsewhere")
    cells = failure_modes.classify(failure_modes.collect_runs([tmp_path]), last=5, silent=0.01)
    seeds = {name: sorted(record.seed for runs in kinds.values() for record, _ in runs) for name, kinds in cells.items()}
    assert seeds == {CELL: [0, 2], f"{CELL} novelty.stats_window=25600": [1]}


def test_bad_arguments_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        failure_modes.main([str(tmp_path), "--last", "0"])
    assert exit_info.value.code == 2 and "--last 0" in capsys.readouterr().err
