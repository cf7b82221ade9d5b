"""NoveltyReward outside DQN: PPO (TorchRL's ClipPPOLoss + GAE) on MountainCar-v0 with eq. 4.

The transform sits in the env and writes ``("next", "intrinsic_reward")`` at
collection time; the reward PPO learns from is eq. 4 of Kubovčik et al. (Sensors
2023), ``reward + beta * intrinsic_reward``, written to ``("next", "mixed_reward")``
and fed to GAE through ``set_keys``. The autoencoder trains on every collected
batch. Nothing here is DQN-specific: any TorchRL pipeline takes the transform
the same way.

Usage:
    python examples/ppo_novelty.py --frames 200000 --beta 1.0

It shows the wiring only, not a tuned agent (docs/sac.md says what it measured).
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import Compose, GymEnv, RewardSum, StepCounter, TransformedEnv
from torchrl.modules import MLP, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_novelty import AutoEncoder, NoveltyLoss, NoveltyReward
from torchrl_novelty.app.envs import make_env


def train(frames: int = 200_000, frames_per_batch: int = 2048, beta: float = 1.0, epochs: int = 4,
          minibatch: int = 256, seed: int = 0) -> dict[str, float]:
    """Trains PPO with the novelty bonus; returns the best and last mean episode returns."""
    torch.manual_seed(seed)
    novelty = NoveltyReward(AutoEncoder(2))
    env = TransformedEnv(GymEnv("MountainCar-v0", categorical_action_encoding=True),
                         Compose(StepCounter(), novelty, RewardSum(in_keys=["reward", "intrinsic_reward"])))
    env.set_seed(seed)
    n_actions = env.action_spec.space.n

    actor = ProbabilisticActor(
        TensorDictModule(MLP(in_features=2, out_features=n_actions, num_cells=[64, 64], activation_class=nn.Tanh),
                         in_keys=["observation"], out_keys=["logits"]),
        in_keys=["logits"], spec=env.action_spec, distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
    )
    critic = ValueOperator(MLP(in_features=2, out_features=1, num_cells=[64, 64], activation_class=nn.Tanh),
                           in_keys=["observation"])
    advantage = GAE(gamma=0.99, lmbda=0.95, value_network=critic)
    advantage.set_keys(reward="mixed_reward")
    ppo = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.01, normalize_advantage=True)
    ppo.set_keys(reward="mixed_reward")
    ppo_optim = torch.optim.Adam(ppo.parameters(), lr=3e-4)
    novelty_loss = NoveltyLoss(novelty.detector)
    ae_optim = torch.optim.Adam(novelty.detector.parameters(), lr=3e-4)

    collector = Collector(env, actor, frames_per_batch=frames_per_batch, total_frames=frames,
                          auto_register_policy_transforms=False)
    best, last = float("-inf"), float("nan")
    for batch in collector:
        # eq. 4: one reward, the extrinsic plus beta times the novelty bonus
        batch["next", "mixed_reward"] = batch["next", "reward"] + beta * batch["next", "intrinsic_reward"]
        with torch.no_grad():
            advantage(batch)
        flat = batch.reshape(-1)
        for _ in range(epochs):
            for index in torch.randperm(flat.numel()).split(minibatch):
                losses = ppo(flat[index])
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                ppo_optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(ppo.parameters(), 0.5)
                ppo_optim.step()
                ae_loss = novelty_loss(flat[index])["loss_novelty"]
                ae_optim.zero_grad()
                ae_loss.backward()
                ae_optim.step()
        done = batch["next", "done"].squeeze(-1)
        if done.any():
            last = batch["next", "episode_reward"][done].mean().item()
            best = max(best, last)
    collector.shutdown()
    return {"best_mean_return": best, "last_mean_return": last}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200_000)
    parser.add_argument("--frames-per-batch", type=int, default=2048)
    parser.add_argument("--beta", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(train(args.frames, args.frames_per_batch, args.beta, seed=args.seed))


if __name__ == "__main__":
    main()
