"""ForeachSoftUpdate against TorchRL's SoftUpdate on the same networks and the same changes."""

import copy

import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical
from torchrl.objectives import SoftUpdate

from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
from torchrl_novelty.objectives import NoveltyDQNLoss
from torchrl_novelty.target_updates import ForeachSoftUpdate


def test_foreach_soft_update_matches_torchrls_soft_update_on_every_parameter():
    torch.manual_seed(0)
    actor = DuelingQValueActor(DuelingQNetwork(3, 2, hidden=(8, 4), num_heads=2), Categorical(2))
    losses = [NoveltyDQNLoss(copy.deepcopy(actor), "dual", action_space="categorical") for _ in range(2)]
    updaters = [SoftUpdate(losses[0], tau=0.1), ForeachSoftUpdate(losses[1], tau=0.1)]
    for step in range(3):
        for loss_fn, updater in zip(losses, updaters):
            with torch.no_grad():  # the same optimiser-like change to both online networks
                loss_fn.value_network_params.apply(lambda p: p.add_(0.5 * (step + 1)))
            updater.step()
    reference, ours = (loss_fn.target_value_network_params for loss_fn in losses)
    assert reference.keys(True, True) and set(reference.keys(True, True)) == set(ours.keys(True, True))
    for key in reference.keys(True, True):
        torch.testing.assert_close(ours.get(key), reference.get(key), rtol=0, atol=0)
    assert not torch.equal(ours["module", "heads", "1", "value", "bias"],
                           losses[1].value_network_params["module", "heads", "1", "value", "bias"])


def test_buffers_are_left_as_torchrls_soft_update_leaves_them():
    # BatchNorm's running statistics and its integer batch count are buffers, not trained parameters
    torch.manual_seed(0)
    network = nn.Sequential(nn.Linear(3, 8), nn.BatchNorm1d(8), nn.ReLU(), nn.Linear(8, 2))
    actor = TensorDictModule(network, in_keys=["observation"], out_keys=["action_value"])
    losses = [NoveltyDQNLoss(copy.deepcopy(actor), "extrinsic", action_space="categorical") for _ in range(2)]
    updaters = [SoftUpdate(losses[0], tau=0.1), ForeachSoftUpdate(losses[1], tau=0.1)]
    for loss_fn, updater in zip(losses, updaters):
        with torch.no_grad():
            loss_fn.value_network_params.apply(lambda p: p.add_(1) if p.is_floating_point() else p.add_(3))
        updater.step()  # the integer count made torch._foreach_lerp_ fail
    reference, ours = (loss_fn.target_value_network_params for loss_fn in losses)
    for key in reference.keys(True, True):
        torch.testing.assert_close(ours.get(key), reference.get(key), rtol=0, atol=0)
    assert ours["module", "1", "num_batches_tracked"] == 0


def test_the_updates_follow_the_loss_through_a_later_cast():
    loss_fn = NoveltyDQNLoss(DuelingQValueActor(DuelingQNetwork(3, 2), Categorical(2)), "intrinsic")
    updater = ForeachSoftUpdate(loss_fn, tau=0.5)
    loss_fn.to(torch.float64)
    with torch.no_grad():
        loss_fn.value_network_params.apply(lambda p: p.add_(1.0))
    updater.step()
    source = loss_fn.value_network_params["module", "trunk", "0", "bias"]
    target = loss_fn.target_value_network_params["module", "trunk", "0", "bias"]
    assert target.dtype == torch.float64
    torch.testing.assert_close(target, source.detach() - 0.5)


def test_the_updates_follow_the_loss_through_a_load_state_dict_with_assign():
    loss_fn = NoveltyDQNLoss(DuelingQValueActor(DuelingQNetwork(3, 2), Categorical(2)), "intrinsic")
    updater = ForeachSoftUpdate(loss_fn, tau=0.5)
    loss_fn.load_state_dict({key: value + 1.0 for key, value in loss_fn.state_dict().items()}, assign=True)
    with torch.no_grad():  # new leaves, and the online ones move: TorchRL's SoftUpdate would update the old ones
        loss_fn.value_network_params.apply(lambda p: p.add_(2.0))
    updater.step()
    source = loss_fn.value_network_params["module", "trunk", "0", "bias"]
    target = loss_fn.target_value_network_params["module", "trunk", "0", "bias"]
    torch.testing.assert_close(target, source.detach() - 1.0)


@pytest.mark.parametrize("tau", [-0.1, 1.5])
def test_a_tau_outside_0_1_is_refused(tau):
    loss_fn = NoveltyDQNLoss(DuelingQValueActor(DuelingQNetwork(3, 2), Categorical(2)), "intrinsic")
    with pytest.raises(ValueError, match=f"tau must be between 0 and 1; got {tau}"):
        ForeachSoftUpdate(loss_fn, tau=tau)
