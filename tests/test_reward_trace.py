"""benchmarks/studies/reward_trace.py: from which episode the intrinsic reward stays 0, per run and per group."""

import csv

import pytest

from benchmarks.studies import reward_trace


def _run(path, intrinsic, extra_column=True):
    path.mkdir(parents=True)
    fields = ["episode", "intrinsic_score", "reward_mean", "reward_std"] + (["temperature"] if extra_column else [])
    with (path / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        for episode, score in enumerate(intrinsic, start=1):
            writer.writerow({"episode": episode, "intrinsic_score": score, "reward_mean": 1.0 / episode,
                             "reward_std": 2.0 / episode, "temperature": 1.0})
    return path


def test_trace_finds_the_episode_from_which_the_reward_stays_zero(tmp_path):
    t = reward_trace.trace(_run(tmp_path / "a", [5.0, 2.0, 0.0, 0.3, 0.0, 0.0]) / "metrics.csv")
    assert t["rewarded"] == [1, 2, 4] and t["silent_from"] == 5 and t["episodes"] == 6
    assert t["first_scores"] == [5.0, 2.0]
    assert t["stats_early"] == (0.5, 1.0) and t["stats_end"] == (1.0 / 6, 2.0 / 6)
    alive = reward_trace.trace(_run(tmp_path / "b", [1.0, 0.0, 0.2]) / "metrics.csv")
    assert alive["silent_from"] is None


def test_report_counts_runs_silent_from_episode_3_per_group(tmp_path):
    _run(tmp_path / "authors" / "seed0", [9.0, 1.0, 0.0, 0.0])
    _run(tmp_path / "authors" / "seed1", [9.0, 1.0, 0.0, 0.5])
    _run(tmp_path / "ours" / "seed0", [9.0, 0.0, 0.0, 0.0])
    out = tmp_path / "trace.md"
    text = reward_trace.main([str(tmp_path / "authors"), str(tmp_path / "ours"), "--out", str(out)])
    assert out.read_text() == text
    assert f"| {tmp_path / 'authors'} | 2 | 1/2 | 1/2 |" in text
    assert f"| {tmp_path / 'ours'} | 1 | 1/1 | 0/1 |" in text
    assert f"| {tmp_path / 'authors' / 'seed1'} | 4 | 1, 2, 4 | – (rewarded at the end) | 9.0 / 1.0 |" in text
    assert f"| {tmp_path / 'ours' / 'seed0'} | 4 | 1 | 2 |" in text
    assert "Command: `python -m benchmarks.studies.reward_trace " in text


def test_bad_inputs_name_the_path(tmp_path, capsys):
    with pytest.raises(SystemExit):
        reward_trace.main([str(tmp_path / "missing")])
    assert "no such dir: " in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        reward_trace.main([str(tmp_path / "empty")])
    assert "no metrics.csv under" in capsys.readouterr().err
    run = _run(tmp_path / "extrinsic", ["", ""])
    with pytest.raises(SystemExit):
        reward_trace.main([str(run)])
    assert "no intrinsic_score column with values" in capsys.readouterr().err
