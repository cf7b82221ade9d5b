"""benchmarks/winning_scores.py: the crossing of a solved run, and the table by episodes to solve."""

import pytest

from conftest import ROOT, load_script


@pytest.fixture(scope="module")
def winning_scores():
    return load_script(ROOT / "benchmarks" / "winning_scores.py")


def test_crossing_reads_the_winning_episode_and_the_ten_before(winning_scores, tmp_path):
    scores = [-500.0] * 5 + [-150.0 - i for i in range(10)] + [-90.0]
    path = tmp_path / "metrics.csv"
    path.write_text("episode,score\n" + "".join(f"{i + 1},{s}\n" for i, s in enumerate(scores)))
    row = winning_scores.crossing(path)
    assert row["episodes"] == 16 and row["winning"] == -90.0
    assert row["previous_mean"] == pytest.approx(-154.5) and row["previous_best"] == -150.0


def test_table_bins_runs_by_episodes_and_correlates_with_log_episodes(winning_scores):
    rows = [{"episodes": e, "winning": w, "previous_mean": -150.0, "previous_best": -110.0}
            for e, w in [(10, -99.0), (30, -95.0), (35, -93.0), (150, -85.0)]]
    lines = winning_scores.table(rows)
    assert "| 20–39 | 2 | -94.0 ± 1.4 | -150.0 | -110.0 |" in lines
    assert not any(line.startswith("| 40–99") for line in lines)
    assert lines[-1].startswith("Pearson correlation of the winning score with log(episodes to solve): 0.9")


def test_a_constant_winning_score_has_no_correlation(winning_scores):
    rows = [{"episodes": e, "winning": 500.0, "previous_mean": 60.0, "previous_best": 100.0} for e in (300, 600, 900)]
    assert winning_scores.table(rows)[-1].startswith("Pearson correlation of the winning score with log(episodes to solve): nan")
