"""The application as a user runs it: ``python run.py ...`` in a subprocess."""

import json
import signal
import subprocess
import sys
import time

from conftest import ROOT, TINY, run_app
from torchrl_novelty.app.rundir import buffer_dirs

FAST = ["env=cartpole", *TINY]


def test_run_trains_and_writes_its_outputs(tmp_path):
    run_dir = tmp_path / "run"
    result = run_app(*FAST, "budget.max_episodes=2", "logger.progress=true", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "2/2 " in result.stderr and "frames=" in result.stderr  # the progress bar
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["env"] == "CartPole-v1"
    for name in ("config.yaml", "metrics.csv", "timing.csv", "last.pt", ".hydra/overrides.yaml"):
        assert (run_dir / name).is_file(), name


def test_bad_value_stops_with_one_line(tmp_path):
    result = run_app("reward.beta=-1", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.strip() == "error: reward.beta must be a finite number >= 0; got -1.0"


def test_another_env_id_in_a_named_env_group_needs_its_threshold(tmp_path):
    result = run_app("env=cartpole", "env.id=CartPole-v0", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.strip() == ("error: env.id=CartPole-v0 with env=cartpole keeps cartpole's threshold (475); "
                                     "use env=gym env.id=CartPole-v0 for gymnasium's threshold, or give env.threshold too")
    run_dir = tmp_path / "given"
    result = run_app(*FAST, "env.id=CartPole-v0", "env.threshold=195", "budget.max_episodes=1", f"hydra.run.dir={run_dir}",
                     cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads((run_dir / "summary.json").read_text())["threshold"] == 195


def test_unknown_group_option_lists_the_choices(tmp_path):
    result = run_app("env=mountaincat", cwd=tmp_path)
    assert result.returncode != 0
    assert "mountaincar" in result.stderr and "cartpole" in result.stderr


def test_sigterm_checkpoints_and_resume_matches_an_uninterrupted_run(tmp_path):
    args = [*FAST, "budget.max_episodes=12"]
    assert run_app(*args, f"hydra.run.dir={tmp_path / 'whole'}", cwd=tmp_path).returncode == 0
    run_dir = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, str(ROOT / "run.py"), *args, f"hydra.run.dir={run_dir}"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    metrics = run_dir / "metrics.csv"
    deadline = time.time() + 60
    while time.time() < deadline and not (metrics.is_file() and len(metrics.read_text().splitlines()) > 3):
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted" and summary["episodes"] < 12
    assert len(buffer_dirs(run_dir)) == 1
    result = run_app(f"resume={run_dir}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads((run_dir / "summary.json").read_text())["episodes"] == 12
    assert (run_dir / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()


def test_a_run_its_budget_stopped_continues_under_a_larger_one_as_if_started_with_it(tmp_path):
    assert run_app(*FAST, "budget.max_episodes=8", f"hydra.run.dir={tmp_path / 'whole'}", cwd=tmp_path).returncode == 0
    run_dir = tmp_path / "short"
    assert run_app(*FAST, "budget.max_episodes=4", f"hydra.run.dir={run_dir}", cwd=tmp_path).returncode == 0
    assert len(buffer_dirs(run_dir)) == 1  # kept: the budget, not a win, stopped it
    result = run_app(f"resume={run_dir}", "budget.max_episodes=8", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["episodes"] == 8 and summary["stop_reason"] == "max_episodes"
    assert (run_dir / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()
    assert "max_episodes: 8" in (run_dir / "config.yaml").read_text()


def test_resume_names_the_overrides_it_ignores_and_logs_inside_the_run_dir(tmp_path):
    run_dir = tmp_path / "run"
    assert run_app(*FAST, "budget.max_episodes=1", f"hydra.run.dir={run_dir}", cwd=tmp_path).returncode == 0
    result = run_app(f"resume={run_dir}", "agent.lr=1", "budget.max_episodes=2", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    warning = next(line for line in (result.stdout + result.stderr).splitlines() if "resume: ignoring" in line)
    assert "agent.lr=1" in warning and "budget.max_episodes" not in warning.split("(")[0]
    assert "lr: 0.0003" in (run_dir / "config.yaml").read_text()
    (session,) = (run_dir / "resumed").iterdir()  # the resumed session's log, not a new dir under outputs/
    assert "resume: ignoring agent.lr=1" in (session / "run.log").read_text() and not (tmp_path / "outputs").exists()


def test_resume_auto_names_the_overrides_it_ignores_and_keeps_those_the_run_was_started_with(tmp_path):
    run_dir = tmp_path / "run"
    first = [*FAST, "resume=auto", f"hydra.run.dir={run_dir}"]
    assert run_app(*first, "budget.max_episodes=1", cwd=tmp_path).returncode == 0
    result = run_app(*first, "agent.lr=1", "budget.max_episodes=2", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    warning = next(line for line in (result.stdout + result.stderr).splitlines() if "resume: ignoring" in line)
    assert warning.split("resume: ignoring ")[1].split(" (")[0] == "agent.lr=1"
    assert "- agent.lr=1" in (run_dir / ".hydra" / "overrides.yaml").read_text()  # Hydra's, of this launch
    started_with = [*FAST, "resume=auto", "budget.max_episodes=1"]  # (Hydra keeps hydra.* apart)
    assert (run_dir / "overrides.yaml").read_text().splitlines() == [f"- {item}" for item in started_with]


def test_a_key_the_reward_mode_never_reads_is_named(tmp_path):
    result = run_app(*FAST, "agent.gamma=0.5", "agent.lr=1e-3", "budget.max_episodes=1",
                     f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "agent.gamma=0.5: reward=intrinsic never reads it" in result.stdout + result.stderr
    assert "agent.lr" not in next(line for line in (result.stdout + result.stderr).splitlines() if "never reads" in line)
