from omegaconf import OmegaConf

from conftest import CONF, make_config
from torchrl_novelty.app.registry import DETECTORS, IGNORED_BY_REWARD_MODE
from torchrl_novelty.objectives import REWARD_MODES


def test_every_detector_has_its_config_group_option_and_each_option_its_detector():
    assert sorted(DETECTORS) == sorted(path.stem for path in (CONF / "novelty").glob("*.yaml"))


def test_each_detector_option_composes_to_its_own_schema():
    for name, option in DETECTORS.items():
        cfg = make_config(f"novelty={name}")
        assert cfg.novelty.name == name and OmegaConf.get_type(cfg.novelty) is option.schema


def test_the_reward_modes_are_the_losss_and_each_has_its_config_group_option():
    assert tuple(IGNORED_BY_REWARD_MODE) == REWARD_MODES
    assert sorted(REWARD_MODES) == sorted(path.stem for path in (CONF / "reward").glob("*.yaml"))
    assert all(make_config(f"reward={mode}").reward.mode == mode for mode in REWARD_MODES)
