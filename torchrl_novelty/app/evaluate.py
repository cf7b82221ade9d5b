"""Evaluation of a saved policy: ``python -m torchrl_novelty.app.evaluate RUN_DIR [--episodes 100]``.

Loads ``winner.pt`` (or ``last.pt``) of a run dir, or the checkpoint file given,
plays ``--episodes`` episodes on fresh seeds with the greedy policy
(``ExplorationType.DETERMINISTIC``), or with ``--temperature T`` with Boltzmann
sampling at ``T`` (``--temperature winning``: the temperature the winner was
trained at when it won), and prints the mean ± std of the extrinsic return,
whether it is above the env's threshold, and the share of episodes above it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from torchrl.data import Categorical
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_novelty.app.builders import make_actor
from torchrl_novelty.app.checkpoint import CheckpointError, load_checkpoint
from torchrl_novelty.app.rundir import (BEST_FILE, EVAL_BEST_FILE, EVAL_FILE, EVAL_WINNING_FILE, WINNER_FILE, cached_beside,
                                        find_checkpoint)
from torchrl_novelty.checks import check_positive_int
from torchrl_novelty.app.envs import env_threshold, make_env
from torchrl_novelty.modules import BoltzmannExploration, DuelingQValueActor

__all__ = ["cached_evaluation", "evaluate", "load_actor", "main", "winning_temperature"]

#: Offset that keeps evaluation episodes' seeds apart from the training ones.
EVAL_SEED_OFFSET = 1_000_003


def winning_temperature(checkpoint: dict[str, Any]) -> float:
    """The exploration temperature at the end of the winning episode of a ``winner.pt``."""
    if checkpoint.get("kind") != "policy":
        raise ValueError("temperature 'winning' needs a winner.pt (a policy checkpoint)")
    schedule = OmegaConf.create(checkpoint["config"]).exploration
    # any action spec will do: only the schedule is used
    exploration = BoltzmannExploration(Categorical(2), init_temperature=schedule.init_temperature,
                                       min_temperature=schedule.min_temperature, decay=schedule.decay)
    exploration.step(checkpoint["frames"])  # the training schedule itself, not a copy of its formula
    return exploration.temperature.item()


def evaluate(
    path: str | Path, episodes: int = 100, seed: int | None = None, temperature: float | str | None = None
) -> dict[str, Any]:
    """Plays ``episodes`` episodes with the policy saved at ``path``, greedily or at a temperature.

    Args:
        path: a run dir (its ``winner.pt``, else ``last.pt``) or a checkpoint file.
        episodes: number of evaluation episodes (>= 1).
        seed: seed of the evaluation episodes; defaults to the run's seed plus
            :data:`EVAL_SEED_OFFSET`, so they differ from the training episodes.
        temperature: ``None`` for the greedy policy; a number ``> 0`` to sample
            actions from ``softmax(Q / temperature)``; ``"winning"`` for the
            temperature the winner was trained at (:func:`winning_temperature`).

    Returns:
        ``{"checkpoint", "env", "episodes", "temperature", "mean", "std", "threshold",
        "above_threshold", "success_rate", "returns"}``: ``above_threshold`` says whether
        the mean is above the threshold, ``success_rate`` is the share of episodes that are.
    """
    check_positive_int("episodes", episodes)
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63):
        raise ValueError(f"seed must be None or an integer in [0, 2**63); got {seed!r}")
    if not (temperature is None or temperature == "winning"
            or (isinstance(temperature, (int, float)) and temperature > 0)):
        raise ValueError(f"temperature must be None (greedy), a number > 0 or 'winning'; got {temperature!r}")
    checkpoint_path = find_checkpoint(path)
    checkpoint = load_checkpoint(checkpoint_path)
    if temperature == "winning":
        temperature = winning_temperature(checkpoint)
    with torch.random.fork_rng():  # building the actor and sampling actions draw from torch's generator
        return _play(checkpoint_path, checkpoint, episodes, seed, temperature)


def load_actor(checkpoint: dict[str, Any], env: EnvBase) -> DuelingQValueActor:
    """The greedy actor saved in a checkpoint, for ``env``'s specs.

    Args:
        checkpoint: what :func:`~torchrl_novelty.app.checkpoint.load_checkpoint` read: a
            ``winner.pt`` (its policy) or a ``last.pt`` (the online Q-network of its loss).
        env: an env of the checkpoint's task.

    Returns:
        the actor, with the saved weights.
    """
    actor = make_actor(OmegaConf.create(checkpoint["config"]), env)
    if checkpoint["kind"] == "policy":
        # winners saved between 8c41728 and this fix also hold a duplicate "q_network." copy
        actor.load_state_dict({k: v for k, v in checkpoint["actor"].items() if not k.startswith("q_network.")})
    else:
        prefix = "value_network_params."
        params = {k[len(prefix):]: v for k, v in checkpoint["state"]["dqn_loss"].items() if k.startswith(prefix)}
        actor.q_network.load_state_dict(params)
    return actor


def cached_evaluation(run_dir: str | Path, episodes: int = 100, temperature: str | None = None,
                      policy: str = "winner") -> dict[str, Any] | None:
    """:func:`evaluate` of a run's ``winner.pt`` (or ``best.pt``), cached next to it without the per-episode returns.

    The greedy evaluation of the winner is cached in ``eval.json``, the one at the winning
    temperature in ``eval_winning.json``, the greedy one of ``best.pt`` (the best greedy policy
    of the evaluations during training, played here on episodes its selection never saw) in
    ``eval_best.json``. A cache of at least ``episodes`` episodes, of this very checkpoint (its
    SHA-256; not the checkpoint of an earlier run in the dir), is reused; ``episodes=0`` only reads
    the cache. Without the checkpoint (an unsolved run, a run without evaluations, or a clone
    without checkpoints) the cache is returned as it is.

    Args:
        run_dir: a run dir.
        episodes: evaluation episodes to play when the cache has fewer.
        temperature: ``None`` (greedy) or ``"winning"`` (the winner only).
        policy: ``"winner"`` (``winner.pt``) or ``"best"`` (``best.pt``).

    Returns:
        the result of :func:`evaluate` less ``returns``, or ``None`` when there
        is neither a cache nor a checkpoint.

    Examples:
        >>> import tempfile
        >>> from torchrl_novelty.app.evaluate import cached_evaluation
        >>> cached_evaluation(tempfile.mkdtemp()) is None  # no winner, no cache
        True
        >>> cached_evaluation(tempfile.mkdtemp(), policy="last")
        Traceback (most recent call last):
        ...
        ValueError: policy must be 'winner' or 'best'; got 'last'
    """
    if policy not in ("winner", "best"):
        raise ValueError(f"policy must be 'winner' or 'best'; got {policy!r}")
    allowed = "None (greedy) or 'winning'" if policy == "winner" else "None (greedy)"
    if temperature not in (None, "winning") or (policy == "best" and temperature is not None):
        raise ValueError(f"temperature must be {allowed} for the {policy}; got {temperature!r}")
    run_dir = Path(run_dir)
    checkpoint = run_dir / (WINNER_FILE if policy == "winner" else BEST_FILE)
    cache = run_dir / (EVAL_BEST_FILE if policy == "best" else EVAL_FILE if temperature is None else EVAL_WINNING_FILE)

    def play() -> dict[str, Any]:
        played = evaluate(checkpoint, episodes=episodes, temperature=temperature)
        return {k: v for k, v in played.items() if k != "returns"}

    return cached_beside(checkpoint, cache, f"{policy}_sha256",
                         lambda cached: episodes <= 0 or (cached["episodes"] >= episodes and "success_rate" in cached),
                         play if episodes > 0 else None)


def _play(
    checkpoint_path: Path, checkpoint: dict[str, Any], episodes: int, seed: int | None, temperature: float | None
) -> dict[str, Any]:
    cfg = OmegaConf.create(checkpoint["config"])
    seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else seed
    env = make_env(cfg.env.id, seed=seed)
    actor = load_actor(checkpoint, env)
    policy, exploration_type = actor, ExplorationType.DETERMINISTIC
    if temperature is not None:
        temperature = float(temperature)
        policy = actor.exploring(BoltzmannExploration(
            env.action_spec, init_temperature=temperature, min_temperature=temperature, decay=0.0))
        exploration_type = ExplorationType.RANDOM
    returns = []
    torch.manual_seed(seed)  # the sampled actions (inside fork_rng: the caller's generator is left alone)
    with torch.no_grad(), set_exploration_type(exploration_type):
        for _ in range(episodes):
            rollout = env.rollout(max_steps=10**7, policy=policy)
            returns.append(rollout["next", "reward"].sum().item())
    env.close()
    values = torch.tensor(returns)
    threshold = env_threshold(cfg.env.id, cfg.env.threshold)
    mean, std = values.mean().item(), values.std(unbiased=False).item()
    return {
        "checkpoint": str(checkpoint_path), "env": cfg.env.id, "episodes": episodes, "temperature": temperature,
        "mean": mean, "std": std, "threshold": threshold, "above_threshold": mean > threshold,
        "success_rate": (values > threshold).float().mean().item(), "returns": returns,
    }


def _temperature(text: str) -> float | str:
    if text == "winning":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number > 0 or 'winning'; got {text!r}") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_novelty.app.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("path", help="a run dir or a checkpoint file (winner.pt / last.pt)")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes (default 100)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the evaluation episodes")
    parser.add_argument("--temperature", type=_temperature, default=None,
                        help="Boltzmann temperature (> 0) or 'winning' (default: greedy)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    args = parser.parse_args(argv)
    try:
        result = evaluate(args.path, episodes=args.episodes, seed=args.seed, temperature=args.temperature)
    except (FileNotFoundError, CheckpointError, ValueError) as err:
        sys.stderr.write(f"error: {err}\n")
        return 1
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        verdict = "above" if result["above_threshold"] else "not above"
        how = "greedy" if result["temperature"] is None else f"temperature-{result['temperature']:.4g}"
        sys.stdout.write(
            f"{result['env']}: {result['mean']:.2f} ± {result['std']:.2f} over {result['episodes']} {how} "
            f"episodes, {verdict} the threshold {result['threshold']:g}; {result['success_rate']:.0%} of the "
            f"episodes above it ({result['checkpoint']})\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
