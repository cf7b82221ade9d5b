"""One DQN + detector update step for N seeds at once: parameters stacked, ``torch.vmap``, one fused Adam.

``python -m benchmarks.tools.stacked_update [--seeds 1 4 16 64] [--repeats 5]`` times, on one thread,
the update step of the paper's agent (dueling Q-network 512-256 and the autoencoder, batch 256,
MountainCar's 2 features and 3 actions) for N independent seeds whose parameters are stacked with
``tensordict.TensorDict.from_modules`` and called through ``torch.vmap`` (each seed's own batch,
gradients, global-norm clip and Adam state), and for the same networks written as batched layers
(weights ``(N, in, out)``, ``torch.baddbmm``), beside the same step written with the modules
themselves for one seed. It also says whether a seed's training is bitwise the same whatever
seeds share its stack: in a stack of another size, and in a stack of the same size with other
neighbours at another slot; which decides what a batched trainer can promise a seed's
``metrics.csv``. Writes ``benchmarks/results/stacked_update.md``.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import torch
from tensordict import TensorDict
from torch import nn

from benchmarks.common import RESULTS, git_commit
from torchrl_novelty.app.metrics import cpu_model
from torchrl_novelty.detectors import AutoEncoder
from torchrl_novelty.modules import DuelingQNetwork

OUT = RESULTS / "stacked_update.md"
N_FEATURES, N_ACTIONS, BATCH = 2, 3, 256


def _agent(seed: int) -> nn.ModuleDict:
    torch.manual_seed(seed)
    return nn.ModuleDict({"q": DuelingQNetwork(N_FEATURES, N_ACTIONS, hidden=(512, 256)),
                          "target": DuelingQNetwork(N_FEATURES, N_ACTIONS, hidden=(512, 256)),
                          "detector": AutoEncoder(N_FEATURES)})


def _losses(agent: nn.ModuleDict, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
    """The detector's MSE and a one-step TD loss on its novelty reward, as the update timing trains them."""
    reward = agent["detector"].novelty(next_obs).detach().clamp(0, 6).squeeze(-1)  # (batch, 1) -> (batch,)
    with torch.no_grad():
        target = reward + 0.99 * agent["target"](next_obs).max(-1).values
    q = agent["q"](obs).gather(-1, action.unsqueeze(-1)).squeeze(-1)
    return nn.functional.smooth_l1_loss(q, target) + agent["detector"].loss(obs)


class Stack:
    """N agents as one: stacked parameters, a vmapped loss, per-seed gradient clipping, one fused Adam."""

    def __init__(self, seeds: list[int]) -> None:
        agents = [_agent(seed) for seed in seeds]
        self.params = TensorDict.from_modules(*agents, as_module=True)
        self.base = copy.deepcopy(agents[0]).to("meta")
        trained = [p for key, p in self.params.items(True, True) if key[0] != "target"]
        self.optimizer = torch.optim.Adam(trained, lr=3e-4, fused=True)
        self.trained = trained

    def loss(self, *batch: torch.Tensor) -> torch.Tensor:
        def one(params: TensorDict, *tensors: torch.Tensor) -> torch.Tensor:
            with params.to_module(self.base):
                return _losses(self.base, *tensors)

        return torch.vmap(one, (0, 0, 0, 0))(self.params, *batch)

    def step(self, *batch: torch.Tensor) -> None:
        self.optimizer.zero_grad()
        self.loss(*batch).sum().backward()
        norms = torch.stack([p.grad.flatten(1).norm(dim=1) for p in self.trained]).norm(dim=0)  # one per seed
        scale = (1.0 / (norms + 1e-6)).clamp(max=1.0)
        for p in self.trained:
            p.grad.mul_(scale.view(-1, *([1] * (p.dim() - 1))))
        self.optimizer.step()

    def grads(self, *batch: torch.Tensor) -> dict:
        self.optimizer.zero_grad()
        self.loss(*batch).sum().backward()
        return {key: p.grad.clone() for key, p in self.params.items(True, True) if key[0] != "target"}


class BatchedLayers:
    """The same two networks for N seeds as batched layers: weights ``(N, in, out)``, one ``baddbmm`` a layer."""

    Q_TRUNK, AE = ((N_FEATURES, 512), (512, 256)), ((N_FEATURES, 128), (128, 64), (64, 32), (32, 16), (16, 1),
                                                     (1, 16), (16, 32), (32, 64), (64, 128), (128, N_FEATURES))

    def __init__(self, seeds: list[int]) -> None:
        def layers(sizes: tuple, tag: int) -> list[list[torch.Tensor]]:
            stacked = []
            for k, (n_in, n_out) in enumerate(sizes):
                weights = [torch.randn(n_in, n_out, generator=torch.Generator().manual_seed(seed * 10_000 + tag * 100 + k))
                           / n_in ** 0.5 for seed in seeds]
                stacked.append([torch.stack(weights).requires_grad_(), torch.zeros(len(seeds), 1, n_out, requires_grad=True)])
            return stacked

        self.q = layers((*self.Q_TRUNK, (256, 1 + N_ACTIONS)), 0)  # the last layer: value and advantages
        self.target = [[w.detach().clone(), b.detach().clone()] for w, b in self.q]
        self.detector = layers(self.AE, 1)
        self.trained = [t for layer in self.q + self.detector for t in layer]
        self.optimizer = torch.optim.Adam(self.trained, lr=3e-4, fused=True)

    @staticmethod
    def _mlp(layers: list, x: torch.Tensor) -> torch.Tensor:
        for k, (weight, bias) in enumerate(layers):
            x = torch.baddbmm(bias, x, weight)
            if k < len(layers) - 1 and k != 4:  # the autoencoder's latent layer (its 5th) is linear
                x = nn.functional.elu(x)
        return x

    def _q(self, layers: list, obs: torch.Tensor) -> torch.Tensor:
        out = self._mlp(layers, obs)
        value, advantage = out[..., :1], out[..., 1:]
        return value + advantage - advantage.mean(-1, keepdim=True)

    def loss(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        error = (self._mlp(self.detector, next_obs) - next_obs).square()
        reward = error.sum(-1).detach().clamp(0, 6)
        with torch.no_grad():
            target = reward + 0.99 * self._q(self.target, next_obs).max(-1).values
        q = self._q(self.q, obs).gather(-1, action.unsqueeze(-1)).squeeze(-1)
        td = nn.functional.smooth_l1_loss(q, target, reduction="none").mean(-1)
        return td + (self._mlp(self.detector, obs) - obs).square().mean(dim=(1, 2))

    def step(self, *batch: torch.Tensor) -> None:
        self.optimizer.zero_grad()
        self.loss(*batch).sum().backward()
        norms = torch.stack([p.grad.flatten(1).norm(dim=1) for p in self.trained]).norm(dim=0)
        scale = (1.0 / (norms + 1e-6)).clamp(max=1.0)
        for p in self.trained:
            p.grad.mul_(scale.view(-1, *([1] * (p.dim() - 1))))
        self.optimizer.step()


def _batch(n: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    generator = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, BATCH, N_FEATURES, generator=generator)
    action = torch.randint(N_ACTIONS, (n, BATCH), generator=generator)
    return obs, action, torch.randn(n, BATCH, N_FEATURES, generator=generator)


def _median_ms(step, repeats: int, steps: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            step()
        times.append((time.perf_counter() - start) / steps * 1e3)
    return statistics.median(times)


def single_seed_step(repeats: int, steps: int) -> float:
    agent = _agent(0)
    trained = [p for name, p in agent.named_parameters() if not name.startswith("target")]
    optimizer = torch.optim.Adam(trained, lr=3e-4, fused=True)
    batch = [t[0] for t in _batch(1)]

    def step() -> None:
        optimizer.zero_grad()
        _losses(agent, *batch).backward()
        torch.nn.utils.clip_grad_norm_(trained, 1.0)
        optimizer.step()

    return _median_ms(step, repeats, steps)


def bitwise_independent(n: int) -> tuple[bool, float]:
    """Whether each seed's gradients in a stack of ``n`` are those of the same seed alone (a stack of one)."""
    batch = _batch(n)
    together = Stack(list(range(n))).grads(*batch)
    worst = 0.0
    for seed in range(n):
        alone = Stack([seed]).grads(*(t[seed:seed + 1] for t in batch))
        worst = max(worst, max((alone[key][0] - together[key][seed]).abs().max().item() for key in alone))
    return worst == 0.0, worst


def _slot(stack: BatchedLayers, slot: int) -> list[torch.Tensor]:
    return [p[slot].detach().clone() for p in stack.trained]


def batched_layers_independent(n: int, steps: int = 3) -> tuple[bool, bool]:
    """After ``steps`` steps on the same data, is seed 3's slot bitwise that of seed 3 (a) alone in a stack of one
    and (b) at slot 0 of a stack of ``n`` with other neighbours, against seed 3 at slot 3 of seeds ``0..n-1``?"""
    batch = _batch(n)
    together, alone, others = BatchedLayers(list(range(n))), BatchedLayers([3]), BatchedLayers([3, *range(100, 99 + n)])
    mine = [t[3:4] for t in batch]
    moved = [torch.cat([t[3:4], t[:3], t[4:]]) for t in batch]  # seed 3's data at slot 0, the rest elsewhere
    for _ in range(steps):
        together.step(*batch)
        alone.step(*mine)
        others.step(*moved)
    reference = _slot(together, 3)
    return (all(torch.equal(a, b) for a, b in zip(reference, _slot(alone, 0))),
            all(torch.equal(a, b) for a, b in zip(reference, _slot(others, 0))))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 4, 16, 64], help="stack sizes N")
    parser.add_argument("--repeats", type=int, default=5, help="timed rounds per N (the median is reported)")
    parser.add_argument("--out", default=OUT, help="the results file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    plain = single_seed_step(args.repeats, 20)
    lines = ["# The update step of N seeds stacked (torch.vmap over stacked parameters)", "",
             f"Command: `python -m benchmarks.tools.stacked_update --seeds {' '.join(map(str, args.seeds))} "
             f"--repeats {args.repeats}`; {cpu_model()}; commit {git_commit()}; 1 torch thread; median of "
             f"{args.repeats} rounds. The step: dueling Q 512-256 + autoencoder, batch 256, TD loss on the "
             "novelty reward + the detector's MSE, per-seed global-norm clip 1.0, one fused Adam.", "",
             f"The same step written with the modules for one seed: {plain:.2f} ms.", "",
             "| N | vmap: ms per seed | vs one-seed modules | vmap: gradients bitwise those of the seed alone "
             "| batched layers: ms per seed | vs one-seed modules |",
             "|---|---|---|---|---|---|"]
    for n in args.seeds:
        stack, layers, batch = Stack(list(range(n))), BatchedLayers(list(range(n))), _batch(n)
        steps = max(2, 32 // n)
        per_seed = _median_ms(lambda: stack.step(*batch), args.repeats, steps) / n
        per_seed_layers = _median_ms(lambda: layers.step(*batch), args.repeats, steps) / n
        same, worst = bitwise_independent(min(n, 8))
        lines.append(f"| {n} | {per_seed:.2f} | {plain / per_seed:.2f}x | "
                     f"{'yes' if same else f'no (max abs difference {worst:.1e})'}{'' if n <= 8 else ' (first 8 seeds)'} "
                     f"| {per_seed_layers:.2f} | {plain / per_seed_layers:.2f}x |")
    alone, neighbours = batched_layers_independent(8)
    lines += ["", "Batched layers, seed 3 after 3 steps on the same data, against seed 3 at slot 3 of a stack of "
              f"seeds 0-7: bitwise the same alone (a stack of 1): {'yes' if alone else 'no'}; at slot 0 of a "
              f"stack of 8 with other seeds: {'yes' if neighbours else 'no'}."]
    text = "\n".join(lines) + "\n"
    with open(args.out, "w") as file:
        file.write(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
