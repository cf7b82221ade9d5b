import pytest
import torch

from torchrl_novelty.detectors import AutoEncoder
from torchrl_novelty.app.envs import check_env_id, env_threshold, make_env
from torchrl_novelty.transforms import NoveltyReward


def test_episode_resets_depend_on_seed_and_episode_index_only():
    first = [make_env("MountainCar-v0", seed=3).reset()["observation"] for _ in range(2)]
    env = make_env("MountainCar-v0", seed=3)
    sequence = [env.reset()["observation"] for _ in range(3)]
    torch.testing.assert_close(sequence[0], first[0])
    resumed = make_env("MountainCar-v0", seed=3, episode=2)
    torch.testing.assert_close(resumed.reset()["observation"], sequence[2])
    assert not torch.equal(sequence[0], sequence[1])
    assert not torch.equal(make_env("MountainCar-v0", seed=4).reset()["observation"], sequence[0])


def test_set_seed_starts_the_episodes_again_from_its_seed():
    # TorchRL's set_seed resets with the seed; it was ignored and used up an episode index
    env = make_env("CartPole-v1", seed=0)
    env.set_seed(123)
    later = [env.reset()["observation"] for _ in range(2)]
    expected = make_env("CartPole-v1", seed=123, episode=1)
    torch.testing.assert_close(later, [expected.reset()["observation"] for _ in range(2)], rtol=0, atol=0)


def test_episode_sums_and_step_count_without_and_with_novelty():
    td = make_env("CartPole-v1", seed=0).rollout(5)
    assert td["next", "episode_reward"][-1].item() == 5.0 and td["next", "step_count"][-1].item() == 5
    assert "episode_intrinsic_reward" not in td["next"].keys()
    novelty = NoveltyReward(AutoEncoder(4))
    td = make_env("CartPole-v1", seed=0, novelty=novelty).rollout(5)
    torch.testing.assert_close(td["next", "episode_intrinsic_reward"][-1], td["next", "intrinsic_reward"].sum(0))


def test_actions_are_categorical():
    env = make_env("Acrobot-v1", seed=0)
    assert env.action_spec.space.n == 3 and env.action_spec.shape == ()


@pytest.mark.parametrize("env_id, message", [
    ("Pendulum-v1", "has a Box action space; DQN needs a Discrete one"),
    ("NoSuchEnv-v0", "gymnasium cannot make 'NoSuchEnv-v0'"),
])
def test_unsuitable_envs_are_named(env_id, message):
    with pytest.raises(ValueError, match=message):
        check_env_id(env_id)


def test_threshold_from_gymnasium_or_given():
    assert env_threshold("MountainCar-v0", None) == -110.0
    assert env_threshold("MountainCar-v0", -150) == -150.0
    with pytest.raises(ValueError, match="no reward_threshold"):
        env_threshold("Pendulum-v1", None)
