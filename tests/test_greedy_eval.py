import random

import numpy as np
import pytest
import torch

from conftest import TINY, make_config
from torchrl_novelty.app.callbacks import Callback
from torchrl_novelty.app.checkpoint import load_checkpoint, save_checkpoint
from torchrl_novelty.app.evaluate import evaluate
from torchrl_novelty.app.greedy_eval import COLUMNS, TRAINING_EVAL_SEED_OFFSET, rng_untouched
from torchrl_novelty.app.metrics import read_metrics
from torchrl_novelty.app.rundir import BEST_FILE, GREEDY_EVAL_FILE, buffer_dirs
from torchrl_novelty.app.train import train

EVAL = ("eval.every=30", "eval.episodes=2")


def _cartpole(*overrides):
    return make_config("env=cartpole", *TINY, "logger.backend=none", *overrides)


def _files(run_dir):
    return {path.name for path in run_dir.iterdir() if not path.name.startswith("buffer-")}


def test_evaluation_changes_nothing_of_the_training(tmp_path, monkeypatch):
    import torchrl_novelty.app.greedy_eval as greedy_eval_module

    play = greedy_eval_module.greedy_returns

    def drawing(*args):  # an evaluation that draws from every generator the training draws from
        torch.rand(1), random.random(), np.random.rand()
        return play(*args)

    monkeypatch.setattr(greedy_eval_module, "greedy_returns", drawing)
    on = train(_cartpole("budget.max_episodes=6", *EVAL), tmp_path / "on")
    off = train(_cartpole("budget.max_episodes=6", "eval.every=null"), tmp_path / "off")
    assert on["greedy_evaluations"] >= 3 and off["greedy_evaluations"] == 0
    assert (tmp_path / "on" / "metrics.csv").read_text() == (tmp_path / "off" / "metrics.csv").read_text()
    assert _files(tmp_path / "on") - _files(tmp_path / "off") == {GREEDY_EVAL_FILE, BEST_FILE}
    last_on, last_off = (load_checkpoint(tmp_path / name / "last.pt") for name in ("on", "off"))
    assert torch.equal(last_on["rng"]["torch"], last_off["rng"]["torch"])
    assert last_on["rng"]["python"] == last_off["rng"]["python"]
    assert {k: v for k, v in on.items() if "greedy" in k} != {k: v for k, v in off.items() if "greedy" in k}
    assert off["greedy_solved"] is None and off["best_greedy_mean"] is None


def test_an_evaluation_leaves_torch_random_and_numpy_where_they_were():
    torch.manual_seed(1), random.seed(1), np.random.seed(1)
    expected = torch.rand(2), random.random(), np.random.rand()
    torch.manual_seed(1), random.seed(1), np.random.seed(1)
    with rng_untouched():
        torch.rand(5), random.random(), np.random.rand(5)
    got = torch.rand(2), random.random(), np.random.rand()
    assert torch.equal(got[0], expected[0]) and got[1:] == expected[1:]


def test_a_row_per_evaluation_and_best_pt_plays_back_its_mean(tmp_path):
    summary = train(_cartpole("budget.max_episodes=6", *EVAL), tmp_path)
    rows = read_metrics(tmp_path / GREEDY_EVAL_FILE)
    assert list(rows[0]) == list(COLUMNS) and len(rows) == summary["greedy_evaluations"]
    assert [int(r["frames"]) for r in rows] == list(range(30, summary["frames"] + 1, 30))
    means = [float(r["mean"]) for r in rows]
    assert [float(r["best_mean"]) for r in rows] == [max(means[:i + 1]) for i in range(len(means))]
    assert summary["best_greedy_mean"] == max(means)
    best = load_checkpoint(tmp_path / BEST_FILE)
    assert best["kind"] == "policy" and best["frames"] == summary["best_greedy_frames"]
    # loadable like winner.pt; its own evaluation episodes give back the mean it was kept for
    replay = evaluate(tmp_path / BEST_FILE, episodes=2, seed=TRAINING_EVAL_SEED_OFFSET)
    assert replay["mean"] == summary["best_greedy_mean"]
    assert evaluate(tmp_path / BEST_FILE, episodes=2)["episodes"] == 2  # held-out episodes by default


def test_best_pt_is_evaluated_once_on_fresh_episodes_and_cached_beside_it(tmp_path):
    from torchrl_novelty.app.evaluate import cached_evaluation
    from torchrl_novelty.app.rundir import EVAL_BEST_FILE

    train(_cartpole("budget.max_episodes=6", *EVAL), tmp_path)
    fresh = cached_evaluation(tmp_path, episodes=3, policy="best")
    assert fresh == {k: v for k, v in evaluate(tmp_path / BEST_FILE, episodes=3).items() if k != "returns"} | \
        {"best_sha256": fresh["best_sha256"]}  # evaluate's held-out seeds, not the selection's
    assert fresh["checkpoint"].endswith(BEST_FILE) and (tmp_path / EVAL_BEST_FILE).is_file()
    assert not (tmp_path / "eval.json").exists()  # the winner's cache is apart
    (tmp_path / BEST_FILE).unlink()  # a clone without checkpoints reads the cache as it is
    assert cached_evaluation(tmp_path, episodes=100, policy="best") == fresh
    with pytest.raises(ValueError, match="temperature must be None \\(greedy\\) for the best; got 'winning'"):
        cached_evaluation(tmp_path, temperature="winning", policy="best")


def test_a_killed_run_with_evaluation_resumes_as_if_never_stopped(tmp_path):
    cfg = _cartpole("budget.max_episodes=8", "logger.checkpoint_every=3", "eval.every=20", "eval.episodes=2")
    whole = train(cfg, tmp_path / "whole")

    class KilledInEpisode5(Callback):
        def on_episode_end(self, agent, row):
            if row["episode"] == 5:
                raise KeyboardInterrupt("SIGKILL after the checkpoint of episode 3")

    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "cut", callbacks=[KilledInEpisode5()])
    cut = tmp_path / "cut"
    checkpoint_frames = load_checkpoint(cut / "last.pt")["progress"]["frames"]
    assert int(read_metrics(cut / GREEDY_EVAL_FILE)[-1]["frames"]) > checkpoint_frames  # rows the resume must drop
    best = load_checkpoint(cut / BEST_FILE)
    save_checkpoint(cut / BEST_FILE, {**best, "frames": 10**9})  # as a best.pt kept after the checkpoint
    resumed = train(make_config("env=cartpole", *TINY, f"resume={cut}"), tmp_path / "ignored")
    for name in ("metrics.csv", GREEDY_EVAL_FILE):
        assert (cut / name).read_text() == (tmp_path / "whole" / name).read_text()
    deterministic = {k: v for k, v in whole.items() if k not in ("wall_time", "eval_wall_time", "provenance")}
    assert {k: v for k, v in resumed.items() if k in deterministic} == deterministic
    best, best_whole = load_checkpoint(cut / BEST_FILE), load_checkpoint(tmp_path / "whole" / BEST_FILE)
    assert best["frames"] == best_whole["frames"] == whole["best_greedy_frames"]
    assert all(torch.equal(best["actor"][k], best_whole["actor"][k]) for k in best_whole["actor"])


def test_greedy_solved_trains_past_the_first_win_until_a_greedy_mean_is_above_the_threshold(tmp_path):
    # an untrained greedy CartPole policy lasts about 9 steps: above 8, at the first evaluation (frame 60)
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=8", *TINY, "eval.every=60",
                      "eval.episodes=2", "stop=greedy_solved")
    summary = train(cfg, tmp_path)
    assert summary["stop_reason"] == "greedy_solved" and summary["solved"] and summary["greedy_solved"]
    assert summary["first_win_frames"] < summary["greedy_solved_frames"] == summary["frames"] == 60
    winner = load_checkpoint(tmp_path / "winner.pt")  # the paper's winner, kept as it would have ended the run
    assert (summary["first_win_episode"], summary["first_win_frames"]) == (winner["episode"], winner["frames"])
    assert summary["winning_score"] == winner["score"] > 8
    assert (tmp_path / BEST_FILE).is_file() and buffer_dirs(tmp_path) == []  # it does not continue
    again = train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=8", *TINY, f"resume={tmp_path}"),
                  tmp_path, budget={"max_episodes": 3000})
    assert again == summary


def test_an_evaluation_above_the_threshold_is_confirmed_on_fresh_starts_before_it_counts(tmp_path, monkeypatch):
    import torchrl_novelty.app.greedy_eval as greedy_eval_module

    played = []

    def returns(actor, env, episodes):  # the 2-episode evaluations pass; the 5-episode confirmations only from frame 120
        played.append(episodes)
        passing = episodes == 2 or len(played) >= 5
        return [10.0 if passing else 5.0] * episodes

    monkeypatch.setattr(greedy_eval_module, "greedy_returns", returns)
    overrides = ["env=gym", "env.id=CartPole-v1", "env.threshold=8", *TINY, "eval.every=30", "eval.episodes=2",
                 "stop=greedy_solved"]
    summary = train(make_config(*overrides, "eval.confirm_episodes=5"), tmp_path)
    # frames 30 and 60: evaluation above 8, confirmation below; frame 90: both above
    assert played == [2, 5, 2, 5, 2, 5] and summary["greedy_confirmations"] == 3
    assert summary["greedy_solved_frames"] == summary["frames"] == 90 and summary["greedy_solved_confirmed_mean"] == 10
    assert [float(r["mean"]) for r in read_metrics(tmp_path / GREEDY_EVAL_FILE)] == [10.0, 10.0, 10.0]
    played.clear()
    alone = train(make_config(*overrides, "eval.confirm_episodes=null"), tmp_path / "alone")
    assert played == [2] and alone["greedy_solved_frames"] == 30 and alone["greedy_confirmations"] == 0


def test_a_checkpoint_from_before_confirmations_resumes_without_them(tmp_path):
    from omegaconf import OmegaConf

    from torchrl_novelty.app.resume import resumed_config

    train(_cartpole("budget.max_episodes=2", *EVAL), tmp_path)
    checkpoint = load_checkpoint(tmp_path / "last.pt")
    config = OmegaConf.create(checkpoint["config"])
    del config.eval["confirm_episodes"]
    save_checkpoint(tmp_path / "last.pt", {**checkpoint, "config": OmegaConf.to_yaml(config)})
    saved, _ = resumed_config(tmp_path, {"max_episodes": 3})
    assert saved.eval.confirm_episodes is None  # what the code did before the key existed
    assert train(make_config("env=cartpole", *TINY, f"resume={tmp_path}"), tmp_path, budget={"max_episodes": 3})[
        "episodes"] == 3


def test_the_papers_stop_rule_ends_at_the_first_win_and_records_both_outcomes(tmp_path):
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=8", *TINY, "eval.every=1", "eval.episodes=2")
    summary = train(cfg, tmp_path)
    assert summary["stop_reason"] == "solved" and summary["frames"] == summary["first_win_frames"]
    assert summary["episodes"] == summary["first_win_episode"]
    assert summary["greedy_solved"] and summary["greedy_solved_frames"] <= summary["frames"]
