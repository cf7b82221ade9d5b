"""Loss targets on a 2-state, 2-action toy problem, computed by hand.

States are one-hot observations; Q-values come from lookup tables, so every target below
is arithmetic on the tables' entries.

Batch (two transitions):
    row 0: s0 --a=1--> s1, reward 1.0, intrinsic 0.5, not terminated
    row 1: s1 --a=0--> s0, reward -1.0, intrinsic 2.0, terminated
"""

import copy
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical
from torchrl.objectives import SoftUpdate

from torchrl_novelty.detectors import AutoEncoder
from torchrl_novelty.modules import HEAD_KEYS, DuelingQNetwork, DuelingQValueActor
from torchrl_novelty.objectives import NoveltyDQNLoss, NoveltyLoss

Q_EXT = [[1.0, 2.0], [3.0, 0.0]]  # Q(s0, .), Q(s1, .)
Q_INT = [[0.0, 6.0], [0.0, 4.0]]


class TableQ(nn.Module):
    def __init__(self, *tables):
        super().__init__()
        self.tables = nn.ParameterList(nn.Parameter(torch.tensor(t)) for t in tables)

    def forward(self, obs):
        values = [obs @ table for table in self.tables]
        return values[0] if len(values) == 1 else tuple(values)


def _table_network(*tables) -> TensorDictModule:
    out_keys = ["action_value"] if len(tables) == 1 else list(HEAD_KEYS)
    return TensorDictModule(TableQ(*tables), in_keys=["observation"], out_keys=out_keys)


def _batch(terminated=(False, True), truncated=(False, False)) -> TensorDict:
    eye = torch.eye(2)
    return TensorDict(
        {
            "observation": eye[[0, 1]],
            "action": torch.tensor([1, 0]),
            ("next", "observation"): eye[[1, 0]],
            ("next", "reward"): torch.tensor([[1.0], [-1.0]]),
            ("next", "intrinsic_reward"): torch.tensor([[0.5], [2.0]]),
            ("next", "terminated"): torch.tensor(terminated).unsqueeze(-1),
            ("next", "truncated"): torch.tensor(truncated).unsqueeze(-1),
            ("next", "done"): torch.tensor(terminated).unsqueeze(-1) | torch.tensor(truncated).unsqueeze(-1),
        },
        batch_size=[2],
    )


def _loss(mode, *tables, **kwargs) -> NoveltyDQNLoss:
    kwargs = {"loss_function": "l2", "gamma": 0.9, "gamma_intrinsic": 0.5, "action_space": "categorical", **kwargs}
    return NoveltyDQNLoss(_table_network(*tables), mode, **kwargs)


def _check(loss_fn, batch, predictions, targets, key="loss"):
    out = loss_fn(batch)
    pred, target = torch.tensor(predictions), torch.tensor(targets)
    torch.testing.assert_close(out[key], ((pred - target) ** 2).mean())
    return out


# --- Targets by hand ------------------------------------------------------------------------


def test_extrinsic_target_bootstraps_unless_terminated():
    batch = _batch()
    # row 0: a* = argmax Q(s1) = 0 -> y = 1 + 0.9 * 3 = 3.7; row 1 terminated -> y = -1
    _check(_loss("extrinsic", Q_EXT), batch, [2.0, 3.0], [3.7, -1.0])
    torch.testing.assert_close(batch["td_error"], torch.tensor([[1.7], [4.0]]))


@pytest.mark.parametrize("dtype", [torch.int64, torch.uint8, torch.float32])
def test_a_terminated_flag_of_another_dtype_discounts_as_a_bool_one(dtype):
    batch = _batch()
    batch["next", "terminated"] = batch["next", "terminated"].to(dtype)  # ~1 is -2 as int64, 254 as uint8
    _check(_loss("extrinsic", Q_EXT), batch, [2.0, 3.0], [3.7, -1.0])


def test_truncated_transition_bootstraps():
    batch = _batch(terminated=(False, False), truncated=(False, True))
    # row 1: a* = argmax Q(s0) = 1 -> y = -1 + 0.9 * 2 = 0.8
    _check(_loss("extrinsic", Q_EXT), batch, [2.0, 3.0], [3.7, 0.8])


def test_intrinsic_mode_learns_only_the_intrinsic_reward_with_its_own_gamma():
    # y0 = 0.5 + 0.5 * 3, y1 = 2.0 (terminated)
    out = _check(_loss("intrinsic", Q_EXT), _batch(), [2.0, 3.0], [2.0, 2.0])
    assert "loss_extrinsic" not in out.keys()
    torch.testing.assert_close(out["loss_intrinsic"], out["loss"].detach())


def test_sum_mode_adds_beta_times_the_intrinsic_reward():
    # eq. 4 with beta 2: r0 = 1 + 2 * 0.5 = 2 -> y0 = 2 + 0.9 * 3; r1 = -1 + 2 * 2 = 3
    _check(_loss("sum", Q_EXT, beta=2.0), _batch(), [2.0, 3.0], [4.7, 3.0])


def test_double_dqn_picks_the_next_action_with_the_online_network():
    loss_fn = _loss("extrinsic", Q_EXT, double_dqn=True)
    with torch.no_grad():  # the online net now prefers action 1 in s1; the target net is unchanged
        loss_fn.value_network_params.flatten_keys()["module.tables.0"].copy_(
            torch.tensor([[0.0, 0.0], [0.0, 5.0]])
        )
    # row 0: a* = 1 (online), valued by the target: Q_target(s1, 1) = 0 -> y = 1
    _check(loss_fn, _batch(), [0.0, 0.0], [1.0, -1.0])


def test_without_double_dqn_the_target_network_picks_the_action():
    loss_fn = _loss("extrinsic", Q_EXT)
    with torch.no_grad():
        loss_fn.value_network_params.flatten_keys()["module.tables.0"].copy_(
            torch.tensor([[0.0, 0.0], [0.0, 5.0]])
        )
    _check(loss_fn, _batch(), [0.0, 0.0], [3.7, -1.0])


def test_dual_next_action_comes_from_the_combined_q():
    # beta 1: Q_ext + Q_int at s1 = (3, 4) -> a* = 1: y_ext0 = 1 + 0.9 * 0, y_int0 = 0.5 + 0.5 * 4
    loss_fn = _loss("dual", Q_EXT, Q_INT, beta=1.0)
    batch = _batch()
    out = _check(loss_fn, batch, [2.0, 3.0], [1.0, -1.0], key="loss_extrinsic")
    _check(loss_fn, batch, [6.0, 0.0], [2.5, 2.0], key="loss_intrinsic")
    torch.testing.assert_close(out["loss"].detach(), out["loss_extrinsic"] + out["loss_intrinsic"])
    torch.testing.assert_close(batch["td_error"], torch.tensor([[1.0 + 3.5], [4.0 + 2.0]]))
    # beta 0.1: (3, 0.4) -> a* = 0: y_ext0 = 1 + 0.9 * 3, y_int0 = 0.5 + 0.5 * 0
    loss_fn = _loss("dual", Q_EXT, Q_INT, beta=0.1)
    _check(loss_fn, _batch(), [2.0, 3.0], [3.7, -1.0], key="loss_extrinsic")
    _check(loss_fn, _batch(), [6.0, 0.0], [0.5, 2.0], key="loss_intrinsic")


def test_non_episodic_intrinsic_head_bootstraps_through_termination():
    # row 1 is terminated: the extrinsic target stops, the intrinsic one goes on from s0:
    # Q_ext + Q_int at s0 = (1, 8) -> a* = 1 -> y_int1 = 2 + 0.5 * 6 = 5
    loss_fn = _loss("dual", Q_EXT, Q_INT, intrinsic_episodic=False)
    _check(loss_fn, _batch(), [2.0, 3.0], [1.0, -1.0], key="loss_extrinsic")
    _check(loss_fn, _batch(), [6.0, 0.0], [2.5, 5.0], key="loss_intrinsic")


@pytest.mark.parametrize("loss_function", ["smooth_l1", "logcosh"])
def test_loss_functions_on_the_same_errors(loss_function):
    errors = torch.tensor([3.7 - 2.0, -1.0 - 3.0])
    expected = {
        "smooth_l1": torch.nn.functional.smooth_l1_loss(errors, torch.zeros(2)),
        "logcosh": torch.log(torch.cosh(errors)).mean(),
    }[loss_function]
    out = _loss("extrinsic", Q_EXT, loss_function=loss_function)(_batch())
    torch.testing.assert_close(out["loss"], expected)


def test_huber_delta_caps_each_samples_gradient_at_delta():
    # errors Q - y: -1.7 (row 0, quadratic under delta 2) and 4.0 (row 1, linear past it)
    network = _table_network(Q_EXT)
    loss_fn = NoveltyDQNLoss(network, "extrinsic", gamma=0.9, loss_function="smooth_l1", huber_delta=2.0,
                                action_space="categorical")
    out = loss_fn(_batch())
    torch.testing.assert_close(out["loss"], torch.tensor((0.5 * 1.7**2 + 2.0 * (4.0 - 1.0)) / 2))
    out["loss"].backward()
    grad = network.module.tables[0].grad
    torch.testing.assert_close(grad, torch.tensor([[0.0, -1.7 / 2], [2.0 / 2, 0.0]]))


def test_logcosh_does_not_overflow_on_large_errors():
    loss_fn = _loss("extrinsic", [[1e4, 0.0], [0.0, 0.0]], loss_function="logcosh")
    batch = _batch()
    batch["action"] = torch.tensor([0, 0])
    out = loss_fn(batch)
    expected = ((1e4 - (1.0 + 0.9 * 0.0)) - math.log(2.0) + math.log(math.cosh(1.0))) / 2
    torch.testing.assert_close(out["loss"], torch.tensor(expected, dtype=torch.float32))


# --- The target network ---------------------------------------------------------------------


def test_target_network_starts_as_a_copy_and_soft_updates():
    loss_fn = _loss("extrinsic", Q_EXT)
    online = loss_fn.value_network_params.flatten_keys()["module.tables.0"]
    target = loss_fn.target_value_network_params.flatten_keys()["module.tables.0"]
    torch.testing.assert_close(target, online.data)
    assert target.data_ptr() != online.data_ptr()
    updater = SoftUpdate(loss_fn, tau=0.01)
    with torch.no_grad():
        online.add_(1.0)
    updater.step()
    torch.testing.assert_close(target, torch.tensor(Q_EXT) + 0.01)


def test_targets_follow_the_target_params_through_a_load_a_cast_and_a_deepcopy():
    loss_fn = _loss("extrinsic", Q_EXT)
    loss_fn.load_state_dict(_loss("extrinsic", [[0.0, 0.0], [5.0, 0.0]]).state_dict())
    # online and target are now the loaded table: y0 = 1 + 0.9 * Q(s1, 0) = 5.5
    _check(loss_fn, _batch(), [0.0, 5.0], [5.5, -1.0])
    loss_fn = copy.deepcopy(loss_fn.to(torch.float64))
    with torch.no_grad():  # the cast and the copy made new target tensors; change them in place
        loss_fn.target_value_network_params.flatten_keys()["module.tables.0"].copy_(
            torch.tensor([[0.0, 0.0], [2.0, 0.0]])
        )
    batch = _batch().apply(lambda t: t.double() if t.is_floating_point() else t)
    out = loss_fn(batch)  # y0 = 1 + 0.9 * 2 = 2.8, y1 = -1
    assert out["loss"].dtype == torch.float64
    torch.testing.assert_close(out["loss"], torch.tensor(((0.0 - 2.8) ** 2 + (5.0 + 1.0) ** 2) / 2, dtype=torch.float64))


def test_a_loss_cast_to_float64_computes_its_td_errors_in_float64():
    tiny = 2.0**-40  # lost in float32: 2 + tiny rounds to 2
    loss_fn = _loss("extrinsic", Q_EXT).to(torch.float64)
    with torch.no_grad():
        loss_fn.value_network_params.flatten_keys()["module.tables.0"][0, 1] += tiny  # Q(s0, 1) = 2 + tiny
    batch = _batch().apply(lambda t: t.double() if t.is_floating_point() else t)
    loss_fn(batch)
    one, gamma, three = (torch.tensor(x, dtype=torch.float64) for x in (1.0, 0.9, 3.0))
    expected = (torch.tensor(2.0 + tiny, dtype=torch.float64) - (one + gamma * three)).abs()
    torch.testing.assert_close(batch["td_error"][0, 0], expected, rtol=0, atol=0)


@pytest.mark.parametrize("mode", ["extrinsic", "intrinsic", "sum", "dual"])
@pytest.mark.parametrize("loss_function", ["smooth_l1", "l2", "logcosh"])
def test_float64_rewards_train_a_float32_network_in_float32(mode, loss_function):
    # e.g. the intrinsic reward of a NoveltyReward cast to float64
    tables = (Q_EXT, Q_INT) if mode == "dual" else (Q_EXT,)
    loss_fn = _loss(mode, *tables, loss_function=loss_function)
    batch = _batch()
    for key in (("next", "reward"), ("next", "intrinsic_reward")):
        batch[key] = batch[key].double()
    out = loss_fn(batch)
    out["loss"].backward()  # smooth L1's backward refused float64 targets for float32 predictions
    assert out["loss"].dtype == batch["td_error"].dtype == torch.float32
    assert all(p.grad is not None for p in loss_fn.value_network_params.values(True, True))


@pytest.mark.parametrize("how", ["deepcopy", "assigning load"])
def test_the_loss_trains_its_own_parameters_after_a_deepcopy_or_an_assigning_load(how):
    loss_fn = _loss("extrinsic", Q_EXT)
    if how == "deepcopy":  # Q(s0, 1) = 2, Q(s1, 0) = 3; y0 = 1 + 0.9 * max Q(s1, .) = 3.7
        loss_fn, predictions, targets = copy.deepcopy(loss_fn), [2.0, 3.0], [3.7, -1.0]
    else:  # the loaded table, online and target: y0 = 1 + 0.9 * 5 = 5.5
        loss_fn.load_state_dict(_loss("extrinsic", [[0.0, 0.0], [5.0, 0.0]]).state_dict(), assign=True)
        predictions, targets = [0.0, 5.0], [5.5, -1.0]
    _check(loss_fn, _batch(), predictions, targets)["loss"].backward()
    assert all(p.grad is not None for p in loss_fn.parameters())  # what an optimizer over the loss holds


def test_an_actor_whose_parameters_were_replaced_behind_the_loss_is_refused():
    actor = DuelingQValueActor(DuelingQNetwork(2, 2, hidden=(8,)), Categorical(2))
    loss_fn = NoveltyDQNLoss(actor, "extrinsic")
    other = DuelingQValueActor(DuelingQNetwork(2, 2, hidden=(8,)), Categorical(2))
    actor.load_state_dict(other.state_dict(), assign=True)
    with pytest.raises(RuntimeError, match="replaced after the loss was built .* assign=True"):
        loss_fn(_batch())


def test_gradients_reach_the_online_network_only():
    actor = DuelingQValueActor(DuelingQNetwork(2, 2, hidden=(8,)), Categorical(2))
    loss_fn = NoveltyDQNLoss(actor, "extrinsic")
    loss_fn(_batch())["loss"].backward()
    assert all(p.grad is not None for p in actor.parameters())
    assert all(p.grad is None for p in loss_fn.target_value_network_params.values(True, True))


def test_one_hot_actions_give_the_same_loss_as_indices():
    categorical = _loss("extrinsic", Q_EXT)(_batch())["loss"]
    one_hot = _loss("extrinsic", Q_EXT, action_space="one-hot")
    batch = _batch()
    batch["action"] = torch.nn.functional.one_hot(batch["action"], 2)
    torch.testing.assert_close(one_hot(batch)["loss"], categorical)


@pytest.mark.parametrize("action_space, action, match", [
    ("one-hot", torch.tensor([1, 0]), r"has shape \(2,\); expected \(2, 2\) for action_space='one-hot'"),
    ("categorical", torch.eye(2)[[1, 0]], r"has shape \(2, 2\); expected \(2,\) or \(2, 1\)"),
])
def test_actions_of_the_other_encoding_are_refused(action_space, action, match):
    batch = _batch()
    batch["action"] = action  # as many transitions as actions: the one-hot product would broadcast silently
    with pytest.raises(ValueError, match=match):
        _loss("extrinsic", Q_EXT, action_space=action_space)(batch)


@pytest.mark.parametrize("action", [torch.tensor([1, 2]), torch.tensor([-1, 0])])
def test_an_action_index_out_of_range_names_the_key_and_the_range(action):
    batch = _batch()
    batch["action"] = action
    with pytest.raises(ValueError, match=r"'action' holds an action index outside \[0, 2\) \(values -?\d to \d\)"):
        _loss("extrinsic", Q_EXT)(batch)


def test_set_keys_remaps_the_reward():
    loss_fn = _loss("extrinsic", Q_EXT)
    loss_fn.set_keys(reward="my_reward")
    batch = _batch()
    batch["next", "my_reward"] = batch["next", "reward"]
    del batch["next", "reward"]
    _check(loss_fn, batch, [2.0, 3.0], [3.7, -1.0])


def test_dual_mode_trains_a_dueling_actor_end_to_end():
    torch.manual_seed(0)
    actor = DuelingQValueActor(DuelingQNetwork(2, 2, hidden=(16,), num_heads=2), Categorical(2))
    loss_fn = NoveltyDQNLoss(actor, "dual")
    optim = torch.optim.Adam(loss_fn.parameters(), lr=1e-2)
    first = loss_fn(_batch())["loss"].item()
    for _ in range(100):
        optim.zero_grad()
        loss_fn(_batch())["loss"].backward()
        optim.step()
    assert loss_fn(_batch())["loss"].item() < 0.5 * first


# --- Bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    ({"mode": "dule"}, "mode must be one of extrinsic, intrinsic, sum, dual; got 'dule'"),
    ({"loss_function": "huber"}, "loss_function must be one of l2, smooth_l1, logcosh; got 'huber'"),
    ({"beta": -0.5}, "beta must be a finite number >= 0; got -0.5"),
    ({"huber_delta": 0.0}, "huber_delta must be > 0; got 0.0"),
    ({"huber_delta": 10.0, "loss_function": "l2"},
     "huber_delta applies to loss_function='smooth_l1' only; got huber_delta=10.0 with loss_function='l2'"),
    ({"gamma": 0.0}, r"gamma must be in \(0, 1\]; got 0.0"),
    ({"gamma": 1.5}, r"gamma must be in \(0, 1\]; got 1.5"),
    ({"gamma_intrinsic": -0.1}, r"gamma_intrinsic must be in \(0, 1\]; got -0.1"),
    ({"action_space": "binary"}, "action_space must be 'categorical' or 'one-hot'"),
])
def test_bad_arguments_name_the_parameter_and_the_choices(kwargs, match):
    kwargs = {"mode": "extrinsic", **kwargs}
    mode = kwargs.pop("mode")
    kwargs.setdefault("action_space", "categorical")
    with pytest.raises(ValueError, match=match):
        NoveltyDQNLoss(_table_network(Q_EXT), mode, **kwargs)


def test_dual_mode_needs_a_two_head_network():
    actor = DuelingQValueActor(DuelingQNetwork(2, 2), Categorical(2))
    with pytest.raises(ValueError, match="mode 'dual' needs a two-head Q-network"):
        NoveltyDQNLoss(actor, "dual")


def test_dual_mode_takes_beta_from_the_actor_and_refuses_another():
    actor = DuelingQValueActor(DuelingQNetwork(2, 2, num_heads=2), Categorical(2), beta=0.1)
    assert NoveltyDQNLoss(actor, "dual").beta == 0.1
    with pytest.raises(ValueError, match="beta=1.0 differs from the value network's beta=0.1"):
        NoveltyDQNLoss(actor, "dual", beta=1.0)


def test_dual_mode_follows_the_actors_beta_when_it_changes():
    actor = DuelingQValueActor(DuelingQNetwork(2, 2, num_heads=2), Categorical(2), beta=0.1)
    loss_fn = NoveltyDQNLoss(actor, "dual")
    actor.beta = 2.0  # e.g. a schedule on the actor: the loss's next action must be picked the same way
    assert loss_fn.beta == 2.0
    loss_fn.beta = 0.3
    assert actor.beta == 0.3 and actor.module[1].module.beta == 0.3
    with pytest.raises(ValueError, match="beta must be a finite number >= 0; got -1"):
        loss_fn.beta = -1


@pytest.mark.parametrize("key", [("next", "reward"), ("next", "intrinsic_reward"), ("next", "terminated")])
def test_a_reward_or_terminated_without_the_trailing_dim_is_refused(key):
    batch = _batch()
    batch.set(key, batch.get(key).squeeze(-1))  # [2] would broadcast into a [2, 2] target
    with pytest.raises(ValueError, match=f"has shape \\(2,\\); expected \\(2, 1\\)"):
        _loss("sum", Q_EXT)(batch)


def test_a_value_estimator_is_refused_with_where_the_discounts_go():
    with pytest.raises(NotImplementedError, match=r"gamma=\.\.\., gamma_intrinsic=\.\.\."):
        _loss("dual", Q_EXT, Q_INT).make_value_estimator(gamma=0.9)


def test_an_empty_batch_is_refused_rather_than_a_nan_loss():
    with pytest.raises(ValueError, match=r"NoveltyDQNLoss: an empty batch \(batch size \(0,\)\)"):
        _loss("extrinsic", Q_EXT)(_batch()[:0])
    with pytest.raises(ValueError, match=r"NoveltyLoss: an empty batch \(observations of shape \(0, 2\)\)"):
        NoveltyLoss(AutoEncoder(2))(TensorDict(observation=torch.zeros(0, 2), batch_size=[0]))


def test_missing_intrinsic_reward_names_the_key():
    batch = _batch()
    del batch["next", "intrinsic_reward"]
    with pytest.raises(KeyError, match="missing keys.*intrinsic_reward"):
        _loss("intrinsic", Q_EXT)(batch)


# --- NoveltyLoss ----------------------------------------------------------------------------


def test_novelty_loss_is_the_detectors_mse_on_the_current_observation():
    torch.manual_seed(0)
    ae = AutoEncoder(4)
    batch = TensorDict(
        {"observation": torch.randn(8, 4), ("next", "observation"): torch.randn(8, 4)}, batch_size=[8]
    )
    out = NoveltyLoss(ae)(batch)
    torch.testing.assert_close(out["loss_novelty"], ((batch["observation"] - ae(batch["observation"])) ** 2).mean())


def test_novelty_loss_trains_the_shared_detector():
    torch.manual_seed(0)
    ae = AutoEncoder(4)
    loss_fn = NoveltyLoss(ae)
    assert {id(p) for p in loss_fn.parameters()} == {id(p) for p in ae.parameters()}
    loss_fn(TensorDict(observation=torch.randn(8, 4), batch_size=[8]))["loss_novelty"].backward()
    assert all(p.grad is not None for p in ae.parameters())


def test_novelty_loss_keys_are_remappable():
    loss_fn = NoveltyLoss(AutoEncoder(4))
    loss_fn.set_keys(observation=("agent", "obs"))
    td = TensorDict({("agent", "obs"): torch.randn(3, 4)}, batch_size=[3])
    assert loss_fn(td)["loss_novelty"].ndim == 0
    with pytest.raises(KeyError, match=r"NoveltyLoss: key \('agent', 'obs'\) not found; got keys \['observation'\]"):
        loss_fn(TensorDict(observation=torch.randn(3, 4), batch_size=[3]))


def test_novelty_loss_rejects_a_module_without_loss():
    message = r"detector must have a loss\(obs\) method \(see torchrl_novelty.detectors\); got Linear"
    with pytest.raises(TypeError, match=message):
        NoveltyLoss(nn.Linear(2, 2))


def test_the_former_name_of_the_loss_still_builds_it_and_warns():
    from torchrl_novelty import DualRewardDQNLoss

    actor = DuelingQValueActor(DuelingQNetwork(2, 2, hidden=(8,), num_heads=2), Categorical(2))
    with pytest.warns(DeprecationWarning, match="DualRewardDQNLoss is now NoveltyDQNLoss"):
        loss = DualRewardDQNLoss(actor, "dual")
    assert isinstance(loss, NoveltyDQNLoss) and loss.mode == "dual"
