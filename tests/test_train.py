import json
import os
import random
import signal

import pytest
import torch

from conftest import TINY, make_config
from torchrl_novelty.app.rundir import RunDirInUse, buffer_dirs, run_dir_lock
from torchrl_novelty.app.checkpoint import load_checkpoint
from torchrl_novelty.app.config import ConfigError
from torchrl_novelty.detectors import AutoEncoder
from torchrl_novelty.app.evaluate import evaluate
from torchrl_novelty.app.metrics import METRICS, cpu_model, read_metrics
from torchrl_novelty.app.agent import finished_episodes
from torchrl_novelty.app.callbacks import Callback
from torchrl_novelty.app.train import NonFiniteError, train


class KilledAtTheFirstFrame(Callback):
    """As a SIGKILL or a second Ctrl-C: training aborts (here at its first frame), with no checkpoint."""

    def __init__(self, why: str) -> None:
        self.why = why

    def on_frames(self, agent):
        raise KeyboardInterrupt(self.why)


def test_outputs_exist_and_parse(tiny_cfg, tmp_path):
    summary = train(tiny_cfg("budget.max_episodes=3"), tmp_path)
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    assert summary["episodes"] == 3 and summary["stop_reason"] == "max_episodes" and not summary["solved"]
    capability = torch.backends.cpu.get_cpu_capability()  # AVX2, AVX512, ...: same CPU name, other speed
    assert summary["machine"] == cpu_model() and summary["machine"].endswith(f"cores, {capability})")
    rows = read_metrics(tmp_path / "metrics.csv")
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert set(rows[0]) == set(METRICS)
    assert int(rows[-1]["frames"]) == summary["frames"]
    assert sum(int(r["length"]) for r in rows) == summary["frames"]
    assert float(rows[0]["temperature"]) == pytest.approx(1.0 - 1e-5 * int(rows[0]["frames"]), abs=1e-6)
    assert len(read_metrics(tmp_path / "timing.csv")) == 3
    assert (tmp_path / "config.yaml").is_file()
    assert list((tmp_path / "logs").rglob("*.csv"))  # the TorchRL CSV logger
    last = load_checkpoint(tmp_path / "last.pt")
    assert last["kind"] == "training" and last["progress"]["episode"] == 3
    assert [path.name for path in buffer_dirs(tmp_path)] == [last["buffer"]]  # stopped by its budget: it can continue


def test_a_run_starts_the_same_whether_building_its_env_draws_from_random_or_not(tiny_cfg, tmp_path, monkeypatch):
    # a process's first env build imports modules that draw from ``random`` (stable-baselines3 pulls in rich)
    import torchrl_novelty.app.builders as builders

    train(tiny_cfg("budget.max_episodes=2"), tmp_path / "plain")
    make_env = builders.make_env

    def drawing(*args, **kwargs):
        random.random()
        return make_env(*args, **kwargs)

    monkeypatch.setattr(builders, "make_env", drawing)
    train(tiny_cfg("budget.max_episodes=2"), tmp_path / "drawn")
    plain, drawn = (load_checkpoint(tmp_path / name / "last.pt") for name in ("plain", "drawn"))
    assert plain["rng"]["python"] == drawn["rng"]["python"]


def test_training_starts_once_the_buffer_holds_a_batch(tiny_cfg, tmp_path):
    summary = train(tiny_cfg("budget.max_episodes=2"), tmp_path)
    assert summary["updates"] == summary["frames"] - 16 + 1


def test_updates_per_batch_sets_the_update_to_data_ratio(tiny_cfg, tmp_path):
    cfg = tiny_cfg("budget.max_frames=64", "collector.frames_per_batch=8", "collector.updates_per_batch=2")
    summary = train(cfg, tmp_path)
    assert summary["frames"] == 64 and summary["stop_reason"] == "max_frames"
    assert summary["updates"] == 2 * (64 - 16) // 8 + 2


def test_same_seed_gives_identical_metrics(tiny_cfg, tmp_path):
    cfg = tiny_cfg("budget.max_episodes=4", "seed=3")
    train(cfg, tmp_path / "a")
    train(cfg, tmp_path / "b")
    first = (tmp_path / "a" / "metrics.csv").read_text()
    assert first == (tmp_path / "b" / "metrics.csv").read_text()
    train(tiny_cfg("budget.max_episodes=4", "seed=4"), tmp_path / "c")
    assert first != (tmp_path / "c" / "metrics.csv").read_text()


@pytest.mark.parametrize("reward", ["intrinsic", "dual"])
def test_bf16_precision_trains_with_fp32_losses_and_changes_the_numbers(tiny_cfg, tmp_path, reward):
    fp32 = tiny_cfg("budget.max_episodes=3", f"reward={reward}")
    train(fp32, tmp_path / "fp32")
    train(tiny_cfg("budget.max_episodes=3", f"reward={reward}", "perf.precision=bf16"), tmp_path / "bf16")
    rows = {name: read_metrics(tmp_path / name / "metrics.csv") for name in ("fp32", "bf16")}
    assert all(r["loss_dqn"] and torch.isfinite(torch.tensor(float(r["loss_dqn"]))) for r in rows["bf16"])
    assert [r["loss_dqn"] for r in rows["fp32"]] != [r["loss_dqn"] for r in rows["bf16"]]


def test_stop_rule_saves_the_winner_at_the_first_episode_above_threshold(tmp_path):
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", *TINY)
    summary = train(cfg, tmp_path)
    rows = read_metrics(tmp_path / "metrics.csv")
    assert summary["solved"] and summary["stop_reason"] == "solved"
    assert float(rows[-1]["score"]) > 20 and all(float(r["score"]) <= 20 for r in rows[:-1])
    assert summary["winning_score"] == float(rows[-1]["score"]) and summary["episodes"] == len(rows)
    winner = torch.load(tmp_path / "winner.pt", weights_only=True)
    assert winner["kind"] == "policy" and winner["episode"] == len(rows)
    assert "stats.count" in winner["novelty"] and any(k.endswith("weight") for k in winner["actor"])


def test_a_fresh_run_in_a_used_dir_leaves_nothing_of_the_earlier_run_for_its_own(tmp_path, monkeypatch):
    import torchrl_novelty.app.evaluate as evaluate_module

    def cartpole(threshold, *overrides):
        return make_config("env=gym", "env.id=CartPole-v1", f"env.threshold={threshold}", *TINY, "logger.backend=csv",
                           *overrides)

    assert train(cartpole(20), tmp_path)["solved"]
    evaluate_module.cached_evaluation(tmp_path, episodes=2)
    assert not train(cartpole(1000, "budget.max_episodes=2"), tmp_path)["solved"]
    assert not (tmp_path / "winner.pt").exists()  # evaluate and the plots took it for this run's
    (score_log,) = (tmp_path / "logs").glob("*/scalars/score.csv")
    assert len(score_log.read_text().splitlines()) == 2  # this run's two episodes, not the earlier run's too
    played = []
    monkeypatch.setattr(evaluate_module, "evaluate", lambda *a, **k: played.append(k) or evaluate(*a, **k))
    assert train(cartpole(25), tmp_path)["solved"]
    evaluate_module.cached_evaluation(tmp_path, episodes=2)
    assert played  # the earlier winner's cached evaluation was not served for this one


def test_a_continuing_run_has_no_summary_until_it_ends(tmp_path):
    train(make_config("env=cartpole", *TINY, "budget.max_episodes=1"), tmp_path)
    seen = []

    class LookAtTheSummary(Callback):
        def on_episode_end(self, agent, row):
            seen.append((tmp_path / "summary.json").exists())

    train(make_config("env=cartpole", *TINY, f"resume={tmp_path}"), tmp_path, budget={"max_episodes": 2},
          callbacks=[LookAtTheSummary()])
    assert seen == [False]  # the report took the earlier max_episodes summary for the outcome of a running run
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 2


def test_a_finished_run_whose_continuation_died_gets_its_summary_back(tmp_path):
    first = train(make_config("env=cartpole", *TINY, "budget.max_episodes=1"), tmp_path)
    with pytest.raises(KeyboardInterrupt):
        train(make_config("env=cartpole", *TINY, f"resume={tmp_path}"), tmp_path, budget={"max_episodes": 3},
              callbacks=[KilledAtTheFirstFrame("SIGINT after a stop request: stopping without a checkpoint")])
    assert not (tmp_path / "summary.json").exists()
    again = train(make_config("env=cartpole", *TINY, f"resume={tmp_path}"), tmp_path)  # under its own budget
    assert {k: v for k, v in again.items() if k != "machine"} == {k: v for k, v in first.items() if k != "machine"}


def test_a_fresh_run_that_dies_in_a_used_dir_leaves_no_state_of_the_earlier_run(tmp_path):
    import torchrl_novelty.app.evaluate as evaluate_module

    train(make_config("env=cartpole", *TINY, "budget.max_episodes=1"), tmp_path, overrides=["budget.max_episodes=1"])
    (tmp_path / "winner.pt").write_bytes((tmp_path / "last.pt").read_bytes())  # as if it had solved
    evaluate_module.cached_evaluation(tmp_path, episodes=1)
    assert buffer_dirs(tmp_path) and (tmp_path / "eval.json").is_file()

    with pytest.raises(KeyboardInterrupt):
        train(make_config("env=cartpole", *TINY, "env.threshold=1000"), tmp_path,
              callbacks=[KilledAtTheFirstFrame("killed before its first checkpoint")])
    left = {path.name for path in tmp_path.iterdir()}
    assert not left & {"last.pt", "winner.pt", "summary.json", "eval.json", "overrides.yaml"}, left
    assert not buffer_dirs(tmp_path)  # train() was given no overrides: the earlier run's are not this one's
    # resume=auto started afresh; with the earlier run's last.pt it failed on its missing winner.pt
    summary = train(make_config("env=cartpole", *TINY, "env.threshold=1000", "budget.max_episodes=1",
                                "resume=auto"), tmp_path)
    assert summary["episodes"] == 1 and not summary["solved"]


def test_a_fresh_run_whose_build_fails_leaves_the_earlier_run_as_it_was(tmp_path, monkeypatch):
    import torchrl_novelty.app.agent as agent_module

    train(make_config("env=cartpole", *TINY, "budget.max_episodes=1"), tmp_path, overrides=["budget.max_episodes=1"])
    assert buffer_dirs(tmp_path)
    before = {path.relative_to(tmp_path): path.read_bytes() for path in tmp_path.rglob("*") if path.is_file()}

    def failing_build(*args, **kwargs):
        raise RuntimeError("out of memory")

    monkeypatch.setattr(agent_module, "build", failing_build)
    with pytest.raises(RuntimeError, match="out of memory"):
        train(make_config("env=cartpole", *TINY, "env.threshold=1000"), tmp_path, overrides=["env.threshold=1000"])
    assert {path.relative_to(tmp_path): path.read_bytes() for path in tmp_path.rglob("*") if path.is_file()} == before


def test_a_continuation_that_cannot_load_its_buffer_keeps_the_finished_summary(tmp_path):
    first = train(make_config("env=cartpole", *TINY, "budget.max_episodes=1"), tmp_path)
    (buffer,) = buffer_dirs(tmp_path)
    for path in buffer.rglob("*metadata.json"):
        path.unlink()  # a partly copied run dir
    with pytest.raises(FileNotFoundError):
        train(make_config("env=cartpole", *TINY, f"resume={tmp_path}"), tmp_path, budget={"max_episodes": 2})
    assert json.loads((tmp_path / "summary.json").read_text()) == first


@pytest.mark.parametrize("timing, stored", [("stored", True), ("update", False)])
def test_stored_timing_stores_the_reward_and_update_recomputes_it(tiny_cfg, tmp_path, timing, stored):
    seen = {}

    class Spy(Callback):
        def on_update(self, agent, losses):
            parts = agent.parts
            seen["stored"] = ("next", "intrinsic_reward") in parts.buffer.storage[:1].keys(True)
            if not stored:  # a sampled batch's reward is the current detector's, with the statistics as they are now
                batch = parts.buffer.sample()
                rescored = parts.episode_scorer(batch.clone())  # frozen; shares the detector and statistics
                seen["current"] = torch.equal(batch["next", "intrinsic_reward"], rescored["next", "intrinsic_reward"])

    train(tiny_cfg("budget.max_episodes=2", f"timing={timing}"), tmp_path, callbacks=[Spy()])
    assert seen["stored"] == stored
    assert seen.get("current", True)


def test_non_finite_novelty_stops_with_where_and_when_after_a_checkpoint(tiny_cfg, tmp_path, monkeypatch):
    monkeypatch.setattr(AutoEncoder, "novelty", lambda self, obs: torch.full((*obs.shape[:-1], 1), float("nan")))
    with pytest.raises(NonFiniteError, match=r"non-finite intrinsic reward at frame 16 \(update 1\).*last.pt"):
        train(tiny_cfg("budget.max_episodes=5"), tmp_path)
    assert load_checkpoint(tmp_path / "last.pt")["progress"]["stop_reason"] == "non_finite"
    assert json.loads((tmp_path / "summary.json").read_text())["stop_reason"] == "non_finite"


def test_a_diverged_run_is_not_resumed_and_keeps_its_outcome(tiny_cfg, tmp_path, monkeypatch):
    monkeypatch.setattr(AutoEncoder, "novelty", lambda self, obs: torch.full((*obs.shape[:-1], 1), float("nan")))
    with pytest.raises(NonFiniteError):
        train(tiny_cfg("budget.max_episodes=5"), tmp_path)
    summary = (tmp_path / "summary.json").read_text()
    monkeypatch.undo()
    with pytest.raises(NonFiniteError, match=r"diverged at frame 16 \(stop_reason non_finite\); there is nothing to resume"):
        train(tiny_cfg("budget.max_episodes=5", f"resume={tmp_path}"), tmp_path / "ignored")
    assert (tmp_path / "summary.json").read_text() == summary


def test_weights_that_diverge_stop_the_run_where_the_policy_meets_them(tiny_cfg, tmp_path):
    with pytest.raises(NonFiniteError, match=r"non-finite action values at frame \d+ \(after update \d+\).*last.pt"):
        train(tiny_cfg("budget.max_episodes=5", "agent.lr=1e30"), tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["stop_reason"] == "non_finite"


def test_a_win_by_an_episode_longer_than_the_buffer_keeps_the_states_the_buffer_holds(tmp_path):
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=5", *TINY, "buffer.size=8", "buffer.batch_size=4")
    summary = train(cfg, tmp_path)
    assert summary["solved"]
    states = torch.load(tmp_path / "winner.pt", weights_only=True)["states"]
    assert states["winning"].shape == (8, 4) and states["other"].shape == (0, 4)


def _chain_config(**overrides):
    settings = {
        "env": "gym", "env.id": "ChainTest-v0", "env.threshold": 0.5, "reward": "intrinsic", "seed": 0,
        "agent.hidden": "[32]", "novelty.hidden": "[16]", "buffer.batch_size": 32, "buffer.size": 5000,
        "agent.lr": 1e-3, "novelty.lr": 1e-3, "exploration.init_temperature": 0.2,
        "exploration.min_temperature": 0.05, "budget.max_episodes": 60, "logger.progress": "false",
        "logger.backend": "none", **overrides,
    }
    return make_config(*(f"{key}={value}" for key, value in settings.items()))


def test_a_run_its_frame_cap_stopped_at_an_episode_end_continues_as_if_started_with_a_larger_cap(tmp_path):
    # uniform actions rarely reach the chain's end: every episode runs its 50 steps, and nothing is solved
    chain = {"env.threshold": 2.0, "exploration.init_temperature": 1e6, "exploration.min_temperature": 1e6,
             "budget.max_episodes": 2000}
    whole = train(_chain_config(**chain, **{"budget.max_frames": 200}), tmp_path / "whole")
    capped = train(_chain_config(**chain, **{"budget.max_frames": 100}), tmp_path / "capped")
    assert capped["stop_reason"] == "max_frames" and capped["episodes"] == 2
    summary = train(_chain_config(**chain, resume=tmp_path / "capped"), tmp_path / "ignored", budget={"max_frames": 200})
    assert (summary["episodes"], summary["frames"], summary["stop_reason"]) == (4, 200, "max_frames") == \
        (whole["episodes"], whole["frames"], whole["stop_reason"])
    assert (tmp_path / "capped" / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()
    assert not (tmp_path / "ignored").exists()


def test_intrinsic_dqn_reaches_states_a_random_policy_does_not(tmp_path):
    """On a 30-state sparse chain, novelty alone drives the agent to the far end; chance does not."""
    # An untrained policy: uniform actions (huge temperature), and no update ever (batch > budget).
    uniform = _chain_config(**{"exploration.init_temperature": 1e6, "exploration.min_temperature": 1e6,
                               "buffer.batch_size": 5000})
    assert not train(uniform, tmp_path / "uniform")["solved"]
    # Seeded, but floating point differs across CPUs: of three seeds (each solved here but seed 1,
    # in 3 to 43 episodes), at least one must solve.
    summaries = []
    for seed in (0, 2, 1):
        summaries.append(train(_chain_config(seed=seed), tmp_path / f"novelty{seed}"))
        if summaries[-1]["solved"]:
            break
    assert summaries[-1]["solved"], summaries


def test_resume_from_a_checkpoint_that_does_not_fit_is_explained(tiny_cfg, tmp_path):
    from torchrl_novelty.app.checkpoint import CheckpointError, save_checkpoint

    train(tiny_cfg("budget.max_episodes=1"), tmp_path)
    last = load_checkpoint(tmp_path / "last.pt")
    last["progress"]["stop_reason"] = "interrupted"
    last["state"]["dqn_loss"] = {"foreign.weight": torch.zeros(1)}
    save_checkpoint(tmp_path / "last.pt", last)
    with pytest.raises(CheckpointError, match="does not fit the model its config builds"):
        train(tiny_cfg(f"resume={tmp_path}"), tmp_path / "ignored", budget={"max_episodes": 2})


def test_resume_with_a_buffer_from_another_save_is_explained(tiny_cfg, tmp_path):
    import shutil

    from torchrl_novelty.app.checkpoint import CheckpointError

    train(tiny_cfg("budget.max_episodes=1"), tmp_path / "one")
    train(tiny_cfg("budget.max_episodes=2"), tmp_path / "two")
    [one], [two] = buffer_dirs(tmp_path / "one"), buffer_dirs(tmp_path / "two")
    shutil.rmtree(one)
    shutil.copytree(two, one)  # as a buffer/ and a last.pt of two saves (possible before saves were paired)
    with pytest.raises(CheckpointError, match="they come from two different saves"):
        train(tiny_cfg(f"resume={tmp_path / 'one'}"), tmp_path / "ignored", budget={"max_episodes": 3})


def test_a_buffer_left_by_a_cut_off_save_is_ignored_and_removed(tiny_cfg, tmp_path):
    import shutil

    train(tiny_cfg("budget.max_episodes=1"), tmp_path / "one")
    train(tiny_cfg("budget.max_episodes=2"), tmp_path / "two")
    shutil.copytree(buffer_dirs(tmp_path / "two")[0], tmp_path / "one" / "buffer-cut")  # its last.pt never came
    train(tiny_cfg(f"resume={tmp_path / 'one'}"), tmp_path / "ignored", budget={"max_episodes": 2})
    assert (tmp_path / "one" / "metrics.csv").read_text() == (tmp_path / "two" / "metrics.csv").read_text()
    assert [path.name for path in buffer_dirs(tmp_path / "one")] == [load_checkpoint(tmp_path / "one" / "last.pt")["buffer"]]


def test_a_run_dir_another_run_is_training_in_is_refused_before_anything_is_written(tiny_cfg, tmp_path):
    with run_dir_lock(tmp_path), pytest.raises(RunDirInUse, match=f"{tmp_path} is in use by another run"):
        train(tiny_cfg("budget.max_episodes=1"), tmp_path, overrides=["seed=7"])
    assert sorted(path.name for path in tmp_path.iterdir()) == [".lock"]


def test_resume_of_a_dir_without_a_checkpoint_is_refused_naming_it(tiny_cfg, tmp_path):
    with pytest.raises(FileNotFoundError, match=f"^no checkpoint at {tmp_path / 'none' / 'last.pt'}$"):
        train(tiny_cfg(f"resume={tmp_path / 'none'}"), tmp_path)


def test_resume_auto_starts_fresh_then_skips_a_finished_run(tiny_cfg, tmp_path):
    first = train(tiny_cfg("budget.max_episodes=2", "resume=auto"), tmp_path)
    assert first["episodes"] == 2
    again = train(tiny_cfg("budget.max_episodes=2", "resume=auto"), tmp_path)
    assert again == first  # already finished: nothing redone
    assert train(tiny_cfg("resume=auto"), tmp_path, budget={"max_episodes": 2}) == first  # nor at the same budget


def test_resume_auto_continues_an_interrupted_run(tiny_cfg, tmp_path, monkeypatch):
    import torchrl_novelty.app.train as train_module

    class StopAfterTwoEpisodes(train_module.StopRequest):
        @property
        def requested(self):
            metrics = tmp_path / "metrics.csv"  # polled from before the run starts
            return metrics.is_file() and len(metrics.read_text().splitlines()) > 2

        @requested.setter
        def requested(self, value):
            pass

    monkeypatch.setattr(train_module, "StopRequest", StopAfterTwoEpisodes)
    assert train(tiny_cfg("budget.max_episodes=4", "resume=auto"), tmp_path)["stop_reason"] == "interrupted"
    monkeypatch.undo()
    with pytest.raises(ConfigError, match="is at episode 2, frame .*, past the budget given \\(max_episodes=2, "):
        train(tiny_cfg("resume=auto"), tmp_path, budget={"max_episodes": 2})
    summary = train(tiny_cfg("budget.max_episodes=4", "resume=auto"), tmp_path)
    assert summary["episodes"] == 4 and summary["stop_reason"] == "max_episodes"


def test_a_solved_runs_frames_are_those_of_its_winning_episode_not_of_its_last_batch(tmp_path):
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", *TINY, "collector.frames_per_batch=8",
                      "collector.updates_per_batch=1")
    summary = train(cfg, tmp_path)
    last_row = read_metrics(tmp_path / "metrics.csv")[-1]
    assert summary["solved"] and summary["frames"] == int(last_row["frames"]) != 0


def test_a_stop_request_in_the_episode_that_reaches_max_frames_leaves_a_finished_run(tiny_cfg, tmp_path,
                                                                                     monkeypatch):
    import torchrl_novelty.app.train as train_module

    whole = train(tiny_cfg("budget.max_episodes=2"), tmp_path / "whole")
    frames = whole["frames"]  # the second episode's last frame

    class StopInTheSecondEpisode(train_module.StopRequest):
        @property
        def requested(self):
            metrics = tmp_path / "cut" / "metrics.csv"
            return metrics.is_file() and len(metrics.read_text().splitlines()) > 2  # at its end

        @requested.setter
        def requested(self, value):
            pass

    monkeypatch.setattr(train_module, "StopRequest", StopInTheSecondEpisode)
    summary = train(tiny_cfg(f"budget.max_frames={frames}"), tmp_path / "cut")
    # it was "interrupted", and no resume could go on: the run is past its budget
    assert (summary["stop_reason"], summary["episodes"], summary["frames"]) == ("max_frames", 2, frames)


def test_a_signal_is_handed_on_to_the_handler_installed_before_only_once_the_run_is_saved(tiny_cfg, tmp_path):
    class Sigusr2AfterTheFirstEpisode(Callback):
        def on_episode_end(self, agent, row):
            if row["episode"] == 1:
                os.kill(os.getpid(), signal.SIGUSR2)  # as submitit before a Slurm time limit; the run stops at the next

    seen_by_the_handler = []

    def requeue_and_exit(signum, frame):  # what submitit's handler does
        seen_by_the_handler.append(json.loads((tmp_path / "summary.json").read_text())["stop_reason"])
        seen_by_the_handler.append(load_checkpoint(tmp_path / "last.pt")["progress"]["episode"])
        raise SystemExit(-1)

    previous = signal.signal(signal.SIGUSR2, requeue_and_exit)
    try:
        with pytest.raises(SystemExit):
            train(tiny_cfg("budget.max_episodes=50"), tmp_path, callbacks=[Sigusr2AfterTheFirstEpisode()])
    finally:
        signal.signal(signal.SIGUSR2, previous)
    assert seen_by_the_handler == ["interrupted", 2] and len(buffer_dirs(tmp_path)) == 1


def test_a_solved_run_keeps_no_replay_buffer(tmp_path):
    cfg = make_config("env=gym", "env.id=CartPole-v1", "env.threshold=5", *TINY)
    summary = train(cfg, tmp_path)
    assert summary["solved"] and (tmp_path / "winner.pt").is_file() and buffer_dirs(tmp_path) == []
    again = train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=5", *TINY, f"resume={tmp_path}"),
                  tmp_path, budget={"max_episodes": 3000})
    assert again == summary  # a won run does not continue, whatever the budget


def test_a_run_its_frame_cap_stopped_mid_episode_is_not_continued(tiny_cfg, tmp_path):
    summary = train(tiny_cfg("budget.max_frames=50"), tmp_path)
    ended = int(read_metrics(tmp_path / "metrics.csv")[-1]["frames"])
    assert summary["stop_reason"] == "max_frames" and ended < 50  # the cap fell inside an episode
    with pytest.raises(ConfigError, match=f"stopped at frame 50, {50 - ended} frames into episode "
                                          f"{summary['episodes'] + 1}; only a run stopped at an episode's end"):
        train(tiny_cfg(f"resume={tmp_path}"), tmp_path, budget={"max_frames": 100})
    with pytest.raises(ConfigError, match="unknown budget key 'max_steps'; valid: max_episodes, max_frames"):
        train(tiny_cfg(f"resume={tmp_path}"), tmp_path, budget={"max_steps": 100})


def test_update_timing_scores_each_episode_from_its_next_states_in_the_buffer(tiny_cfg, tmp_path):
    from torchrl_novelty.app.builders import build
    parts = build(tiny_cfg("buffer.size=16", "buffer.batch_size=16"))
    episodes = [parts.env.rollout(10, parts.policy, break_when_any_done=False) for _ in range(2)]
    for td in episodes:
        td["next", "done"][-1] = True
        parts.buffer.extend(td)  # 20 frames into 16 slots: the second episode wraps around
    count = int(parts.novelty.count)
    expected = parts.episode_scorer.intrinsic_reward(episodes[1]["next", "observation"]).sum().item()
    (row,) = finished_episodes(parts, episodes[1], frames_before=10)
    assert row["frames"] == 20 and row["length"] == 10 and row["intrinsic_score"] == pytest.approx(expected)
    assert int(parts.novelty.count) == count  # scoring does not move the statistics

    summary = train(tiny_cfg("budget.max_episodes=2"), tmp_path)
    rows = read_metrics(tmp_path / "metrics.csv")
    assert summary["episodes"] == 2 and all(float(r["intrinsic_score"]) >= 0 for r in rows)


def test_episode_lookup_refuses_a_buffer_not_written_once_per_frame(tiny_cfg):
    from torchrl_novelty.app.builders import build
    parts = build(tiny_cfg("buffer.size=16", "buffer.batch_size=16"))
    episode = parts.env.rollout(10, parts.policy, break_when_any_done=False)
    episode["next", "done"][-1] = True  # the batch ends an episode
    parts.buffer.extend(episode)
    assert len(finished_episodes(parts, episode, frames_before=0)) == 1
    parts.buffer.extend(episode[:1])  # one write more than the loop counted frames
    with pytest.raises(RuntimeError, match="counts 11 writes after 10 frames"):
        finished_episodes(parts, episode, frames_before=0)


def test_compile_knob_compiles_the_networks_in_place_and_trains(tiny_cfg, tmp_path):
    from torchrl_novelty.app.builders import build

    cfg = tiny_cfg("budget.max_episodes=2", "perf.compile=true")
    parts = build(cfg)
    assert parts.actor.q_network.module._compiled_call_impl is not None
    assert parts.novelty.detector._compiled_call_impl is not None
    assert build(tiny_cfg()).actor.q_network.module._compiled_call_impl is None  # off by default
    train(cfg, tmp_path)
    rows = read_metrics(tmp_path / "metrics.csv")
    assert rows[-1]["loss_dqn"] and torch.isfinite(torch.tensor(float(rows[-1]["loss_dqn"])))
    # the checkpoint keys of an uncompiled run: either loads the other's checkpoint
    assert "value_network_params.module.trunk.0.weight" in load_checkpoint(tmp_path / "last.pt")["state"]["dqn_loss"]
