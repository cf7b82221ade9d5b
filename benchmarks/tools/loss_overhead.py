"""CPU time of one DQN loss step: our NoveltyDQNLoss against the same maths in plain PyTorch.

The paper's network (dueling 512-256) and batch (256) on MountainCar-sized
observations. Each implementation is timed ``--calls`` times per round with
``time.thread_time()``, rounds interleaved, and the median over ``--rounds`` is
reported, forward only and forward + backward. The plain loss runs the online
network and a separate target copy, as ``benchmarks/tools/plain_dqn.py`` does. With
``--baseline DIR`` the loss of another checkout (its ``torchrl_novelty/objectives.py``)
is timed in the same process too. Results go to ``benchmarks/results/loss_overhead.md``.

Example (from the repo root):
    python -m benchmarks.tools.loss_overhead --rounds 9 --baseline ../before
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import sys
import time
from pathlib import Path
from typing import Callable

import torch
from tensordict import TensorDict
from torchrl.data import Categorical

from benchmarks.common import RESULTS, git_commit
from benchmarks.tools.plain_dqn import q_loss  # the plain loop's own loss
from torchrl_novelty.modules import DuelingQNetwork, DuelingQValueActor
from torchrl_novelty.objectives import NoveltyDQNLoss

OUT = RESULTS / "loss_overhead.md"


def _batch(n_obs: int = 2, n_actions: int = 3, size: int = 256) -> TensorDict:
    return TensorDict({
        "observation": torch.randn(size, n_obs), "action": torch.randint(n_actions, (size,)),
        ("next", "observation"): torch.randn(size, n_obs), ("next", "reward"): torch.randn(size, 1),
        ("next", "intrinsic_reward"): torch.rand(size, 1),
        ("next", "terminated"): torch.zeros(size, 1, dtype=torch.bool),
    }, batch_size=[size])


def _plain_loss(network: torch.nn.Module) -> Callable[[TensorDict], torch.Tensor]:
    target = copy.deepcopy(network).requires_grad_(False)

    def loss(batch: TensorDict) -> torch.Tensor:
        return q_loss(network, target, batch["observation"], batch["action"].unsqueeze(-1),
                      batch["next", "intrinsic_reward"], batch["next", "observation"],
                      batch["next", "terminated"].float())

    return loss


def _load_objectives(checkout: Path):
    spec = importlib.util.spec_from_file_location("baseline_objectives", checkout / "torchrl_novelty" / "objectives.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _ms_per_call(fn: Callable[[], object], calls: int) -> float:
    fn()
    start = time.thread_time()
    for _ in range(calls):
        fn()
    return (time.thread_time() - start) / calls * 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout whose loss is timed too")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    actor = DuelingQValueActor(DuelingQNetwork(2, 3), Categorical(3))
    losses = {"ours": NoveltyDQNLoss(copy.deepcopy(actor), "intrinsic"),
              "plain": _plain_loss(copy.deepcopy(actor.q_network.module))}
    if args.baseline is not None:
        # a baseline checkout older than the rename knows only the former name
        losses["baseline"] = _load_objectives(args.baseline).DualRewardDQNLoss(copy.deepcopy(actor), "intrinsic")
    batch = _batch()

    def total(out: TensorDict | torch.Tensor) -> torch.Tensor:
        return out["loss"] if isinstance(out, TensorDict) else out

    times = {(name, phase): [] for name in losses for phase in ("forward", "forward + backward")}
    for _ in range(args.rounds):
        for name, loss in losses.items():
            times[name, "forward"].append(_ms_per_call(lambda: loss(batch), args.calls))
            times[name, "forward + backward"].append(
                _ms_per_call(lambda: total(loss(batch)).backward(), args.calls))
    lines = ["# One DQN loss step: CPU ms per call", "",
             f"Command: `python -m benchmarks.tools.loss_overhead {' '.join(argv if argv is not None else sys.argv[1:])}`; "
             f"commit {git_commit()}; torch {torch.__version__}, 1 thread; batch 256, dueling 512-256, 2 observations, "
             f"3 actions; median of {args.rounds} interleaved rounds of {args.calls} calls (`time.thread_time()`).", "",
             "| loss | forward ms | forward + backward ms | forward + backward / plain |", "|---|---|---|---|"]
    plain = statistics.median(times["plain", "forward + backward"])
    for name in losses:
        forward, both = (statistics.median(times[name, phase]) for phase in ("forward", "forward + backward"))
        lines.append(f"| {name} | {forward:.3f} | {both:.3f} | {both / plain:.2f} |")
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
