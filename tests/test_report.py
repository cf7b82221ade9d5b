import pytest

from conftest import run_summary, write_run
from torchrl_novelty.analysis.report import main, wilson_interval, write_report


def _row(text, prefix="| MountainCar-v0"):
    return next(line for line in text.splitlines() if line.startswith(prefix))


def test_wilson_interval_matches_the_formula():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0


def test_report_counts_success_and_lists_unfinished_runs(tmp_path):
    write_run(tmp_path, "a", {"seed": 0}, run_summary(True, 100, 10_000, -100.0))
    write_run(tmp_path, "b", {"seed": 1}, run_summary(True, 300, 30_000, -90.0))
    write_run(tmp_path, "c", {"seed": 2}, run_summary(False, 2000, 400_000))
    write_run(tmp_path, "d", {"seed": 3}, run_summary(False, 5, 500, stop="interrupted"))
    write_run(tmp_path, "e", {"seed": 4})
    write_run(tmp_path, "f", {"env": {"id": "Acrobot-v1"}}, run_summary(True, 10, 1000, -80.0))
    text = write_report([tmp_path], tmp_path / "out.md")
    assert (tmp_path / "out.md").read_text() == text
    row = _row(text)
    low, high = wilson_interval(2, 3)
    assert f"2/3 = 67% [{100 * low:.0f}, {100 * high:.0f}]" in row
    assert "| 98% (short) |" in row  # the paper's update-timing rate, above our interval
    assert "-95.00 ± 5.00" in row  # winning score over solved runs
    assert "200 [150, 250]" in row  # episodes to solve: median [IQR]
    assert "`" + str(tmp_path / "d") + "`: interrupted" in text
    assert "`" + str(tmp_path / "e") + "`: no summary.json: running or died" in text
    assert "| Acrobot-v1 | intrinsic | update | – | 2000 ep | 1/1 = 100%" in text


def test_a_run_that_diverged_counts_as_not_solved(tmp_path):
    write_run(tmp_path, "a", {"seed": 0}, run_summary(True, 100, 10_000, -100.0))
    write_run(tmp_path, "b", {"seed": 1}, run_summary(False, 40, 8_000, stop="non_finite"))
    text = write_report([tmp_path], None)
    assert "1/2 = 50%" in _row(text) and "Runs not finished" not in text


def test_report_command_rejects_a_missing_dir(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 1
    assert "not a directory" in capsys.readouterr().err


def test_each_group_is_a_row_labelled_by_what_sets_it_apart(tmp_path):
    write_run(tmp_path, "a", summary=run_summary(True, 10, 100, -100.0), overrides=["seed=0"])
    write_run(tmp_path, "b", summary=run_summary(True, 10, 100, -100.0), overrides=["+experiment=paper", "seed=0"])
    text = write_report([tmp_path], None)
    assert "| MountainCar-v0 | intrinsic | update | – | 2000 ep | 1/1 = 100%" in text
    assert "| MountainCar-v0 | intrinsic | update | experiment=paper | 2000 ep | 1/1 = 100%" in text


def test_a_frame_cap_does_not_split_a_group_and_shows_in_the_budget_column(tmp_path):
    write_run(tmp_path, "a", summary=run_summary(True, 10, 100_000, -100.0), overrides=["seed=0"])
    write_run(tmp_path, "b", {"seed": 1, "budget": {"max_episodes": 2000, "max_frames": 100000}},
              run_summary(False, 10, 100_000, stop="max_frames"), ["seed=1", "budget.max_frames=100000"])
    assert "| – | 2000 ep; 2000 ep, 100k frames | 1/2 = 50%" in _row(write_report([tmp_path], None))


def test_paths_under_the_working_directory_are_shown_relative_to_it(tmp_path, monkeypatch):
    write_run(tmp_path / "runs", "d", {"seed": 3}, run_summary(False, 5, 500, stop="interrupted"))
    monkeypatch.chdir(tmp_path)
    text = write_report([tmp_path / "runs"], None, evaluate_episodes=100, curves=tmp_path / "figures")
    assert "Regenerate: `python -m torchrl_novelty.analysis.report runs --evaluate 100 --curves figures`" in text
    assert "- `runs/d`: interrupted" in text


def test_curves_draws_one_figure_per_env_and_links_it(tmp_path):
    runs, figures = tmp_path / "runs", tmp_path / "figures"
    for name, env, seed, solved in [("a", "MountainCar-v0", 0, True), ("b", "MountainCar-v0", 1, False),
                                    ("c", "Acrobot-v1", 0, True), ("d", "Acrobot-v1", 1, None)]:
        path = write_run(runs, name, {"env": {"id": env}, "seed": seed},
                         None if solved is None else run_summary(solved, 3, 600, -100.0 if solved else None))
        (path / "metrics.csv").write_text("episode,frames,score\n1,200,-200\n2,400,-150\n3,600,-100\n")
    assert main([str(runs), "--out", str(tmp_path / "report.md"), "--curves", str(figures)]) == 0
    assert sorted(p.name for p in figures.iterdir()) == ["curves-Acrobot-v1.png", "curves-MountainCar-v0.png"]
    text = (tmp_path / "report.md").read_text()
    assert "![MountainCar-v0 learning curves](figures/curves-MountainCar-v0.png)" in text
    assert (figures / "curves-Acrobot-v1.png").stat().st_size > 1000


@pytest.mark.parametrize("solved, verdict", [(0, "short"), (7, "matched"), (10, "beaten")])
def test_the_papers_rate_is_placed_against_our_interval(tmp_path, solved, verdict):
    for seed in range(10):  # CartPole, update: the paper's 60%
        write_run(tmp_path, f"s{seed}", {"env": {"id": "CartPole-v1"}, "seed": seed},
                  run_summary(seed < solved, 10, 100, 500.0 if seed < solved else None))
    assert f"| 60% ({verdict}) |" in _row(write_report([tmp_path], None), "| CartPole")


def test_the_papers_rate_is_not_compared_with_runs_at_another_threshold(tmp_path):
    for seed in range(3):  # the authors' notebooks' Acrobot threshold; the paper's rate is at -100
        write_run(tmp_path, f"s{seed}", {"env": {"id": "Acrobot-v1"}, "seed": seed},
                  {**run_summary(seed > 0, 10, 100, -90.0 if seed else None), "threshold": -92.0},
                  ["env.threshold=-92"])
    assert "| 2/3 = 67% [21, 94] | 100% (at -100, not compared) |" in _row(write_report([tmp_path], None), "| Acrobot")


def test_runs_still_going_at_another_threshold_are_not_compared_either(tmp_path):
    write_run(tmp_path, "s0", {"env": {"id": "Acrobot-v1", "threshold": -92.0}}, None, ["env.threshold=-92"])
    assert "| 100% (at -100, not compared) |" in _row(write_report([tmp_path], None), "| Acrobot")


def test_the_papers_numbers_stand_beside_the_autoencoder_only(tmp_path):
    write_run(tmp_path, "rnd", {"novelty": {"name": "rnd"}}, run_summary(True, 10, 100, -100.0))
    assert "| 1/1 = 100% [21, 100] | – | – | -100.00 ± 0.00 | – |" in _row(write_report([tmp_path], None))


def test_episodes_and_frames_to_solve_keep_their_quartiles_exact(tmp_path):
    for seed, episodes in enumerate([23, 24, 25]):
        write_run(tmp_path, str(seed), {"seed": seed}, run_summary(True, episodes, 100 * episodes + 50, -100.0))
    row = _row(write_report([tmp_path], None))
    assert "| 24 [23.5, 24.5] | 2450 [2400, 2500] |" in row  # rounded half to even: 24 [24, 24]


def test_report_splits_training_speed_by_machine(tmp_path):
    fast = {**run_summary(True, 10, 1000, -80.0), "machine": "CPU A (2 cores)"}
    slow = {**run_summary(True, 10, 1000, -80.0), "wall_time": 40.0, "machine": "CPU B (2 cores)"}
    write_run(tmp_path, "a", {"seed": 0}, fast)
    write_run(tmp_path, "b", {"seed": 1}, slow)
    write_run(tmp_path, "c", {"seed": 2}, {**slow, "wall_time": 20.0})
    write_run(tmp_path, "d", {"seed": 3}, run_summary(True, 10, 500, -80.0))  # written before `machine`
    write_run(tmp_path, "e", {"seed": 4}, {**fast, "stop_reason": "interrupted"})
    write_run(tmp_path, "f", {"seed": 5}, {**fast, "wall_time": 30.0, "eval_wall_time": 20.0})  # 10 s of training
    text = write_report([tmp_path], None)
    assert "| CPU A (2 cores) | MountainCar-v0 | 2 | 100 [100, 100] |" in text  # the interrupted run is left out
    assert "| CPU B (2 cores) | MountainCar-v0 | 2 | 38 [31, 44] |" in text  # 1000/40 and 1000/20 frames/s
    assert "| not recorded | MountainCar-v0 | 1 | 50 |" in text


def test_greedy_solved_stands_beside_success_with_its_interval_and_frames(tmp_path):
    def summary(first_win, greedy_frames, frames):
        return {**run_summary(first_win is not None, 40, frames, -100.0 if first_win else None,
                              stop="greedy_solved" if greedy_frames else "max_episodes"),
                "first_win_episode": first_win and first_win // 100, "first_win_frames": first_win,
                "greedy_solved": greedy_frames is not None, "greedy_solved_frames": greedy_frames}

    write_run(tmp_path, "a", {"seed": 0}, summary(1000, 3000, 3000))
    write_run(tmp_path, "b", {"seed": 1}, summary(2000, 5000, 5000))
    write_run(tmp_path, "c", {"seed": 2}, summary(3000, None, 8000))  # its budget ran out past its first win
    write_run(tmp_path, "d", {"seed": 3}, run_summary(True, 10, 900, -100.0))  # no evaluation during training
    row = _row(write_report([tmp_path], None))
    low, high = wilson_interval(2, 3)
    assert f"| 4/4 = 100% [51, 100] | 98% (matched) | 2/3 = 67% [{100 * low:.0f}, {100 * high:.0f}] |" in row
    # episodes and frames to the first win, whatever the run went on to
    assert "| 15 [10, 22.5] | 1500 [975, 2250] | 4000 [3500, 4500] |" in row


def test_greedy_solved_runs_that_were_not_confirmed_are_counted_and_named(tmp_path):
    summary = {**run_summary(True, 40, 4000, -100.0, stop="greedy_solved"), "greedy_solved": True,
               "greedy_solved_frames": 4000}
    write_run(tmp_path, "a", {"seed": 0}, summary)
    write_run(tmp_path, "b", {"seed": 1, "eval": {"confirm_episodes": None}}, summary)  # or made before it existed
    assert "| 2/2 = 100% [34, 100] (1 unconfirmed) |" in _row(write_report([tmp_path], None))


def test_runs_without_evaluation_during_training_show_no_greedy_solved_share(tmp_path):
    write_run(tmp_path, "a", {"seed": 0}, run_summary(True, 100, 10_000, -100.0))
    assert "| 1/1 = 100% [21, 100] | 98% (matched) | – |" in _row(write_report([tmp_path], None))


def test_best_pt_evaluations_show_beside_the_winners_and_count_above_the_threshold(tmp_path):
    import json

    def greedy(seed, best_mean):
        summary = {**run_summary(True, 40, 4000, -100.0), "greedy_solved": best_mean > -110, "greedy_solved_frames": 4000}
        path = write_run(tmp_path, f"s{seed}", {"seed": seed}, summary)
        (path / "eval_best.json").write_text(json.dumps({"mean": best_mean, "above_threshold": best_mean > -110}))

    greedy(0, -100.0)
    greedy(1, -130.0)
    write_run(tmp_path, "s2", {"seed": 2}, run_summary(True, 10, 900, -100.0))  # no evaluation during training
    assert _row(write_report([tmp_path], None)).endswith("| – | -115.0 ± 15.0; 1/2 above |")
    assert _row(write_report([tmp_path / "s2"], None)).endswith("| – | – |")
