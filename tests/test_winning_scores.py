"""benchmarks/studies/winning_scores.py: the crossing of a solved run, and the table by episodes to solve."""

import pytest

from benchmarks.studies import winning_scores
from conftest import run_summary, write_run


def test_crossing_reads_the_winning_episode_and_the_ten_before(tmp_path):
    scores = [-500.0] * 5 + [-150.0 - i for i in range(10)] + [-90.0]
    path = tmp_path / "metrics.csv"
    path.write_text("episode,score\n" + "".join(f"{i + 1},{s}\n" for i, s in enumerate(scores)))
    row = winning_scores.crossing(path)
    assert row["episodes"] == 16 and row["winning"] == -90.0
    assert row["previous_mean"] == pytest.approx(-154.5) and row["previous_best"] == -150.0


def test_table_bins_runs_by_episodes_and_correlates_with_log_episodes():
    rows = [{"episodes": e, "winning": w, "previous_mean": -150.0, "previous_best": -110.0}
            for e, w in [(10, -99.0), (30, -95.0), (35, -93.0), (150, -85.0)]]
    lines = winning_scores.table(rows)
    assert "| 20–39 | 2 | -94.0 ± 1.0 | -150.0 | -110.0 |" in lines  # the population std, as the report gives
    assert not any(line.startswith("| 40–99") for line in lines)
    assert lines[-1].startswith("Pearson correlation of the winning score with log(episodes to solve): 0.9")


def test_a_constant_winning_score_has_no_correlation():
    rows = [{"episodes": e, "winning": 500.0, "previous_mean": 60.0, "previous_best": 100.0} for e in (300, 600, 900)]
    assert winning_scores.table(rows)[-1].startswith("Pearson correlation of the winning score with log(episodes to solve): nan")


def _acrobot_run(root, seed, scores, threshold):
    solved = scores[-1] > threshold
    summary = run_summary(solved, len(scores), 100 * len(scores), scores[-1] if solved else None,
                          None if solved else "max_frames")
    path = write_run(root, f"seed{seed}", {"seed": seed, "env": {"id": "Acrobot-v1"}}, {**summary, "threshold": threshold})
    (path / "metrics.csv").write_text("episode,score\n" + "".join(f"{i + 1},{s}\n" for i, s in enumerate(scores)))


def test_runs_stopped_at_another_threshold_are_scored_at_both(tmp_path):
    _acrobot_run(tmp_path, 0, [-300.0, -97.0, -120.0, -88.0], threshold=-92)
    _acrobot_run(tmp_path, 1, [-300.0, -200.0, -84.0], threshold=-92)
    _acrobot_run(tmp_path, 2, [-300.0, -95.0, -99.0], threshold=-92)  # crossed -100 only, then hit its cap
    _acrobot_run(tmp_path, 3, [-300.0, -90.0], threshold=-100)  # the paper's threshold: the pooled table
    out = tmp_path / "winning_scores.md"
    assert winning_scores.main([str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    assert "| 1–19 | 1 | -90.0 ± 0.0 |" in text
    assert "## Acrobot-v1, timing=update, runs stopped at -92 (paper: -100)" in text
    assert "| -100 | 3/3 | 2 | -92.00 ± 5.72 |" in text  # -97, -84, -95
    assert "| -92 | 2/3 | 3.5 | -86.00 ± 2.00 |" in text  # -88, -84
