import functools

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement, TensorDictReplayBuffer
from torchrl.envs import Compose, GymEnv, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.testing.mocking_classes import NestedCountingEnv

from torchrl_novelty.detectors import AutoEncoder, NoveltyDetector
from torchrl_novelty.transforms import NoveltyReward


class FixedNovelty(NoveltyDetector):
    """A detector whose novelty is the observation's first feature: errors chosen by hand."""

    n_features = 1

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def novelty(self, obs):
        return obs[..., :1] * self.scale

    def loss(self, obs):
        return self.scale * 0


def _make_transform() -> NoveltyReward:
    return NoveltyReward(AutoEncoder(4))


def _make_env():
    return TransformedEnv(GymEnv("CartPole-v1"), _make_transform())


def _transitions(n: int = 6, n_features: int = 4) -> TensorDict:
    return TensorDict(
        {"observation": torch.randn(n, n_features), ("next", "observation"): torch.randn(n, n_features)},
        batch_size=[n],
    )


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


# --- TorchRL's transform battery -------------------------------------------------------------


def test_single_trans_env_check():
    env = _make_env()
    check_env_specs(env)
    assert "intrinsic_reward" in env.full_reward_spec.keys()


def test_serial_trans_env_check():
    env = SerialEnv(2, _make_env)
    check_env_specs(env)
    env.close()


def test_parallel_trans_env_check():
    env = ParallelEnv(2, _make_env, mp_start_method="fork")
    try:
        check_env_specs(env)
    finally:
        env.close()


def test_trans_serial_env_check():
    env = TransformedEnv(SerialEnv(2, lambda: GymEnv("CartPole-v1")), _make_transform())
    check_env_specs(env)
    td = env.rollout(3)
    assert td["next", "intrinsic_reward"].shape == (2, 3, 1)
    env.close()


def test_trans_parallel_env_check():
    env = TransformedEnv(
        ParallelEnv(2, functools.partial(GymEnv, "CartPole-v1"), mp_start_method="fork"), _make_transform()
    )
    try:
        check_env_specs(env)
        assert env.rollout(3)["next", "intrinsic_reward"].shape == (2, 3, 1)
    finally:
        env.close()


def test_transform_no_env():
    t = _make_transform()
    td = t(_transitions())
    reward = td["next", "intrinsic_reward"]
    assert reward.shape == (6, 1)
    assert ((reward >= 0) & (reward <= 6)).all()
    assert int(t.count) == 6


def test_transform_compose():
    t = Compose(_make_transform())
    td = t(_transitions())
    assert td["next", "intrinsic_reward"].shape == (6, 1)


def test_transform_env_reset_has_no_reward_and_step_has_one():
    env = _make_env()
    env.set_seed(0)
    td = env.reset()
    assert "intrinsic_reward" not in td.keys()
    td = env.rand_step(td)
    assert td["next", "intrinsic_reward"].shape == (1,)
    assert td["next", "reward"].item() == 1.0  # the extrinsic reward is untouched
    assert int(env.transform.count) == 1


def test_env_reward_is_that_of_the_next_state():
    detector = AutoEncoder(4)
    env = TransformedEnv(GymEnv("CartPole-v1"), NoveltyReward(detector).freeze())
    env.set_seed(0)
    td = env.rollout(4)
    reference = NoveltyReward(detector)
    reference.stats.load_state_dict(env.transform.stats.state_dict())
    expected = reference.freeze().intrinsic_reward(td["next", "observation"])
    torch.testing.assert_close(td["next", "intrinsic_reward"], expected)


def test_transform_model():
    model = nn.Sequential(_make_transform(), nn.Identity())
    td = model(_transitions())
    assert td["next", "intrinsic_reward"].shape == (6, 1)


@pytest.mark.parametrize("rb_class", [ReplayBuffer, TensorDictReplayBuffer])
def test_transform_rb(rb_class):
    t = _make_transform()
    rb = rb_class(storage=LazyTensorStorage(20), batch_size=5)
    rb.append_transform(t)
    rb.extend(_transitions(10))
    batch = rb.sample()
    assert batch["next", "intrinsic_reward"].shape == (5, 1)
    assert int(t.count) == 5


def test_transform_inverse_is_identity():
    # NoveltyReward only writes a reward; there is nothing to invert on the way into a buffer.
    t = _make_transform()
    td = _transitions()
    before = td.clone()
    out = t.inv(td)
    assert "intrinsic_reward" not in out["next"].keys()
    assert (out == before).all()


def test_nested_keys():
    t = NoveltyReward(AutoEncoder(4), in_keys=[("agent", "obs")], out_keys=[("agent", "bonus")])
    td = TensorDict({("next", "agent", "obs"): torch.randn(3, 4)}, batch_size=[3])
    assert t(td)["next", "agent", "bonus"].shape == (3, 1)


# --- The maths of eq. 3 ---------------------------------------------------------------------


def test_stats_match_numpy_over_several_batches():
    t = NoveltyReward(FixedNovelty())
    batches = [torch.randn(n, 1) * 3 + 2 for n in (1, 5, 17, 64)]
    for batch in batches:
        t(TensorDict({("next", "observation"): batch}, batch_size=[batch.shape[0]]))
    seen = torch.cat(batches).squeeze(-1).double().numpy()
    assert int(t.count) == seen.size
    np.testing.assert_allclose(t.mean.item(), seen.mean(), rtol=1e-6)
    np.testing.assert_allclose(t.std.item(), seen.std(), rtol=1e-5)


def test_reward_standardises_with_the_stats_including_the_batch():
    t = NoveltyReward(FixedNovelty())
    errors = torch.tensor([[1.0], [2.0], [3.0], [10.0]])
    reward = t.intrinsic_reward(errors)
    e = errors.squeeze(-1).numpy()
    expected = np.clip((e - e.mean()) / e.std(), 0, 6)
    np.testing.assert_allclose(reward.squeeze(-1).numpy(), expected, rtol=1e-6)


def test_relu6_caps_reward_at_six_and_floors_at_zero():
    t = NoveltyReward(FixedNovelty())
    t.intrinsic_reward(torch.zeros(1000, 1))
    t.intrinsic_reward(torch.ones(1000, 1))  # mean 0.5, std 0.5
    t.freeze()
    reward = t.intrinsic_reward(torch.tensor([[-100.0], [0.5], [1.0], [100.0]]))
    torch.testing.assert_close(reward, torch.tensor([[0.0], [0.0], [1.0], [6.0]]))


def test_max_reward_sets_the_cap():
    t = NoveltyReward(FixedNovelty(), max_reward=2.0)
    t.intrinsic_reward(torch.tensor([[0.0], [1.0]]))
    assert t.freeze().intrinsic_reward(torch.tensor([[50.0]])).item() == 2.0


def test_stats_window_weighs_a_batch_by_b_over_window_plus_b():
    t = NoveltyReward(FixedNovelty(), stats_window=4)
    t.intrinsic_reward(torch.full((8, 1), 10.0))  # count 0 -> 8: the first batch counts whole
    t.intrinsic_reward(torch.zeros(4, 1))  # count capped at 4 first, so this batch has weight 4 / 8
    assert int(t.count) == 8
    assert t.mean.item() == pytest.approx(5.0)
    assert t.std.item() == pytest.approx(5.0)  # two equal halves at 10 and 0


def test_stats_window_lets_the_reward_recover_after_the_errors_drop():
    errors = [torch.randn(256, 1) + 100.0 for _ in range(50)] + [torch.randn(256, 1) + 1.0 for _ in range(50)]
    forgetting, all_time = NoveltyReward(FixedNovelty(), stats_window=1024), NoveltyReward(FixedNovelty())
    for batch in errors:
        forgetting.intrinsic_reward(batch), all_time.intrinsic_reward(batch)
    assert all_time.mean.item() > 40.0 and forgetting.mean.item() < 2.0
    novel = torch.tensor([[4.0]])  # 3 sigma above the recent errors
    assert all_time.freeze().intrinsic_reward(novel).item() == 0.0
    assert forgetting.freeze().intrinsic_reward(novel).item() > 2.0


def test_first_error_gives_a_finite_zero_reward():
    t = NoveltyReward(FixedNovelty())
    assert t.intrinsic_reward(torch.tensor([[5.0]])).item() == 0.0


def test_an_empty_batch_leaves_the_stats_and_later_rewards_finite():
    t = NoveltyReward(FixedNovelty())
    t.intrinsic_reward(torch.tensor([[1.0], [3.0]]))
    assert t.intrinsic_reward(torch.empty(0, 1)).shape == (0, 1)
    assert int(t.count) == 2 and t.mean.item() == 2.0
    assert t.intrinsic_reward(torch.tensor([[4.0]])).isfinite().all()


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_error_gets_a_nan_reward_and_stays_out_of_the_stats(bad):
    t = NoveltyReward(FixedNovelty())
    t.intrinsic_reward(torch.tensor([[1.0], [3.0]]))
    reward = t.intrinsic_reward(torch.tensor([[bad], [2.0]]))  # a NaN observation, a diverged detector
    assert reward[0].isnan() and reward[1].isfinite()
    assert int(t.count) == 3 and t.mean.item() == 2.0
    assert t.intrinsic_reward(torch.tensor([[4.0]])).isfinite().all()


def test_a_single_key_may_be_given_as_a_string():
    t = NoveltyReward(FixedNovelty(), in_keys="obs", out_keys="bonus")
    assert t.in_keys == ["obs"] and t.out_keys == ["bonus"]


def test_a_tuple_is_one_nested_key_as_in_torchrl():
    t = NoveltyReward(AutoEncoder(4), in_keys=("agent", "obs"), out_keys=("agent", "bonus"))
    assert t.in_keys == [("agent", "obs")] and t.out_keys == [("agent", "bonus")]


@pytest.mark.parametrize("out_key", [("data", "intrinsic_reward"), "intrinsic_reward"])
def test_a_per_group_observation_gets_a_reward_per_group(out_key):
    # observations of shape [3 groups, 1], the env's reward at the root of shape [1]: the reward spec
    # took the env reward's shape and the rollout failed in torch's view()
    env = TransformedEnv(NestedCountingEnv(nest_reward=False, nest_done=False),
                         NoveltyReward(AutoEncoder(1), in_keys=("data", "states"), out_keys=out_key))
    assert env.full_reward_spec[out_key].shape == (3, 1)
    check_env_specs(env)
    assert env.rollout(4)["next", out_key].shape == (4, 3, 1)


def test_a_cast_reaches_the_detector_and_leaves_the_stats_float64():
    torch.manual_seed(0)
    t = NoveltyReward(AutoEncoder(3)).to(torch.bfloat16)
    assert next(t.detector.parameters()).dtype == torch.bfloat16
    for _ in range(300):  # a bf16 count would stop at 256
        t.intrinsic_reward(torch.randn(1, 3))
    assert t.stats.mean.dtype == torch.float64 and int(t.count) == 300


@pytest.mark.parametrize("compose", [False, True])
def test_casting_the_transform_in_an_env_recasts_the_reward_spec(compose):
    transform = _make_transform()
    env = TransformedEnv(GymEnv("CartPole-v1"), Compose(transform) if compose else transform)
    assert env.reward_spec["intrinsic_reward"].dtype == torch.float32  # the specs are built and cached
    transform.to(torch.float64)
    assert env.reward_spec["intrinsic_reward"].dtype == torch.float64
    check_env_specs(env)


def test_a_cast_in_a_replay_buffer_leaves_the_buffer_working():
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
    rb.append_transform(NoveltyReward(FixedNovelty()))
    rb.transform[0].to(torch.float64)
    rb.extend(_transitions(n_features=1))
    assert rb.sample(4)["next", "intrinsic_reward"].dtype == torch.float64


def test_frozen_stats_stay_put_and_unfreeze_resumes():
    env = _make_env()
    env.rollout(5)
    t = env.transform.freeze()
    snapshot = {k: v.clone() for k, v in t.stats.state_dict().items()}
    env.rollout(5)
    t(_transitions())
    for key, value in t.stats.state_dict().items():
        torch.testing.assert_close(value, snapshot[key])
    t.unfreeze()(_transitions())
    assert int(t.count) == int(snapshot["count"]) + 6


def test_stats_update_in_eval_mode():
    t = _make_transform().eval()
    t(_transitions())
    assert int(t.count) == 6


def test_replay_buffer_path_recomputes_the_reward_with_the_current_detector():
    detector = AutoEncoder(4)
    t = NoveltyReward(detector)
    data = _transitions(64)
    t(data.clone())  # statistics of the untrained detector's errors, then held still
    t.freeze()
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(64), batch_size=64,
                                sampler=SamplerWithoutReplacement(shuffle=False))  # every row, in order
    rb.append_transform(t)
    rb.extend(data)
    assert ("next", "intrinsic_reward") not in rb.storage[:].keys(True)  # stored without it: scored at sampling
    before = rb.sample()["next", "intrinsic_reward"]
    torch.testing.assert_close(rb.sample()["next", "intrinsic_reward"], before)  # same detector: same rewards
    optim = torch.optim.Adam(detector.parameters(), lr=1e-2)
    for _ in range(50):
        optim.zero_grad()
        detector.loss(data["next", "observation"][:32]).backward()
        optim.step()
    after = rb.sample()["next", "intrinsic_reward"]
    torch.testing.assert_close(after, t(data.clone())["next", "intrinsic_reward"])  # the trained detector's
    assert not torch.allclose(before, after)


def test_clone_shares_the_detector_and_stats():
    t = _make_transform()
    c = t.clone()
    assert c.detector is t.detector
    c(_transitions())
    assert int(t.count) == 6


def test_state_dict_round_trips_detector_and_stats():
    t = _make_transform()
    t(_transitions(50))
    u = _make_transform()
    u.load_state_dict(t.state_dict())
    for key in ("stats.mean", "stats.var", "stats.count", "detector.encoder.0.weight"):
        torch.testing.assert_close(u.state_dict()[key], t.state_dict()[key])
    td = _transitions()
    t.freeze(), u.freeze()
    torch.testing.assert_close(
        t(td.clone())["next", "intrinsic_reward"], u(td.clone())["next", "intrinsic_reward"]
    )


# --- Bad input ------------------------------------------------------------------------------


def test_missing_in_key_names_the_key_and_what_is_there():
    t = NoveltyReward(AutoEncoder(4), in_keys=["pixels"])
    with pytest.raises(KeyError, match="'pixels' not found under 'next'.*observation"):
        t(_transitions())


def test_missing_next_entry_is_explained():
    with pytest.raises(KeyError, match="expects transitions with a 'next' entry"):
        _make_transform()(TensorDict(observation=torch.randn(2, 4), batch_size=[2]))


def test_detector_without_novelty_is_rejected():
    message = r"detector must have a novelty\(obs\) method \(see torchrl_novelty.detectors\); got Linear"
    with pytest.raises(TypeError, match=message):
        NoveltyReward(nn.Linear(4, 4))


@pytest.mark.parametrize("kwargs, match", [
    ({"max_reward": 0.0}, "max_reward must be > 0; got 0.0"),
    ({"eps": -1.0}, "eps must be > 0; got -1.0"),
    ({"in_keys": ["a", "b"]}, "exactly one in_key"),
    ({"stats_window": 0}, "stats_window must be None or an integer >= 1; got 0"),
])
def test_bad_arguments_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NoveltyReward(AutoEncoder(4), **kwargs)


def test_from_next_false_scores_the_state_the_step_started_from():
    detector = AutoEncoder(4)
    env = TransformedEnv(GymEnv("CartPole-v1"), NoveltyReward(detector, from_next=False).freeze())
    env.set_seed(0)
    td = env.rollout(4)
    reference = NoveltyReward(detector).freeze()
    torch.testing.assert_close(td["next", "intrinsic_reward"], reference.intrinsic_reward(td["observation"]))
    assert not torch.allclose(td["next", "intrinsic_reward"], reference.intrinsic_reward(td["next", "observation"]))
