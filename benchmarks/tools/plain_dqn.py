"""The same algorithm as ``run.py`` in plain PyTorch + gymnasium: the framework-overhead baseline.

Dueling DQN (512-256) with Boltzmann exploration, the paper's autoencoder novelty
reward recomputed on every sampled batch (``timing=update``) or none
(``--extrinsic``), batch 256, one detector step and one Q step per env frame once
256 transitions are stored, soft target update tau 0.01, Adam 3e-4 with global
grad-norm clip 1.0. Networks are the package's own ``nn.Module``s (plain torch);
everything else — replay storage, running statistics, target, loop — is written
out here, with no TensorDict and no TorchRL.

Example (from the repo root):
    python -m benchmarks.tools.plain_dqn --env CartPole-v1 --frames 2000
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Callable

import gymnasium as gym
import torch
import torch.nn.functional as F

from torchrl_novelty.detectors import AutoEncoder
from torchrl_novelty.modules import DuelingQNetwork


def q_loss(q_net: torch.nn.Module, target: torch.nn.Module, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor,
           s2: torch.Tensor, term: torch.Tensor) -> torch.Tensor:
    """Huber loss of ``Q(s, a)`` against ``r + 0.99 (1 - term) max_a' Q_target(s2, a')``."""
    with torch.no_grad():
        y = r + 0.99 * (1.0 - term) * target(s2).max(dim=-1, keepdim=True).values
    return F.smooth_l1_loss(q_net(s).gather(-1, a), y)


def run(env_id: str, frames: int, intrinsic: bool = True, seed: int = 0, batch_size: int = 256,
        buffer_size: int = 1_000_000, mark: Callable[[str], None] | None = None) -> dict:
    """Trains for ``frames`` env frames; returns ``{"frames", "seconds", "fps", "episodes"}``.

    ``mark(phase)``, when given, is called as each phase of a frame ends (``benchmarks/tools/phases.py``).
    """
    mark = mark or (lambda phase: None)
    torch.manual_seed(seed)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    n_obs, n_actions = env.observation_space.shape[0], int(env.action_space.n)
    q_net = DuelingQNetwork(n_obs, n_actions)
    target = copy.deepcopy(q_net).requires_grad_(False)
    q_optim = torch.optim.Adam(q_net.parameters(), lr=3e-4, fused=True)
    detector = AutoEncoder(n_obs)
    ae_optim = torch.optim.Adam(detector.parameters(), lr=3e-4, fused=True)
    storage = {
        "obs": torch.zeros(buffer_size, n_obs), "next_obs": torch.zeros(buffer_size, n_obs),
        "action": torch.zeros(buffer_size, 1, dtype=torch.long), "reward": torch.zeros(buffer_size, 1),
        "terminated": torch.zeros(buffer_size, 1),
    }
    count, mean, var = 0, 0.0, 1.0  # running stats of the novelty errors
    temperature, size, episodes = 1.0, 0, 0
    obs = torch.as_tensor(obs, dtype=torch.float32)
    mark("setup")
    start = time.perf_counter()
    for frame in range(frames):
        with torch.no_grad():
            logits = q_net(obs) / temperature
        action = int(torch.distributions.Categorical(logits=logits).sample())
        next_obs, reward, terminated, truncated, _ = env.step(action)
        next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
        mark("collect")
        i = frame % buffer_size
        storage["obs"][i], storage["next_obs"][i] = obs, next_obs
        storage["action"][i], storage["reward"][i], storage["terminated"][i] = action, reward, float(terminated)
        size = min(size + 1, buffer_size)
        temperature = max(0.01, temperature - 1e-5)
        if terminated or truncated:
            episodes += 1
            next_obs = torch.as_tensor(env.reset()[0], dtype=torch.float32)
        obs = next_obs
        mark("store")

        if size < batch_size:
            continue
        idx = torch.randint(size, (batch_size,))
        s, s2 = storage["obs"][idx], storage["next_obs"][idx]
        a, r, term = storage["action"][idx], storage["reward"][idx], storage["terminated"][idx]
        if intrinsic:
            with torch.no_grad():
                err = detector.novelty(s2)
                b_mean, b_var, b_n = err.mean().item(), err.var(unbiased=False).item(), err.numel()
                delta, total = b_mean - mean, count + b_n
                var = (var * count + b_var * b_n + delta ** 2 * count * b_n / total) / total
                mean, count = mean + delta * b_n / total, total
                r = ((err - mean) / max(var ** 0.5, 1e-7)).clamp(0.0, 6.0)
        mark("sample + reward")
        if intrinsic:
            ae_loss = F.mse_loss(detector(s), s)
            mark("detector loss")
            ae_optim.zero_grad()
            ae_loss.backward()
            torch.nn.utils.clip_grad_norm_(detector.parameters(), 1.0)
            ae_optim.step()
            mark("detector backward + step")
        loss = q_loss(q_net, target, s, a, r, s2, term)
        mark("DQN loss")
        q_optim.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(q_net.parameters(), 1.0)
        q_optim.step()
        mark("DQN backward + step")
        with torch.no_grad():
            torch._foreach_lerp_(list(target.parameters()), list(q_net.parameters()), 0.01)
        mark("target update")
    seconds = time.perf_counter() - start
    return {"frames": frames, "seconds": seconds, "fps": frames / seconds, "episodes": episodes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--extrinsic", action="store_true", help="no novelty reward")
    args = parser.parse_args()
    result = run(args.env, args.frames, intrinsic=not args.extrinsic)
    print(f"{args.env}: {result['fps']:.1f} frames/s over {result['frames']} frames")


if __name__ == "__main__":
    main()
