import json

import pytest

from torchrl_novelty.report import collect_runs, main, wilson_interval, write_report


def _run_dir(root, name, env="MountainCar-v0", timing="update", seed=0, summary=None):
    path = root / name
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(
        f"seed: {seed}\nenv:\n  id: {env}\nreward:\n  mode: intrinsic\ntiming:\n  name: {timing}\n"
    )
    if summary is not None:
        (path / "summary.json").write_text(json.dumps(summary))
    return path


def _summary(solved, episodes, frames, score=None, stop=None):
    return {"solved": solved, "stop_reason": stop or ("solved" if solved else "max_episodes"),
            "episodes": episodes, "frames": frames, "winning_score": score, "wall_time": 10.0}


def test_wilson_interval_matches_the_formula():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0


def test_report_counts_success_and_lists_unfinished_runs(tmp_path):
    _run_dir(tmp_path, "a", seed=0, summary=_summary(True, 100, 10_000, -100.0))
    _run_dir(tmp_path, "b", seed=1, summary=_summary(True, 300, 30_000, -90.0))
    _run_dir(tmp_path, "c", seed=2, summary=_summary(False, 2000, 400_000))
    _run_dir(tmp_path, "d", seed=3, summary=_summary(False, 5, 500, stop="interrupted"))
    _run_dir(tmp_path, "e", seed=4)
    _run_dir(tmp_path, "f", env="Acrobot-v1", seed=0, summary=_summary(True, 10, 1000, -80.0))
    assert len(collect_runs([tmp_path])) == 6
    text = write_report([tmp_path], tmp_path / "out.md")
    assert (tmp_path / "out.md").read_text() == text
    row = next(line for line in text.splitlines() if line.startswith("| MountainCar-v0"))
    low, high = wilson_interval(2, 3)
    assert f"2/3 = 67% [{100 * low:.0f}, {100 * high:.0f}]" in row
    assert "| 98% (short) |" in row  # the paper's update-timing rate, above our interval
    assert "-95.00 ± 5.00" in row  # winning score over solved runs
    assert "200 [150, 250]" in row  # episodes to solve: median [IQR]
    assert "`" + str(tmp_path / "d") + "`: interrupted" in text
    assert "`" + str(tmp_path / "e") + "`: no summary.json: running or died" in text
    assert "| Acrobot-v1 | intrinsic | update | – | 2000 ep | 1/1 = 100%" in text


def test_report_command_rejects_a_missing_dir(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 1
    assert "not a directory" in capsys.readouterr().err


def test_runs_split_by_the_overrides_that_differ(tmp_path):
    for name, lr, seed, solved in [("a", "1e-3", 0, True), ("b", "1e-3", 1, False), ("c", "3e-4", 0, True)]:
        path = _run_dir(tmp_path, name, seed=seed, summary=_summary(solved, 10, 100, -100.0 if solved else None))
        (path / "config.yaml").write_text((path / "config.yaml").read_text() + f"agent:\n  lr: {lr}\n")
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(
            f"- env=mountaincar\n- agent.lr={lr}\n- seed={seed}\n- logger.progress=false\n"
        )
    text = write_report([tmp_path], None)
    assert "| MountainCar-v0 | intrinsic | update | agent.lr=0.001 | 2000 ep | 1/2 = 50%" in text
    assert "| MountainCar-v0 | intrinsic | update | – | 2000 ep | 1/1 = 100%" in text  # 3e-4: the default


def test_a_key_left_at_its_default_groups_with_the_same_value_given_explicitly(tmp_path):
    for name, overrides in [("a", "- agent.lr=3e-4\n"), ("b", "- seed=1\n")]:
        path = _run_dir(tmp_path, name, summary=_summary(True, 10, 100, -100.0))
        (path / "config.yaml").write_text((path / "config.yaml").read_text() + "agent:\n  lr: 3.0e-4\n")
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(overrides)
    assert "| MountainCar-v0 | intrinsic | update | – | 2000 ep | 2/2 = 100%" in write_report([tmp_path], None)


def test_a_frame_cap_does_not_split_a_group_and_shows_in_the_budget_column(tmp_path):
    for name, seed, overrides, budget in [("a", 0, "- seed=0\n", ""),
                                          ("b", 1, "- seed=1\n- budget.max_frames=100000\n",
                                           "budget:\n  max_episodes: 2000\n  max_frames: 100000\n")]:
        path = _run_dir(tmp_path, name, seed=seed, summary=_summary(name == "a", 10, 100_000, -100.0, stop=None
                                                                   if name == "a" else "max_frames"))
        (path / "config.yaml").write_text((path / "config.yaml").read_text() + budget)
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(overrides)
    row = next(line for line in write_report([tmp_path], None).splitlines() if line.startswith("| Mountain"))
    assert "| – | 2000 ep; 2000 ep, 100k frames | 1/2 = 50%" in row


def test_curves_draws_one_figure_per_env_and_links_it(tmp_path):
    runs, figures = tmp_path / "runs", tmp_path / "figures"
    for name, env, seed, solved in [("a", "MountainCar-v0", 0, True), ("b", "MountainCar-v0", 1, False),
                                    ("c", "Acrobot-v1", 0, True), ("d", "Acrobot-v1", 1, None)]:
        path = _run_dir(runs, name, env=env, seed=seed,
                        summary=None if solved is None else _summary(solved, 3, 600, -100.0 if solved else None))
        (path / "metrics.csv").write_text("episode,frames,score\n1,200,-200\n2,400,-150\n3,600,-100\n")
    assert main([str(runs), "--out", str(tmp_path / "report.md"), "--curves", str(figures)]) == 0
    assert sorted(p.name for p in figures.iterdir()) == ["curves-Acrobot-v1.png", "curves-MountainCar-v0.png"]
    text = (tmp_path / "report.md").read_text()
    assert "![MountainCar-v0 learning curves](figures/curves-MountainCar-v0.png)" in text
    assert (figures / "curves-Acrobot-v1.png").stat().st_size > 1000


def test_a_key_older_runs_lack_reads_as_todays_default(tmp_path):
    for name, precision in [("old", None), ("new", "fp32"), ("bf16", "bf16")]:
        path = _run_dir(tmp_path, name, summary=_summary(True, 10, 100, -100.0))
        if precision is not None:
            (path / "config.yaml").write_text((path / "config.yaml").read_text() + f"perf:\n  precision: {precision}\n")
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(
            "- env=mountaincar\n" + (f"- perf.precision={precision}\n" if precision else ""))
    text = write_report([tmp_path], None)
    assert "| MountainCar-v0 | intrinsic | update | – | 2000 ep | 2/2 = 100%" in text  # fp32: the default
    assert "| MountainCar-v0 | intrinsic | update | perf.precision=bf16 | 2000 ep | 1/1 = 100%" in text


def test_a_group_merged_into_the_root_splits_by_its_choice(tmp_path):
    for name, overrides in [("a", "- seed=0\n"), ("b", "- +experiment=paper\n- seed=0\n")]:
        path = _run_dir(tmp_path, name, summary=_summary(True, 10, 100, -100.0))
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(overrides)
    text = write_report([tmp_path], None)
    assert "| MountainCar-v0 | intrinsic | update | – | 2000 ep | 1/1 = 100%" in text
    assert "| MountainCar-v0 | intrinsic | update | experiment=paper | 2000 ep | 1/1 = 100%" in text


def test_a_run_resumed_by_hand_keeps_its_group_though_its_overrides_name_only_resume(tmp_path):
    for name, seed, threshold, overrides in [("a", 0, -100, "- env=acrobot\n- seed=0\n"),
                                             ("b", 1, -100, "- resume=/somewhere/b\n"),
                                             ("c", 2, -92, "- env=acrobot\n- env.threshold=-92\n")]:
        path = _run_dir(tmp_path, name, env="Acrobot-v1", seed=seed, summary=_summary(True, 10, 100, -90.0))
        (path / "config.yaml").write_text((path / "config.yaml").read_text().replace(
            "  id: Acrobot-v1\n", f"  name: acrobot\n  id: Acrobot-v1\n  threshold: {threshold}\n"))
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(overrides)
    text = write_report([tmp_path], None)
    # b's threshold is compared with Acrobot's default (-100), not MountainCar's (-110)
    assert "| Acrobot-v1 | intrinsic | update | – | 2000 ep | 2/2 = 100%" in text
    assert "| Acrobot-v1 | intrinsic | update | env.threshold=-92 | 2000 ep | 1/1 = 100%" in text


@pytest.mark.parametrize("solved, verdict", [(0, "short"), (7, "matched"), (10, "beaten")])
def test_the_papers_rate_is_placed_against_our_interval(tmp_path, solved, verdict):
    for seed in range(10):  # CartPole, update: the paper's 60%
        _run_dir(tmp_path, f"s{seed}", env="CartPole-v1", seed=seed,
                 summary=_summary(seed < solved, 10, 100, 500.0 if seed < solved else None))
    row = next(line for line in write_report([tmp_path], None).splitlines() if line.startswith("| CartPole"))
    assert f"| 60% ({verdict}) |" in row


def test_the_papers_numbers_stand_beside_the_autoencoder_only(tmp_path):
    path = _run_dir(tmp_path, "rnd", summary=_summary(True, 10, 100, -100.0))
    (path / "config.yaml").write_text((path / "config.yaml").read_text() + "novelty:\n  name: rnd\n")
    row = next(line for line in write_report([tmp_path], None).splitlines() if line.startswith("| Mountain"))
    assert "| 1/1 = 100% [21, 100] | – | -100.00 ± 0.00 | – |" in row


def test_labels_show_only_what_differs_from_the_defaults_of_the_runs_groups(tmp_path):
    for name, detector, window in [("ae", "autoencoder", "null"), ("rnd", "rnd", 25600), ("rnd_all", "rnd", "null")]:
        path = _run_dir(tmp_path, name, summary=_summary(True, 10, 100, -100.0))
        (path / "config.yaml").write_text(
            (path / "config.yaml").read_text() + f"novelty:\n  name: {detector}\n  stats_window: {window}\n")
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(
            f"- novelty={detector}\n" + ("- novelty.stats_window=null\n" if name == "rnd_all" else ""))
    labels = [line.split(" | ")[3] for line in write_report([tmp_path], None).splitlines()
              if line.startswith("| Mountain")]
    # rnd forgets by default (stats_window=25600), the autoencoder does not
    assert sorted(labels) == ["novelty=rnd", "novelty=rnd, novelty.stats_window=None", "–"]


def test_report_splits_training_speed_by_machine(tmp_path):
    fast = {**_summary(True, 10, 1000, -80.0), "machine": "CPU A (2 cores)"}
    slow = {**_summary(True, 10, 1000, -80.0), "wall_time": 40.0, "machine": "CPU B (2 cores)"}
    _run_dir(tmp_path, "a", seed=0, summary=fast)
    _run_dir(tmp_path, "b", seed=1, summary=slow)
    _run_dir(tmp_path, "c", seed=2, summary={**slow, "wall_time": 20.0})
    _run_dir(tmp_path, "d", seed=3, summary=_summary(True, 10, 500, -80.0))  # written before `machine`
    _run_dir(tmp_path, "e", seed=4, summary={**fast, "stop_reason": "interrupted"})
    text = write_report([tmp_path], None)
    assert "| CPU A (2 cores) | MountainCar-v0 | 1 | 100 |" in text  # the interrupted run is left out
    assert "| CPU B (2 cores) | MountainCar-v0 | 2 | 38 [31, 44] |" in text  # 1000/40 and 1000/20 frames/s
    assert "| not recorded | MountainCar-v0 | 1 | 50 |" in text
