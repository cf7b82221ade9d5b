"""Sweeps through Hydra's launchers and sweeper, and the report over a multirun dir."""

import json

from conftest import TINY, run_app
from torchrl_novelty.report import write_report

FAST = ["env=cartpole", *TINY, "budget.max_episodes=1"]


def _job_seeds(sweep_dir):
    return sorted(json.loads(p.read_text())["seed"] for p in sweep_dir.glob("*/summary.json"))


def test_basic_multirun_gives_each_job_its_own_dir_named_by_its_overrides(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", *FAST, "seed=0,1", f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert _job_seeds(sweep) == [0, 1]
    names = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert [name[:2] for name in names] == ["0_", "1_"]
    assert names[0].endswith("seed=0") and names[1].endswith("seed=1") and "env=cartpole" in names[0]


def test_joblib_launcher_runs_jobs_as_parallel_processes_and_the_report_reads_them(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *FAST, "seed=0,1",
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Joblib" in result.stdout + result.stderr
    assert _job_seeds(sweep) == [0, 1]
    report = write_report([sweep], None)
    assert "| CartPole-v1 | intrinsic | update | – | 0/2 = 0%" in report


def test_submitit_local_launcher_runs_the_same_code_path(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5", *FAST, "seed=0,1",
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    assert _job_seeds(sweep) == [0, 1]


def test_optuna_sweeper_runs_the_search_space(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "+search=paper_knobs", "hydra.sweeper.n_trials=2", *FAST,
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    assert len(list(sweep.glob("*/summary.json"))) == 2
    best = (sweep / "optimization_results.yaml").read_text()
    assert "best_params" in best and "agent.lr" in best and "best_value: -" in best
