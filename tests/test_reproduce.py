"""benchmarks/reproduce.py: which command each run dir gets (no training here)."""

import json
import subprocess

import pytest

from conftest import ROOT, load_script


@pytest.fixture
def reproduce(tmp_path, monkeypatch):
    module = load_script(ROOT / "benchmarks" / "reproduce.py")
    monkeypatch.setattr(module, "ROOT", tmp_path)
    monkeypatch.setattr(module, "RUNS", tmp_path / "runs")
    commands = []

    def fake_run(command, **kwargs):
        commands.append(command)
        run_dir = next(arg.split("=", 1)[1] for arg in command if arg.startswith("hydra.run.dir="))
        summary = {"stop_reason": "solved", "episodes": 3, "frames": 300, "wall_time": 1.0}
        (tmp_path / run_dir).mkdir(parents=True, exist_ok=True)
        (tmp_path / run_dir / "summary.json").write_text(json.dumps(summary))
        return subprocess.CompletedProcess(command, 0, "", "")

    monkeypatch.setattr(module.subprocess, "run", fake_run)
    module.commands = commands
    return module


def test_a_new_run_gets_its_cell_and_seed(reproduce, tmp_path):
    message = reproduce._run("acrobot", "intrinsic", "update", "rnd", 3, ["budget.max_frames=100"], "window")
    command = reproduce.commands[-1]
    assert {"env=acrobot", "reward=intrinsic", "timing=update", "novelty=rnd", "seed=3",
            "budget.max_frames=100"} <= set(command)
    assert f"hydra.run.dir={tmp_path / 'runs' / 'acrobot-intrinsic-update-rnd-window' / 'seed3'}" in command
    assert message.endswith("solved after 3 episodes, 300 frames, 1 s")


def test_an_interrupted_run_resumes_and_keeps_its_first_overrides(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "acrobot-intrinsic-update" / "seed0"
    (run_dir / "buffer").mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"")
    reproduce._run("acrobot", "intrinsic", "update", "autoencoder", 0, [], None)
    command = reproduce.commands[-1]
    assert f"resume={run_dir}" in command
    assert "hydra.output_subdir=null" in command  # else Hydra overwrites .hydra/overrides.yaml with resume=...
    assert not any(arg.startswith("env=") for arg in command)


def test_a_finished_run_is_skipped(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "acrobot-intrinsic-update" / "seed1"
    run_dir.mkdir(parents=True)
    (run_dir / "summary.json").write_text(json.dumps({"stop_reason": "max_frames"}))
    assert reproduce._run("acrobot", "intrinsic", "update", "autoencoder", 1, [], None).endswith("already done")
    assert reproduce.commands == []


def test_overrides_that_change_the_runs_need_a_tag(reproduce, capsys):
    with pytest.raises(SystemExit):
        reproduce.main(["--env", "acrobot", "--seeds", "0", "agent.lr=1e-3"])
    assert "give them a --tag" in capsys.readouterr().err


def _stopped_by_its_cap(tmp_path, buffer=True):
    run_dir = tmp_path / "runs" / "mountaincar-intrinsic-stored" / "seed2"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text("budget:\n  max_episodes: 2000\n  max_frames: 150000\n")
    (run_dir / "summary.json").write_text(json.dumps({"stop_reason": "max_frames", "episodes": 750, "frames": 150000}))
    (run_dir / "last.pt").write_bytes(b"")
    if buffer:
        (run_dir / "buffer").mkdir()
    return run_dir


@pytest.mark.parametrize("budget, continues", [(["budget.max_frames=400000"], True), (["budget.max_frames=null"], True),
                                               (["budget.max_frames=150000"], False), ([], False),
                                               (["budget.max_episodes=750"], False)])
def test_a_run_its_cap_stopped_continues_only_under_a_larger_budget(reproduce, tmp_path, budget, continues):
    run_dir = _stopped_by_its_cap(tmp_path)
    message = reproduce._run("mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None)
    if continues:
        assert reproduce.commands[-1][2:2 + 2 + len(budget)] == [f"resume={run_dir}", "hydra.output_subdir=null", *budget]
    else:
        assert message.endswith("already done") and reproduce.commands == []


def test_a_run_its_cap_stopped_without_a_buffer_waits_for_rerun_capped(reproduce, tmp_path):
    run_dir = _stopped_by_its_cap(tmp_path, buffer=False)
    budget = ["budget.max_frames=400000"]
    message = reproduce._run("mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None)
    assert "--rerun-capped starts it afresh" in message
    assert reproduce.commands == [] and (run_dir / "summary.json").is_file()


@pytest.mark.parametrize("budget, starts", [(["budget.max_frames=400000"], True), (["budget.max_frames=150000"], False),
                                            ([], False)])
def test_rerun_capped_starts_a_capped_run_afresh_only_under_a_larger_budget(reproduce, tmp_path, budget, starts):
    run_dir = _stopped_by_its_cap(tmp_path, buffer=False)
    (run_dir / "metrics.csv").write_text("episode,score\n1,-200\n")
    message = reproduce._run("mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None, rerun_capped=True)
    if starts:
        command = reproduce.commands[-1]
        assert {"env=mountaincar", "timing=stored", "seed=2", *budget} <= set(command)
        assert not any(arg.startswith("resume=") for arg in command)
        assert not (run_dir / "metrics.csv").exists()  # the capped run's files went, not mixed into the new run's
        assert message.endswith("solved after 3 episodes, 300 frames, 1 s")
    else:
        assert message.endswith("already done") and reproduce.commands == []
        assert (run_dir / "metrics.csv").is_file()


def test_rerun_capped_still_resumes_a_run_with_its_buffer(reproduce, tmp_path):
    run_dir = _stopped_by_its_cap(tmp_path)
    reproduce._run("mountaincar", "intrinsic", "stored", "autoencoder", 2, ["budget.max_frames=400000"], None,
                   rerun_capped=True)
    assert f"resume={run_dir}" in reproduce.commands[-1] and (run_dir / "last.pt").is_file()


def test_an_interrupted_run_resumes_under_the_budget_given(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "mountaincar-intrinsic-stored" / "seed1"
    (run_dir / "buffer").mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"")
    reproduce._run("mountaincar", "intrinsic", "stored", "autoencoder", 1, ["budget.max_frames=150000"], None)
    assert reproduce.commands[-1][2:5] == [f"resume={run_dir}", "hydra.output_subdir=null", "budget.max_frames=150000"]
