import math
import re

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import Bounded, Categorical, OneHot
from torchrl.envs import GymEnv, SerialEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_novelty.modules import BoltzmannExploration, DuelingQNetwork, DuelingQValueActor, NonFiniteActionValues


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def _q_td(values) -> TensorDict:
    q = torch.as_tensor(values, dtype=torch.float32)
    return TensorDict(action_value=q, batch_size=q.shape[:-1])


# --- DuelingQNetwork ------------------------------------------------------------------------


def test_dueling_combines_value_and_mean_centred_advantage():
    net = DuelingQNetwork(1, 3, hidden=(1,))
    head = net.heads[0]
    with torch.no_grad():
        net.trunk[0].weight.fill_(1.0)
        head.value.weight.fill_(2.0)
        head.advantage.weight.copy_(torch.tensor([[1.0], [2.0], [6.0]]))
    # trunk(1) = elu(1) = 1; V = 2; A = (1, 2, 6), mean 3 -> Q = 2 + A - 3
    torch.testing.assert_close(net(torch.ones(1, 1)), torch.tensor([[0.0, 1.0, 5.0]]))


def test_trunk_and_head_sizes_follow_the_paper():
    net = DuelingQNetwork(6, 3)
    assert [(m.in_features, m.out_features) for m in net.trunk if isinstance(m, nn.Linear)] == [
        (6, 512), (512, 256)
    ]
    assert isinstance(net.trunk[1], nn.ELU)
    assert net.heads[0].advantage.out_features == 3 and net.heads[0].value.out_features == 1


def test_orthogonal_init_gains_sqrt2_trunk_and_0_01_heads():
    net = DuelingQNetwork(4, 3, hidden=(32, 16))
    first = net.trunk[0].weight  # 32 x 4: orthonormal columns, scaled
    torch.testing.assert_close(first.T @ first, 2.0 * torch.eye(4), atol=1e-4, rtol=0)
    adv = net.heads[0].advantage.weight  # 3 x 16: orthonormal rows, scaled
    torch.testing.assert_close(adv @ adv.T, 1e-4 * torch.eye(3), atol=1e-7, rtol=0)
    assert all(torch.count_nonzero(m.bias) == 0 for m in net.modules() if isinstance(m, nn.Linear))


def test_two_heads_return_extrinsic_and_intrinsic_q():
    net = DuelingQNetwork(4, 2, num_heads=2)
    q_ext, q_int = net(torch.randn(5, 4))
    assert q_ext.shape == q_int.shape == (5, 2)
    assert not torch.allclose(q_ext, q_int)


@pytest.mark.parametrize("kwargs, match", [
    ({"num_heads": 3}, "num_heads must be 1 or 2; got 3"),
    ({"hidden": ()}, "hidden must be a non-empty"),
    ({"hidden": 256}, r"hidden must be a non-empty sequence of layer widths, e.g. \(64, 64\); got 256"),
    ({"hidden": (256, 1.5)}, "every width in hidden must be an integer >= 1; got 1.5"),
    ({"n_actions": 0}, "n_actions must be an integer >= 1; got 0"),
])
def test_bad_network_arguments_name_the_parameter(kwargs, match):
    args = {"n_observations": 4, "n_actions": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        DuelingQNetwork(**args)


def test_observations_of_another_size_are_refused_and_of_another_dtype_cast():
    net = DuelingQNetwork(4, 2, hidden=(8,))
    with pytest.raises(ValueError, match=r"expects observations of 4 features \(shape \[\*B, 4\]\); got shape \(3, 5\)"):
        net(torch.zeros(3, 5))
    obs = torch.randn(3, 4)
    torch.testing.assert_close(net(obs.double()), net(obs))  # a float64 env's observations
    assert net(torch.ones(3, 4, dtype=torch.int64)).dtype == torch.float32


# --- DuelingQValueActor ---------------------------------------------------------------------


def test_actor_writes_greedy_action_and_values():
    actor = DuelingQValueActor(DuelingQNetwork(4, 3), Categorical(3))
    td = actor(TensorDict(observation=torch.randn(7, 4), batch_size=[7]))
    assert td["action_value"].shape == (7, 3)
    assert (td["action"] == td["action_value"].argmax(-1)).all()
    torch.testing.assert_close(td["chosen_action_value"], td["action_value"].max(-1, keepdim=True).values)


def test_dual_actor_acts_on_q_ext_plus_beta_q_int():
    net = DuelingQNetwork(4, 3, num_heads=2)
    actor = DuelingQValueActor(net, Categorical(3), beta=0.5)
    td = actor(TensorDict(observation=torch.randn(7, 4), batch_size=[7]))
    combined = td["action_value_extrinsic"] + 0.5 * td["action_value_intrinsic"]
    torch.testing.assert_close(td["action_value"], combined)
    assert (td["action"] == combined.argmax(-1)).all()


def test_actor_with_one_hot_spec_writes_one_hot_actions():
    actor = DuelingQValueActor(DuelingQNetwork(4, 3), OneHot(3))
    td = actor(TensorDict(observation=torch.randn(5, 4), batch_size=[5]))
    assert td["action"].shape == (5, 3) and (td["action"].sum(-1) == 1).all()
    assert actor.action_space == "one-hot"


def test_actor_rejects_a_continuous_action_spec():
    with pytest.raises(TypeError, match="discrete spec.*got Bounded"):
        DuelingQValueActor(DuelingQNetwork(4, 1), Bounded(-1.0, 1.0, shape=(1,)))


def test_actor_rejects_negative_beta():
    with pytest.raises(ValueError, match="beta must be a finite number >= 0; got -1"):
        DuelingQValueActor(DuelingQNetwork(4, 2, num_heads=2), Categorical(2), beta=-1)


def test_actor_rejects_a_network_with_another_action_count():
    with pytest.raises(ValueError, match="the network has 5 actions, the action spec 2; build it with n_actions=2"):
        DuelingQValueActor(DuelingQNetwork(4, 5), Categorical(2))


def test_setting_beta_changes_how_the_actor_combines_the_heads():
    actor = DuelingQValueActor(DuelingQNetwork(4, 3, num_heads=2), Categorical(3), beta=0.1)
    actor.beta = 5.0
    td = actor(TensorDict(observation=torch.randn(7, 4), batch_size=[7]))
    torch.testing.assert_close(td["action_value"], td["action_value_extrinsic"] + 5.0 * td["action_value_intrinsic"])
    with pytest.raises(ValueError, match="beta must be a finite number >= 0; got -2"):
        actor.beta = -2


# --- BoltzmannExploration -------------------------------------------------------------------


def test_temperature_schedule_is_exact_after_n_steps():
    explore = BoltzmannExploration(Categorical(2))  # the paper: 1.0 -> 0.01 by 1e-5 per frame
    for _ in range(1000):
        explore.step()
    assert explore.temperature.item() == pytest.approx(1.0 - 1000 * 1e-5, abs=1e-7)
    explore.step(49_000)
    assert explore.temperature.item() == pytest.approx(0.5, abs=1e-7)
    explore.step(10**6)
    assert explore.temperature.item() == pytest.approx(0.01, abs=1e-9)
    assert int(explore.frames) == 1000 + 49_000 + 10**6


def test_near_greedy_at_low_temperature():
    explore = BoltzmannExploration(Categorical(3), init_temperature=1e-3, min_temperature=1e-3)
    td = explore(_q_td([[0.0, 0.1, 0.05]] * 2000))
    assert (td["action"] == 1).float().mean() > 0.99


def test_near_uniform_at_high_temperature():
    explore = BoltzmannExploration(Categorical(3), init_temperature=1e3)
    actions = explore(_q_td([[0.0, 1.0, 2.0]] * 30_000))["action"]
    freqs = torch.bincount(actions, minlength=3).float() / actions.numel()
    torch.testing.assert_close(freqs, torch.full((3,), 1 / 3), atol=0.02, rtol=0)


def test_samples_follow_softmax_of_q_over_t():
    explore = BoltzmannExploration(Categorical(2), init_temperature=0.5)
    actions = explore(_q_td([[0.0, 0.5]] * 40_000))["action"]
    p1 = 1 / (1 + math.exp(-0.5 / 0.5))
    assert actions.float().mean().item() == pytest.approx(p1, abs=0.01)


@pytest.mark.parametrize("etype", [ExplorationType.DETERMINISTIC, ExplorationType.MODE])
def test_greedy_under_deterministic_exploration(etype):
    explore = BoltzmannExploration(Categorical(3), init_temperature=1e3)
    with set_exploration_type(etype):
        actions = explore(_q_td([[0.0, 2.0, 1.0]] * 500))["action"]
    assert (actions == 1).all()


def test_one_hot_spec_gives_one_hot_samples():
    explore = BoltzmannExploration(OneHot(3))
    action = explore(_q_td([[0.0, 1.0, 2.0]] * 4))["action"]
    assert action.shape == (4, 3) and (action.sum(-1) == 1).all()


def test_schedule_is_in_state_dict():
    a, b = BoltzmannExploration(Categorical(2)), BoltzmannExploration(Categorical(2))
    a.step(12_345)
    b.load_state_dict(a.state_dict())
    assert b.temperature.item() == a.temperature.item() and int(b.frames) == 12_345


@pytest.mark.parametrize("kwargs, match", [
    ({"min_temperature": 0.0}, "min_temperature must be > 0; got 0.0"),
    ({"init_temperature": 0.001}, "init_temperature must be >= min_temperature"),
    ({"decay": -1.0}, "decay must be >= 0; got -1.0"),
])
def test_bad_schedule_names_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BoltzmannExploration(Categorical(2), **kwargs)


@pytest.mark.parametrize("frames", [-5, 0.5, True, torch.tensor(0.5), torch.tensor([1, 2]), torch.tensor(-1)])
def test_a_step_of_other_than_a_whole_non_negative_number_of_frames_is_refused(frames):
    explore = BoltzmannExploration(Categorical(2))
    with pytest.raises(ValueError, match=re.escape(f"frames must be an integer >= 0; got {frames!r}")):
        explore.step(frames)
    assert int(explore.frames) == 0 and explore.temperature.item() == 1.0


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 3e38])  # 3e38 / temperature 0.5 overflows
def test_sampling_from_non_finite_action_values_names_them(bad):
    explore = BoltzmannExploration(Categorical(2), init_temperature=0.5)
    td = TensorDict({"action_value": torch.tensor([[0.0, 1.0], [bad, 0.0]])}, batch_size=[2])
    with set_exploration_type(ExplorationType.RANDOM), pytest.raises(
            NonFiniteActionValues, match="'action_value' holds NaN or inf values, or values too large for temperature 0.5"):
        explore(td)


def test_exploration_rejects_a_continuous_action_spec():
    with pytest.raises(TypeError, match="discrete spec"):
        BoltzmannExploration(Bounded(-1.0, 1.0, shape=(1,)))


@pytest.mark.parametrize("categorical", [True, False])
def test_actor_and_exploration_drive_a_collector(categorical):
    env = GymEnv("CartPole-v1", categorical_action_encoding=categorical)
    env.set_seed(0)
    actor = DuelingQValueActor(DuelingQNetwork(4, 2, hidden=(16,)), env.action_spec)
    explore = BoltzmannExploration(env.action_spec)
    collector = Collector(env, actor.exploring(explore), frames_per_batch=20, total_frames=40)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    assert env.action_spec.is_in(batches[0]["action"])


@pytest.mark.parametrize("composite", [True, False])
def test_actor_and_exploration_take_a_batched_envs_action_spec(composite):
    env = SerialEnv(2, lambda: GymEnv("CartPole-v1"))  # its action spec has the env's batch dim: [2, 2]
    env.set_seed(0)
    spec = env.full_action_spec if composite else env.action_spec
    actor = DuelingQValueActor(DuelingQNetwork(4, 2, num_heads=2, hidden=(16,)), spec)
    for policy in (actor, actor.exploring(BoltzmannExploration(spec))):
        rollout = env.rollout(5, policy)
        assert rollout["action"].shape == (2, 5, 2) and env.action_spec.is_in(rollout["action"][:, 0])
    env.close()


@pytest.mark.parametrize("num_heads", [1, 2])
def test_exploring_policy_draws_what_actor_then_exploration_draws(num_heads):
    actor = DuelingQValueActor(DuelingQNetwork(4, 3, num_heads=num_heads), Categorical(3), beta=0.5)
    explore = BoltzmannExploration(Categorical(3), init_temperature=0.5)
    obs = TensorDict(observation=torch.randn(500, 4), batch_size=[500])
    draws = []
    for policy in (TensorDictSequential(actor, explore), actor.exploring(explore)):
        torch.manual_seed(0)
        draws.append(policy(obs.clone()))
    assert torch.equal(draws[0]["action"], draws[1]["action"])
    torch.testing.assert_close(draws[0]["action_value"], draws[1]["action_value"], rtol=0, atol=0)
    assert "chosen_action_value" not in draws[1].keys()
    assert draws[0]["action"].unique().numel() == 3  # it explored
    assert set(actor.exploring(explore).parameters()) == set(actor.parameters())


def test_actor_state_dict_holds_each_parameter_once():
    actor = DuelingQValueActor(DuelingQNetwork(4, 2, hidden=(8,)), Categorical(2))
    assert len(actor.state_dict()) == len(list(actor.parameters())) == 6
    assert actor.q_network is actor.module[0]
