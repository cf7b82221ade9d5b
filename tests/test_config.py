import itertools
import re

import pytest
import torch
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from conftest import TINY, make_config
from torchrl_novelty.app.builders import build
from torchrl_novelty.app.config import ConfigError, reward_mode_ignores, validate
from torchrl_novelty.objectives import NoveltyDQNLoss
from torchrl_novelty.app.train import train
from torchrl_novelty.transforms import NoveltyReward

ENVS = ("cartpole", "acrobot", "mountaincar", "lunarlander")
REWARDS = ("extrinsic", "intrinsic", "sum", "dual")
TIMINGS = ("stored", "update")


def test_defaults_are_the_papers_table_2():
    cfg = make_config()
    assert (cfg.env.id, cfg.reward.mode, cfg.timing.name) == ("MountainCar-v0", "intrinsic", "update")
    assert cfg.budget.max_episodes == 2000 and cfg.buffer.size == 1_000_000 and cfg.buffer.batch_size == 256
    assert (cfg.exploration.init_temperature, cfg.exploration.min_temperature, cfg.exploration.decay) == (1.0, 0.01, 1e-5)
    assert (cfg.agent.lr, cfg.agent.grad_clip, cfg.agent.tau, cfg.agent.gamma) == (3e-4, 1.0, 0.01, 0.99)
    assert list(cfg.agent.hidden) == [512, 256] and list(cfg.novelty.hidden) == [128, 64, 32, 16]
    assert cfg.collector.frames_per_batch == 1 and cfg.collector.updates_per_batch is None


@pytest.mark.parametrize("env, threshold", [
    ("cartpole", 475), ("acrobot", -100), ("mountaincar", -110), ("lunarlander", 200)
])
def test_env_files_hold_gymnasiums_thresholds(env, threshold):
    cfg = make_config(f"env={env}")
    assert cfg.env.threshold == threshold
    assert build(make_config(f"env={env}", "reward=extrinsic")).threshold == threshold


@pytest.mark.parametrize("env, reward, timing", list(itertools.product(ENVS, REWARDS, TIMINGS)))
def test_every_combination_composes_and_builds(env, reward, timing):
    cfg = make_config(f"env={env}", f"reward={reward}", f"timing={timing}", *TINY)
    validate(cfg)
    parts = build(cfg)
    td = parts.env.rollout(3, parts.policy)
    assert td["next", "reward"].shape == (3, 1)
    has_novelty = reward != "extrinsic"
    assert (parts.novelty is not None) == has_novelty
    assert ("intrinsic_reward" in td["next"].keys()) == (has_novelty and timing == "stored")
    in_buffer = any(isinstance(t, NoveltyReward) for t in parts.buffer.transform)
    assert in_buffer == (has_novelty and timing == "update")
    assert parts.dqn_loss.mode == reward
    if has_novelty:
        parts.buffer.extend(td.reshape(-1))
        parts.buffer.extend(td.reshape(-1))
        batch = parts.buffer.sample()  # buffer.batch_size (16 of the 6 stored, with replacement)
        loss = parts.dqn_loss(batch)["loss"] + parts.novelty_loss(batch)["loss_novelty"]
        assert torch.isfinite(loss)


def test_gym_env_reads_the_threshold_from_gymnasium():
    parts = build(make_config("env=gym", "env.id=CartPole-v0", "reward=extrinsic", *TINY))
    assert parts.threshold == 195.0


def test_any_override_reaches_the_components():
    cfg = make_config("env=acrobot", "reward=dual", "reward.beta=0.5", "agent.lr=1e-3", "buffer.batch_size=128",
                      "exploration.decay=1e-4")
    parts = build(cfg)
    assert parts.dqn_loss.beta == 0.5 and parts.actor.beta == 0.5
    assert parts.dqn_optimizer.param_groups[0]["lr"] == 1e-3
    assert parts.buffer.batch_size == 128
    assert parts.exploration.decay == 1e-4


def _refusal(*overrides: str) -> ConfigError:
    """The one-line error a run of these overrides stops with: from validate, else from a constructor in build."""
    cfg = make_config(*(item for item in TINY if not item.startswith("novelty.")), *overrides)
    with pytest.raises(ConfigError) as err:
        validate(cfg)
        build(cfg)
    assert "\n" not in str(err.value)
    return err.value


@pytest.mark.parametrize("override, message", [
    # checked by the library's constructors, the app naming the key
    ("reward.beta=-1", r"^reward.beta must be a finite number >= 0; got -1.0$"),
    ("reward=sum reward.beta=inf", r"^reward.beta must be a finite number >= 0; got inf$"),
    ("agent.gamma=1.5", r"^agent.gamma must be in \(0, 1\]; got 1.5$"),
    ("agent.gamma=0", r"^agent.gamma must be in \(0, 1\]; got 0.0$"),
    ("reward.gamma_intrinsic=0", r"^reward.gamma_intrinsic must be in \(0, 1\]; got 0.0$"),
    ("reward.mode=dule", r"^reward.mode must be one of extrinsic, intrinsic, sum, dual; got 'dule'$"),
    ("agent.loss_function=huber", r"^agent.loss_function must be one of l2, smooth_l1, logcosh; got 'huber'$"),
    ("agent.huber_delta=-1", r"^agent.huber_delta must be > 0; got -1.0$"),
    ("agent.huber_delta=10 agent.loss_function=logcosh",
     r"^agent.huber_delta applies to agent.loss_function='smooth_l1' only; "
     r"got agent.huber_delta=10.0 with agent.loss_function='logcosh'$"),
    ("agent.hidden=[]", r"^agent.hidden must be a non-empty sequence of layer widths"),
    ("agent.tau=2", r"^agent.tau must be between 0 and 1; got 2.0$"),
    ("novelty.stats_window=0", r"^novelty.stats_window must be None or an integer >= 1; got 0$"),
    ("novelty.max_reward=0", r"^novelty.max_reward must be > 0; got 0.0$"),
    ("novelty.latent_size=0", r"^novelty.latent_size must be an integer >= 1; got 0$"),
    ("novelty=counts novelty.n_bits=30", r"^novelty.n_bits must be an integer in \[1, 24\]; got 30$"),
    ("exploration.min_temperature=0", r"^exploration.min_temperature must be > 0; got 0.0$"),
    ("exploration.init_temperature=0.001", r"^exploration.init_temperature must be >= exploration.min_temperature"),
    # the app's own keys and the rules across keys
    ("+agent.nope=1", r"^agent.nope is not a config key; agent has hidden, lr, grad_clip, tau, gamma, "),
    ("+nope=1", r"^nope is not a config key; the config has env, reward, novelty, timing, seed, "),
    ("novelty.name=nope", r"^novelty.name must be one of autoencoder, rnd, counts; got 'nope'$"),
    ("perf.precision=fp16", r"^perf.precision must be one of fp32, bf16, bf16_large; got 'fp16'$"),
    ("buffer.batch_size=0", r"^buffer.batch_size must be an integer >= 1; got 0$"),
    ("buffer.size=10", r"^buffer.size must be an integer >= buffer.batch_size \(16\); got 10$"),
    ("logger.backend=paper", r"^logger.backend must be one of csv, tensorboard, wandb, mlflow, none; got 'paper'$"),
    ("eval.every=0", r"^eval.every must be null or an integer >= 1; got 0$"),
    ("eval.episodes=0", r"^eval.episodes must be an integer >= 1; got 0$"),
    ("eval.confirm_episodes=0", r"^eval.confirm_episodes must be null or an integer >= 1; got 0$"),
    ("stop=forever", r"^stop must be one of first_win, greedy_solved; got 'forever'$"),
    ("stop=greedy_solved eval.every=null",
     r"^stop=greedy_solved needs greedy evaluations to stop on: set eval.every \(got null\)$"),
    ("env.id=Pendulum-v1", r"^env.id: 'Pendulum-v1' has a Box action space; DQN needs a Discrete one"),
    ("env.id=NoSuchEnv-v0", r"^env.id: gymnasium cannot make 'NoSuchEnv-v0'"),
    ("seed=-1", r"^seed must be an integer in \[0, 2\*\*32 - 1\]; got -1$"),
    ("seed=4294967296", r"^seed must be an integer in \[0, 2\*\*32 - 1\]; got 4294967296$"),
    ("device=cuda:abc", r"^device must be 'cpu' or 'cuda\[:N\]' with N below the \d+ CUDA device\(s\) this torch sees; "
                        "got 'cuda:abc'$"),
    ("device=tpu", "^device must be 'cpu' or 'cuda"),
])
def test_bad_values_stop_with_one_line_naming_the_key(override, message):
    assert re.search(message, str(_refusal(*override.split())))


@pytest.mark.parametrize("override, key, why", [
    ("agent.lr=abc", "agent.lr", "could not be converted to Float"),
    ("perf.compile=maybe", "perf.compile", "Value 'maybe' is not a valid bool"),
    ("env.threshold=high", "env.threshold", "could not be converted to Float"),
    ("seed=1.5", "seed", "could not be converted to Integer"),
    ("novelty.n_bits=3", "novelty.n_bits", "Key 'n_bits' not in 'AutoEncoderConfig'"),  # another detector's key
])
def test_a_value_of_the_wrong_type_or_another_detectors_key_is_refused_by_hydra_naming_it(override, key, why):
    with pytest.raises(ConfigCompositionException) as err:
        make_config(override)
    assert f"'{key}'" in str(err.value) or key in str(err.value.__cause__)
    assert why in f"{err.value} {err.value.__cause__}"


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal of a device this torch lacks")
def test_cuda_without_a_gpu_is_refused_before_anything_is_built():
    with pytest.raises(ConfigError, match="device must be 'cpu' or 'cuda\\[:N\\]' with N below the 0 CUDA device"):
        validate(make_config("device=cuda"))


def test_missing_env_id_for_the_generic_env_is_named():
    with pytest.raises(ConfigError, match=r"^env.id is not set: give it a gymnasium env id \(env.id=...\)$"):
        validate(make_config("env=gym"))


def test_unknown_group_option_lists_the_valid_ones():
    with pytest.raises(MissingConfigException, match="mountaincar"):
        make_config("env=mountaincat")


def test_build_rejects_a_continuous_env_before_training():
    with pytest.raises(ConfigError, match="Discrete"):
        validate(make_config("env=gym", "env.id=MountainCarContinuous-v0"))


def test_update_timing_scores_episodes_with_a_frozen_copy_and_no_reward_in_the_env():
    parts = build(make_config("env=cartpole", *TINY))
    assert not [t for t in parts.env.transform if isinstance(t, NoveltyReward)]
    assert "intrinsic_reward" not in parts.env.rollout(5, parts.policy)["next"].keys()
    scorer = parts.episode_scorer
    assert scorer.frozen and not parts.novelty.frozen and scorer.detector is parts.novelty.detector
    parts.novelty(TensorDict({("next", "observation"): torch.zeros(3, 4)}, batch_size=[3]))
    assert int(scorer.count) == 3  # the statistics are shared ...
    scorer.intrinsic_reward(torch.zeros(5, 4))
    assert int(parts.novelty.count) == 3  # ... and scoring does not move them


def test_stored_timing_computes_the_reward_in_the_env():
    parts = build(make_config("env=cartpole", "timing=stored", *TINY))
    assert parts.episode_scorer is None
    td = parts.env.rollout(5, parts.policy)
    assert int(parts.novelty.count) == 5 and td["next", "intrinsic_reward"].shape == (5, 1)


def test_logger_backend_without_its_package_says_what_to_install(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "tensorboard" else real(name, *a))
    with pytest.raises(ConfigError, match="logger.backend=tensorboard needs the tensorboard package: pip install tensorboard"):
        validate(make_config("logger.backend=tensorboard"))


@pytest.mark.parametrize("novelty, detector", [("autoencoder", "AutoEncoder"), ("rnd", "RandomNetworkDistillation"),
                                             ("counts", "SimHashCounts")])
@pytest.mark.parametrize("timing", ["stored", "update"])
def test_every_detector_trains_and_resumes_in_the_loop_as_if_never_stopped(novelty, detector, timing, tmp_path):
    from torchrl_novelty.app.checkpoint import load_checkpoint

    tiny = [o for o in TINY if not o.startswith("novelty.")] + (["novelty.hidden=[16]"] if novelty != "counts" else [])
    overrides = ["env=cartpole", f"novelty={novelty}", f"timing={timing}", *tiny]
    built = build(make_config(*overrides)).novelty.detector
    assert detector in (type(built).__name__, type(getattr(built, "detector", None)).__name__)
    whole = train(make_config(*overrides, "budget.max_episodes=4"), tmp_path / "whole")
    assert whole["episodes"] == 4 and whole["updates"] > 0
    train(make_config(*overrides, "budget.max_episodes=2"), tmp_path / "cut")
    assert ("novelty_optimizer" in load_checkpoint(tmp_path / "cut" / "last.pt")["state"]) == (novelty != "counts")
    resumed = train(make_config(*overrides, f"resume={tmp_path / 'cut'}"), tmp_path / "ignored", budget={"max_episodes": 4})
    assert (resumed["episodes"], resumed["frames"], resumed["updates"]) == \
        (whole["episodes"], whole["frames"], whole["updates"])
    assert (tmp_path / "cut" / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()


def test_counts_detector_counts_one_batch_per_update(tmp_path):
    from torchrl_novelty.app.train import train

    tiny = [o for o in TINY if not o.startswith("novelty.")]
    cfg = make_config("env=cartpole", "novelty=counts", *tiny, "budget.max_episodes=2")
    summary = train(cfg, tmp_path)
    parts = build(cfg)
    from torchrl_novelty.app.checkpoint import load_checkpoint

    parts.novelty.load_state_dict(load_checkpoint(tmp_path / "last.pt")["state"]["novelty"])
    assert int(parts.novelty.detector.detector.counts.sum()) == 16 * summary["updates"]


@pytest.mark.parametrize("timing", ["stored", "update"])
def test_paper_experiment_reproduces_the_authors_choices(timing, tmp_path):
    from torchrl_novelty.app.train import train

    cfg = make_config("env=cartpole", "+experiment=paper", f"timing={timing}", *TINY, "budget.max_episodes=2")
    parts = build(cfg)
    assert parts.dqn_loss.loss_function == "logcosh"
    online = parts.dqn_loss.value_network_params.flatten_keys()
    target = parts.dqn_loss.target_value_network_params.flatten_keys()
    assert not any(torch.equal(online[k], target[k]) for k in online.keys() if k.endswith("weight"))
    assert parts.novelty.from_next == (timing == "update")
    assert not any(isinstance(t, NoveltyReward) for t in parts.buffer.transform)  # scored by the loop instead
    assert train(cfg, tmp_path)["episodes"] == 2


def test_rnd_reward_statistics_forget_by_default_and_the_autoencoders_do_not():
    assert build(make_config("env=acrobot", "novelty=rnd", *TINY)).novelty.stats_window == 25600
    assert build(make_config("env=acrobot", *TINY)).novelty.stats_window is None
    assert build(make_config("env=acrobot", "novelty.stats_window=512", *TINY)).novelty.stats_window == 512


def test_update_window_experiment_rescores_sampled_batches_with_forgetting_statistics(tmp_path):
    from torchrl_novelty.app.train import train

    cfg = make_config("env=mountaincar", "+experiment=update_window", *TINY, "budget.max_episodes=1")
    assert cfg.timing.name == "update" and cfg.novelty.stats_window == 25600
    parts = build(cfg)
    assert parts.novelty.stats_window == 25600
    assert any(isinstance(t, NoveltyReward) for t in parts.buffer.transform)  # the buffer rescores each sample
    assert train(cfg, tmp_path)["episodes"] == 1


def test_stored_window_experiment_scores_in_the_env_with_forgetting_statistics(tmp_path):
    from torchrl_novelty.app.train import train

    cfg = make_config("env=mountaincar", "+experiment=stored_window", *TINY, "budget.max_episodes=1")
    assert cfg.timing.name == "stored" and cfg.novelty.stats_window == 2000
    parts = build(cfg)
    assert parts.novelty.stats_window == 2000 and parts.episode_scorer is None  # the env computes the reward
    assert train(cfg, tmp_path)["episodes"] == 1


def test_l2_loss_experiment_uses_the_squared_td_error_alone_or_with_a_window():
    cfg = make_config("env=cartpole", "+experiment=l2_loss", *TINY)
    assert cfg.agent.loss_function == "l2" and cfg.novelty.stats_window is None
    assert build(cfg).dqn_loss.loss_function == "l2"
    both = make_config("env=cartpole", "+experiment=[update_window,l2_loss]", *TINY)
    assert both.agent.loss_function == "l2" and both.novelty.stats_window == 25600 and both.timing.name == "update"


def test_solve_experiment_is_the_greedy_studys_launch():
    from omegaconf import OmegaConf

    study = ("env=cartpole", "+experiment=update_window", "agent.huber_delta=10", "stop=greedy_solved",
             "eval.every=5000", "budget.max_frames=50000")
    named = ("env=cartpole", "+experiment=[solve,update_window]", "agent.huber_delta=10", "budget.max_frames=50000")
    assert OmegaConf.to_container(make_config(*named)) == OmegaConf.to_container(make_config(*study))
    cfg = make_config("env=acrobot", "+experiment=solve")
    assert cfg.stop == "greedy_solved" and cfg.eval.every == 5000 and cfg.eval.confirm_episodes == 100


_LOSS_KWARGS = {"agent.gamma": "gamma", "reward.gamma_intrinsic": "gamma_intrinsic", "reward.beta": "beta",
                "reward.intrinsic_episodic": "intrinsic_episodic"}
_CHANGED = {"gamma": 0.5, "gamma_intrinsic": 0.5, "beta": 3.0, "intrinsic_episodic": False}


def _loss_value(mode: str, **kwargs) -> float:
    torch.manual_seed(0)
    network = TensorDictModule(nn.Linear(3, 2), in_keys=["observation"], out_keys=["action_value"])
    batch = TensorDict({
        "observation": torch.randn(4, 3), "action": torch.tensor([0, 1, 1, 0]),
        ("next", "observation"): torch.randn(4, 3), ("next", "reward"): torch.randn(4, 1),
        ("next", "intrinsic_reward"): torch.rand(4, 1), ("next", "terminated"): torch.tensor([[False], [True]] * 2),
    }, batch_size=[4])
    kwargs = {"gamma": 0.9, "gamma_intrinsic": 0.8, "action_space": "categorical", **kwargs}
    return NoveltyDQNLoss(network, mode, **kwargs)(batch)["loss"].item()


@pytest.mark.parametrize("mode", ["extrinsic", "intrinsic", "sum"])
def test_the_keys_a_reward_mode_is_said_to_ignore_are_those_its_loss_does_not_read(mode):
    ignored = [key for key in _LOSS_KWARGS if reward_mode_ignores(key, mode)]
    for key, kwarg in _LOSS_KWARGS.items():
        changes = _loss_value(mode, **{kwarg: _CHANGED[kwarg]}) != _loss_value(mode)
        assert changes == (key not in ignored), (mode, key)


def test_the_extrinsic_baseline_trains_the_same_under_either_timing(tmp_path):
    # so run.py names timing=... given with reward=extrinsic as a key that changes nothing
    metrics = []
    for timing in ("stored", "update"):
        train(make_config("env=cartpole", *TINY, "reward=extrinsic", f"timing={timing}", "budget.max_episodes=2"),
              tmp_path / timing)
        metrics.append((tmp_path / timing / "metrics.csv").read_text())
    assert metrics[0] == metrics[1] and reward_mode_ignores("timing", "extrinsic")


def test_a_range_of_seeds_reads_as_a_list():
    assert list(make_config("seeds=${range:2,8,2}").seeds) == [2, 4, 6]
    with pytest.raises(ConfigError, match=r"^seeds: .*range:0,x.*give one to three integers"):
        validate(make_config("seeds=${range:0,x}"))
