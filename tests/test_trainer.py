"""The Trainer: a list of seeds in one process, each run the same as alone, streamed through its slots."""

import json
import time

import pytest
import torch

from conftest import run_app
from torchrl_novelty.analysis.runs import collect_runs
from torchrl_novelty.app.callbacks import Callback
from torchrl_novelty.app.config import ConfigError
from torchrl_novelty.app.rundir import SEEDS_FILE, read_summary, saved_overrides, seed_dir
from torchrl_novelty.app.train import SeedsFailed, train, train_seeds

#: Per-seed outputs that do not hold wall times: the same file for the same run.
SAME_FILES = ("metrics.csv", "greedy_eval.csv")
BUDGET = ("budget.max_episodes=3", "eval.every=30", "eval.episodes=2")


def _files(run_dir):
    return {name: (run_dir / name).read_text() for name in SAME_FILES}


def test_a_seed_trains_the_same_alone_and_beside_other_seeds(tiny_cfg, tmp_path):
    train(tiny_cfg(*BUDGET, "seed=3"), tmp_path / "alone")
    train_seeds(tiny_cfg(*BUDGET, "seeds=[0,1,2,3]"), tmp_path / "four")
    train_seeds(tiny_cfg(*BUDGET, "seeds=[3,4,5]", "slots=2"), tmp_path / "streamed")
    alone = _files(tmp_path / "alone")
    assert _files(seed_dir(tmp_path / "four", 3)) == alone
    assert _files(seed_dir(tmp_path / "streamed", 3)) == alone
    assert _files(seed_dir(tmp_path / "four", 0)) != alone  # the seeds differ: the comparison can fail


class ActiveAgents(Callback):
    def __init__(self):
        self.active, self.most, self.started = set(), 0, []

    def on_agent_start(self, agent):
        self.active.add(agent.seed)
        self.started.append((agent.seed, sorted(self.active)))
        self.most = max(self.most, len(self.active))

    def on_close(self, agent):
        self.active.discard(agent.seed)


def test_a_finished_seed_leaves_its_slot_to_the_next_of_the_list(tiny_cfg, tmp_path):
    seen = ActiveAgents()
    summaries = train_seeds(tiny_cfg("budget.max_episodes=2", "seeds=[5,6,7]", "slots=2"), tmp_path,
                            callbacks=[seen])
    assert [summary["seed"] for summary in summaries] == [5, 6, 7]
    assert seen.most == 2 and seen.started[:2] == [(5, [5]), (6, [5, 6])]
    assert seen.started[2][0] == 7 and len(seen.started[2][1]) == 2  # it took the slot of one that finished
    assert all(summary["episodes"] == 2 and summary["stop_reason"] == "max_episodes" for summary in summaries)


def test_each_seed_has_a_run_dir_the_report_reads_as_a_single_run(tiny_cfg, tmp_path):
    overrides = ["env=cartpole", "seeds=[0,1]", "budget.max_episodes=1"]
    train_seeds(tiny_cfg("seeds=[0,1]", "budget.max_episodes=1"), tmp_path, overrides=overrides)
    for seed in (0, 1):
        assert saved_overrides(seed_dir(tmp_path, seed)) == ["env=cartpole", "budget.max_episodes=1", f"seed={seed}"]
        assert read_summary(seed_dir(tmp_path, seed))["seed"] == seed
    assert sorted(run.seed for run in collect_runs([tmp_path])) == [0, 1]
    assert (tmp_path / SEEDS_FILE).is_file() and not (tmp_path / "config.yaml").exists()


class PoisonSeed(Callback):
    """Makes one seed's detector return NaN: its reward diverges at its first update."""

    def __init__(self, seed):
        self.seed = seed

    def on_agent_start(self, agent):
        if agent.seed == self.seed:
            with torch.no_grad():
                for parameter in agent.parts.novelty.detector.parameters():
                    parameter.fill_(float("nan"))


def test_a_diverging_seed_stops_alone_and_the_others_train_on(tiny_cfg, tmp_path):
    with pytest.raises(SeedsFailed, match=r"^seed 1: non-finite .* at frame 16 .*seed_1/last.pt$"):
        train_seeds(tiny_cfg("budget.max_episodes=2", "seeds=[0,1,2]"), tmp_path, callbacks=[PoisonSeed(1)])
    outcomes = {seed: read_summary(seed_dir(tmp_path, seed))["stop_reason"] for seed in (0, 1, 2)}
    assert outcomes == {0: "max_episodes", 1: "non_finite", 2: "max_episodes"}
    train(tiny_cfg("budget.max_episodes=2", "seed=2"), tmp_path / "alone")
    assert _files(seed_dir(tmp_path, 2)) == _files(tmp_path / "alone")


def test_a_stop_request_saves_every_seed_and_resume_continues_each_exactly(tiny_cfg, tmp_path, monkeypatch, caplog):
    import torchrl_novelty.app.train as train_module

    cfg = ("budget.max_episodes=4", "eval.every=30", "eval.episodes=2", "seeds=[0,1,2]", "slots=2")
    train_seeds(tiny_cfg(*cfg), tmp_path / "whole")

    class StopAfterThreeEpisodes(train_module.StopRequest):
        @property
        def requested(self):
            rows = sum(len(path.read_text().splitlines()) - 1 for path in (tmp_path / "cut").rglob("metrics.csv"))
            return rows >= 3

        @requested.setter
        def requested(self, value):
            pass

    monkeypatch.setattr(train_module, "StopRequest", StopAfterThreeEpisodes)
    cut = train_seeds(tiny_cfg(*cfg), tmp_path / "cut")
    monkeypatch.undo()
    assert [summary["stop_reason"] for summary in cut[:2]] == ["interrupted", "interrupted"]
    assert cut[2] is None and not seed_dir(tmp_path / "cut", 2).exists()  # its slot never opened
    hints = [line for line in caplog.text.splitlines() if "resume" in line and "with `python run.py" in line]
    assert len(hints) == 1 and hints[0].endswith(f"run.py resume={tmp_path / 'cut'}`")  # the list's dir, once
    resumed = train_seeds(tiny_cfg(f"resume={tmp_path / 'cut'}"), tmp_path / "ignored")
    assert [summary["episodes"] for summary in resumed] == [4, 4, 4]
    for seed in (0, 1, 2):
        assert _files(seed_dir(tmp_path / "cut", seed)) == _files(seed_dir(tmp_path / "whole", seed))


@pytest.mark.parametrize("override, message", [
    ("seeds=[]", "seeds must be null or a non-empty list of distinct integers in .*; got \\[\\]"),
    ("seeds=[1,1]", "seeds must be null or a non-empty list of distinct integers in .*; got \\[1, 1\\]"),
    ("slots=0", "slots must be null or an integer >= 1; got 0"),
])
def test_a_bad_list_of_seeds_is_refused_by_name(tiny_cfg, tmp_path, override, message):
    cfg = tiny_cfg("seeds=[0,1]", override) if override.startswith("slots") else tiny_cfg(override)
    with pytest.raises(ConfigError, match=message):
        train_seeds(cfg, tmp_path)
    assert not list(tmp_path.iterdir())


def test_train_refuses_a_list_of_seeds(tiny_cfg, tmp_path):
    with pytest.raises(ConfigError, match=r"seeds=\[0, 1\]: train\(\) trains one seed .*use train_seeds"):
        train(tiny_cfg("seeds=[0,1]"), tmp_path)


def test_run_py_trains_a_list_of_seeds_in_one_process(tmp_path):
    result = run_app("env=cartpole", "seeds=[0,1]", "budget.max_episodes=1", "agent.hidden=[32]",
                     "novelty.hidden=[16]", "buffer.batch_size=16", "logger.progress=false",
                     "hydra.run.dir=out", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    for seed in (0, 1):
        summary = json.loads((tmp_path / "out" / f"seed_{seed}" / "summary.json").read_text())
        assert (summary["seed"], summary["episodes"]) == (seed, 1)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_seeds_train_on_a_gpu_the_same_alone_and_together(tiny_cfg, tmp_path):
    train(tiny_cfg(*BUDGET, "device=cuda", "seed=1"), tmp_path / "alone")
    summaries = train_seeds(tiny_cfg(*BUDGET, "device=cuda", "seeds=[0,1]"), tmp_path / "two")
    assert [summary["episodes"] for summary in summaries] == [3, 3]
    assert _files(seed_dir(tmp_path / "two", 1)) == _files(tmp_path / "alone")


def test_a_seed_that_cannot_start_fails_alone(tiny_cfg, tmp_path):
    from torchrl_novelty.app.rundir import run_dir_lock

    seed_dir(tmp_path, 1).mkdir(parents=True)
    with run_dir_lock(seed_dir(tmp_path, 1)), pytest.raises(SeedsFailed, match=r"^seed 1: .*in use"):
        train_seeds(tiny_cfg("budget.max_episodes=1", "seeds=[0,1,2]"), tmp_path)
    assert [read_summary(seed_dir(tmp_path, seed)) is not None for seed in (0, 1, 2)] == [True, False, True]


def test_each_seed_counts_only_its_own_turns_as_its_wall_time(tiny_cfg, tmp_path):
    start = time.perf_counter()
    summaries = train_seeds(tiny_cfg("budget.max_episodes=2", "seeds=[0,1,2]"), tmp_path)
    elapsed = time.perf_counter() - start
    assert all(summary["wall_time"] > 0 for summary in summaries)
    assert sum(summary["wall_time"] for summary in summaries) <= elapsed  # turns do not overlap


def test_a_seed_is_resumed_from_what_its_dir_holds_when_its_slot_opens(tiny_cfg, tmp_path, monkeypatch):
    import torchrl_novelty.app.train as train_module

    class StopAtOnce(train_module.StopRequest):
        requested = property(lambda self: True, lambda self, value: None)

    monkeypatch.setattr(train_module, "StopRequest", StopAtOnce)
    cfg = ("budget.max_episodes=2", "seeds=[0,1]", "slots=1")
    assert train_seeds(tiny_cfg(*cfg), tmp_path)[1] is None  # seed 1 never started
    monkeypatch.undo()
    finished = {}

    class SeedOneFinishesElsewhere(Callback):  # as another process resuming the same list would
        def on_agent_end(self, agent):
            if agent.seed == 0:
                finished.update(train(tiny_cfg("budget.max_episodes=2", "seed=1"), seed_dir(tmp_path, 1)))

    resumed = train_seeds(tiny_cfg(f"resume={tmp_path}"), tmp_path / "ignored", callbacks=[SeedOneFinishesElsewhere()])
    assert finished and resumed[1] == finished  # read when its slot opened, not retrained over


def test_a_logger_with_one_run_per_process_is_refused_for_a_list(tiny_cfg, tmp_path):
    with pytest.raises(ConfigError, match="logger.backend=mlflow keeps one run per process, and seeds trains several"):
        train_seeds(tiny_cfg("seeds=[0,1]", "logger.backend=mlflow"), tmp_path)


def test_a_list_started_before_a_config_key_existed_resumes_its_seeds_not_started_yet(tiny_cfg, tmp_path, monkeypatch):
    import torchrl_novelty.app.train as train_module
    from omegaconf import OmegaConf

    class StopAtOnce(train_module.StopRequest):
        requested = property(lambda self: True, lambda self, value: None)

    monkeypatch.setattr(train_module, "StopRequest", StopAtOnce)
    assert train_seeds(tiny_cfg(*BUDGET, "seeds=[0,1]", "slots=1"), tmp_path)[1] is None  # seed 1 never started
    monkeypatch.undo()
    saved = OmegaConf.load(tmp_path / SEEDS_FILE)
    del saved.config.eval["confirm_episodes"]  # as a list launched before eval.confirm_episodes
    OmegaConf.save(saved, tmp_path / SEEDS_FILE)
    resumed = train_seeds(tiny_cfg(f"resume={tmp_path}"), tmp_path / "ignored")
    assert resumed[1]["stop_reason"] == "max_episodes" and resumed[1]["greedy_confirmations"] == 0
