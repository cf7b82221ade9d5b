import shlex

import pytest
from hydra import compose, initialize_config_dir

from conftest import CONF
from torchrl_novelty.app.overrides import resume_override


@pytest.mark.parametrize("path", ["runs/seed0", "sweep/0_env=cartpole,seed=0", "runs/it's $HOME x", 'a"b\\c',
                                  "runs/séed0", "runs/x\\", 'runs/x\\"y\\\\', "10", "null", "1e-3",
                                  "runs/${seed}", "a\\${x}\\"])
def test_the_resume_hint_reads_back_as_the_run_dir_through_the_shell_and_hydra(path):
    # "10" and "null" came back as a number and None; "${seed}" as the seed
    (argument,) = shlex.split(resume_override(path))  # $HOME kept: the shell quotes are single ones
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        assert compose(config_name="config", overrides=[argument]).resume == path
