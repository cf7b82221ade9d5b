"""Sweeps through Hydra's launchers and sweeper, and the report over a multirun dir."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from omegaconf import OmegaConf

from conftest import CONF, ROOT, TINY, run_app
from torchrl_novelty.analysis.report import write_report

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


def test_a_sweep_packs_seeds_into_jobs_of_several_agents_each(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", *FAST, "seeds=[0,1],'${range:2,4}'", f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir())
    assert [sorted(json.loads(p.read_text())["seed"] for p in job.glob("seed_*/summary.json")) for job in jobs] == [
        [0, 1], [2, 3]]


def test_a_job_with_a_bad_config_fails_alone_and_the_sweep_runs_the_others(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", *TINY, "budget.max_episodes=1", "env=gym,cartpole", f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert "error: env.id" in result.stderr
    assert result.returncode != 0  # Hydra reports the failed job once the sweep is over
    assert _job_seeds(sweep) == [0]  # the cartpole job ran


def test_a_stop_request_in_a_serial_sweep_saves_the_job_and_starts_no_next_one(tmp_path):
    sweep = tmp_path / "sweep"
    command = [sys.executable, str(ROOT / "run.py"), "-m", "env=cartpole", *TINY, "budget.max_episodes=200", "seed=0,1",
               f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 60
    while time.time() < deadline and not any(len(m.read_text().splitlines()) > 3 for m in sweep.glob("*/metrics.csv")):
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert [p.name[:2] for p in sweep.iterdir() if p.is_dir()] == ["0_"]
    summary = json.loads(next(sweep.glob("0_*/summary.json")).read_text())
    assert summary["stop_reason"] == "interrupted"
    # the command the log gives resumes the job, whose dir name holds "=" and "," (Hydra syntax unless quoted)
    hint = re.search(r"resume with `python run.py (.+)`", stdout + stderr).group(1)
    resumed = subprocess.run(f"{sys.executable} {ROOT / 'run.py'} {hint} budget.max_episodes={summary['episodes'] + 1}",
                             shell=True, cwd=tmp_path, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(next(sweep.glob("0_*/summary.json")).read_text())["episodes"] == summary["episodes"] + 1


def test_a_stop_request_in_the_episode_that_ends_a_job_still_ends_the_sweep(tmp_path):
    sweep = tmp_path / "sweep"
    command = [sys.executable, str(ROOT / "run.py"), "-m", "env=mountaincar", *TINY, "budget.max_episodes=1",
               "seed=0,1", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 60
    while time.time() < deadline and not any(sweep.glob("*/overrides.yaml")):  # job 0 holds its dir, not yet built
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr  # the job's one episode ended it (max_episodes): seed 1 was launched
    assert [p.name[:2] for p in sweep.iterdir() if p.is_dir()] == ["0_"]
    assert json.loads(next(sweep.glob("0_*/summary.json")).read_text())["stop_reason"] == "max_episodes"


def test_a_sweep_launched_again_with_a_larger_budget_continues_each_job_in_its_dir(tmp_path):
    args = ["-m", *[item for item in FAST if not item.startswith("budget.")], "seed=0", "resume=auto",
            f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    assert run_app(*args, "budget.max_episodes=2", cwd=tmp_path).returncode == 0
    result = run_app(*args, "budget.max_episodes=4", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    (job,) = [p for p in (tmp_path / "sweep").iterdir() if p.is_dir()]
    assert json.loads((job / "summary.json").read_text())["episodes"] == 4 and "continuing" in result.stdout + result.stderr


def _assert_report_has_both_jobs(sweep):
    row = next(line for line in write_report([sweep], None).splitlines() if line.startswith("| CartPole-v1"))
    assert row.startswith("| CartPole-v1 | intrinsic | update | – |") and "| 0/2 = 0% [" in row


def test_joblib_launcher_runs_jobs_as_parallel_processes_and_the_report_reads_them(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *FAST, "seed=0,1",
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Joblib" in result.stdout + result.stderr
    assert _job_seeds(sweep) == [0, 1]
    _assert_report_has_both_jobs(sweep)


def test_submitit_local_launcher_runs_the_same_code_path(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5", *FAST, "seed=0,1",
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    assert _job_seeds(sweep) == [0, 1]
    _assert_report_has_both_jobs(sweep)


def test_optuna_sweeper_runs_the_search_space(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "+search=paper_knobs", "hydra.sweeper.n_trials=2", *FAST,
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    assert len(list(sweep.glob("*/summary.json"))) == 2
    best = (sweep / "optimization_results.yaml").read_text()
    assert "best_params" in best and "agent.lr" in best and "best_value: -" in best
    assert "reward.beta" not in best  # reward=intrinsic never reads it


@pytest.mark.parametrize("search, novelty, searched", [
    ("paper_knobs", "autoencoder", True), ("agent_knobs", "rnd", False), ("agent_knobs", "counts", False)])
def test_the_search_spaces_sample_only_knobs_the_detector_has(search, novelty, searched):
    # paper_knobs' latent size stopped a study with novelty=rnd or counts at trial 0 ("Could not override")
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose(config_name="config", overrides=[f"+search={search}", f"novelty={novelty}"],
                      return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert {"agent.lr", "buffer.batch_size", "agent.tau", "exploration.decay"} <= set(params)
    assert ("novelty.latent_size" in params) == searched
    for key in params:
        assert OmegaConf.select(cfg, key, default="absent") != "absent", key


def test_an_optuna_trial_that_fails_is_recorded_and_the_study_goes_on(tmp_path):
    sweep = tmp_path / "sweep"
    result = run_app("-m", "+search=paper_knobs", "hydra.sweeper.n_trials=4", "reward.beta=choice(-1,1)", *FAST,
                     f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "Failed experiment: reward.beta must be a finite number >= 0; got -1" in result.stdout + result.stderr
    assert len(list(sweep.glob("trial*"))) == 4 and "best_params" in (sweep / "optimization_results.yaml").read_text()


def _launcher(*overrides):
    """The launcher config ``run.py -m`` would use with ``overrides``, and the launcher it builds."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=list(overrides), return_hydra_config=True)
    return cfg.hydra.launcher, instantiate(cfg.hydra.launcher)


def test_slurm_launcher_config_takes_the_readme_overrides():
    config, launcher = _launcher("hydra/launcher=submitit_slurm", "hydra.launcher.partition=cpu",
                                 "hydra.launcher.timeout_min=240", "hydra.launcher.cpus_per_task=1")
    assert type(launcher).__name__ == "SlurmLauncher"
    assert (config.partition, config.timeout_min, config.cpus_per_task) == ("cpu", 240, 1)
    assert config.signal_delay_s > 0  # submitit sends SIGUSR2 this long before the limit: we checkpoint


def test_ray_launcher_config_composes_for_a_local_cluster_and_an_address():
    # A Ray 2.61 head node listens on all interfaces even when told 127.0.0.1, so no test starts one.
    config, launcher = _launcher("hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2",
                                 "+hydra.launcher.ray.remote.num_cpus=1")
    assert type(launcher).__name__ == "RayLauncher"
    assert config.ray.init.address is None and config.ray.init.num_cpus == 2 and config.ray.remote.num_cpus == 1
    config, _ = _launcher("hydra/launcher=ray", "hydra.launcher.ray.init.address=ray://head:10001")
    assert config.ray.init.address == "ray://head:10001"
