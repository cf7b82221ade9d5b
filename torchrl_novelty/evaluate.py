"""Greedy evaluation of a saved policy: ``python -m torchrl_novelty.evaluate RUN_DIR [--episodes 100]``.

Loads ``winner.pt`` (or ``last.pt``) of a run dir, or the checkpoint file given,
plays ``--episodes`` episodes with the greedy policy (``ExplorationType.DETERMINISTIC``)
on fresh seeds, and prints the mean ± std of the extrinsic return and whether
it is above the env's threshold.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_novelty.builders import make_actor
from torchrl_novelty.checkpoint import CheckpointError, find_checkpoint, load_checkpoint
from torchrl_novelty.envs import env_threshold, make_env

__all__ = ["evaluate", "main"]

#: Offset that keeps evaluation episodes' seeds apart from the training ones.
EVAL_SEED_OFFSET = 1_000_003


def evaluate(path: str | Path, episodes: int = 100, seed: int | None = None) -> dict[str, Any]:
    """Plays ``episodes`` greedy episodes with the policy saved at ``path``.

    Args:
        path: a run dir (its ``winner.pt``, else ``last.pt``) or a checkpoint file.
        episodes: number of evaluation episodes (>= 1).
        seed: seed of the evaluation episodes; defaults to the run's seed plus
            :data:`EVAL_SEED_OFFSET`, so they differ from the training episodes.

    Returns:
        ``{"checkpoint", "env", "episodes", "mean", "std", "threshold", "above_threshold", "returns"}``.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
    checkpoint_path = find_checkpoint(path)
    checkpoint = load_checkpoint(checkpoint_path)
    cfg = OmegaConf.create(checkpoint["config"])
    seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else seed
    env = make_env(cfg.env.id, seed=seed)
    actor = make_actor(cfg, env)
    if checkpoint["kind"] == "policy":
        # winners saved between 8c41728 and this fix also hold a duplicate "q_network." copy
        actor.load_state_dict({k: v for k, v in checkpoint["actor"].items() if not k.startswith("q_network.")})
    else:
        prefix = "value_network_params."
        params = {k[len(prefix):]: v for k, v in checkpoint["state"]["dqn_loss"].items() if k.startswith(prefix)}
        actor.q_network.load_state_dict(params)
    returns = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            rollout = env.rollout(max_steps=10**7, policy=actor)
            returns.append(rollout["next", "reward"].sum().item())
    env.close()
    values = torch.tensor(returns)
    threshold = env_threshold(cfg.env.id, cfg.env.threshold)
    mean, std = values.mean().item(), values.std(unbiased=False).item()
    return {
        "checkpoint": str(checkpoint_path), "env": cfg.env.id, "episodes": episodes,
        "mean": mean, "std": std, "threshold": threshold, "above_threshold": mean > threshold,
        "returns": returns,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_novelty.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("path", help="a run dir or a checkpoint file (winner.pt / last.pt)")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes (default 100)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the evaluation episodes")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    args = parser.parse_args(argv)
    try:
        result = evaluate(args.path, episodes=args.episodes, seed=args.seed)
    except (FileNotFoundError, CheckpointError, ValueError) as err:
        sys.stderr.write(f"error: {err}\n")
        return 1
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        verdict = "above" if result["above_threshold"] else "not above"
        sys.stdout.write(
            f"{result['env']}: {result['mean']:.2f} ± {result['std']:.2f} over {result['episodes']} greedy "
            f"episodes, {verdict} the threshold {result['threshold']:g} ({result['checkpoint']})\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
