import json

import pytest
from omegaconf import OmegaConf

from conftest import TINY, make_config, run_summary, write_run
from torchrl_novelty.analysis.runs import collect_runs
from torchrl_novelty.app.config import validate
from torchrl_novelty.app.migrate import main, migrate
from torchrl_novelty.app.rundir import RUN_DIR_FORMAT, read_summary, saved_overrides


def _format1_run(tmp_path):
    """A run dir as version 0.1 left it: its overrides in Hydra's dir only, keys added since missing, no format."""
    saved = OmegaConf.to_container(make_config("env=acrobot", "novelty=rnd", *TINY), resolve=True)
    del saved["perf"]["precision"], saved["perf"]["compile"], saved["novelty"]["stats_window"]
    del saved["agent"]["target_init"]
    path = tmp_path / "acrobot-rnd" / "seed0"
    path.mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(saved), path / "config.yaml")
    (path / ".hydra").mkdir()
    (path / ".hydra" / "overrides.yaml").write_text("- env=acrobot\n- novelty=rnd\n")
    summary = {k: v for k, v in run_summary(True, 10, 900, -90.0).items() if k != "format"}
    (path / "summary.json").write_text(json.dumps({**summary, "machine": "CPU A (2 cores, AVX2)"}))
    return path


def test_a_format_1_run_dir_reads_as_what_that_version_ran(tmp_path):
    path = _format1_run(tmp_path)
    changes = migrate(path)
    assert len(changes) == 3 and saved_overrides(path) == ["env=acrobot", "novelty=rnd"]
    cfg = OmegaConf.load(path / "config.yaml")
    validate(cfg)
    assert cfg.perf.precision == "fp32" and cfg.perf.compile is False
    assert cfg.novelty.stats_window is None  # all-time stats, as rnd ran then; today's rnd default is 25600
    assert cfg.agent.target_init == "copy"  # not a legacy key: today's default
    summary = read_summary(path)
    assert summary["format"] == RUN_DIR_FORMAT and summary["solved"] is True
    assert summary["provenance"]["cpu"] == "CPU A (2 cores, AVX2)" and summary["provenance"]["commit"] is None
    assert migrate(path) == []  # once


def test_the_report_refuses_an_unmigrated_run_dir_naming_the_command(tmp_path):
    _format1_run(tmp_path)
    with pytest.raises(ValueError, match=rf"format 1, this version reads format {RUN_DIR_FORMAT}: "
                                         rf"python -m torchrl_novelty.app.migrate {tmp_path}$"):
        collect_runs([tmp_path])
    assert main([str(tmp_path)]) == 0
    assert [record.seed for record in collect_runs([tmp_path])] == [0]


def test_a_run_dir_of_todays_format_is_left_as_it_is(tmp_path):
    path = write_run(tmp_path, "a", summary=run_summary(True, 10, 100, -100.0), overrides=["seed=0"])
    before = {f.name: f.read_bytes() for f in path.iterdir()}
    assert migrate(path) == [] and {f.name: f.read_bytes() for f in path.iterdir()} == before


def test_migrate_refuses_a_missing_dir(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 1
    assert capsys.readouterr().err == f"error: not a directory: {tmp_path / 'nope'}\n"
