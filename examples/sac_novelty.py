"""SAC (TorchRL's SACLoss) with the novelty bonus of eq. 4, scored when the replay buffer is sampled.

The :class:`~torchrl_novelty.transforms.NoveltyReward` is appended to the replay
buffer, so each sampled batch gets ``("next", "intrinsic_reward")`` from the
current detector (the "update" timing of Kubovčik et al., Sensors 2023, Table 4).
The reward SAC learns from is eq. 4, ``reward + beta * intrinsic_reward``,
written to ``("next", "mixed_reward")`` and given to the loss with
``loss.set_keys(reward="mixed_reward")``. The detector is the paper's
autoencoder on standardised observations, trained on the same sampled batch
after the SAC step. ``--no-bonus`` trains plain SAC on the env's reward.

The greedy policy is evaluated every ``--eval-every`` frames; the actor's weights
at the best of these evaluations are kept (as SB3's ``EvalCallback`` keeps its
best model) and, after training, re-evaluated on episodes seeded apart from the
ones that picked them, so the kept policy's score is not the maximum of noisy
evaluations. ``--best-output`` saves those weights.

Dict observations (gymnasium-robotics mazes) take ``--policy-keys`` (concatenated
into the actor's and critics' input) and ``--novelty-key`` (what the detector
reads, e.g. the agent's own state without the goal).

Usage:
    python examples/sac_novelty.py --env MountainCarContinuous-v0 --frames 50000 --seed 0 --beta 0.1
    python examples/sac_novelty.py --env MountainCarContinuous-v0 --frames 50000 --seed 0 --no-bonus
    python examples/sac_novelty.py --env PointMaze_UMaze-v3 --policy-keys observation desired_goal \\
        --novelty-key observation --frames 100000 --output run.json
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import platform
import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import torch
import torchrl
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import CatTensors, Compose, DoubleToFloat, GymEnv, GymWrapper, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_novelty.detectors import AutoEncoder, NormalizedObservations
from torchrl_novelty.objectives import NoveltyLoss
from torchrl_novelty.transforms import NoveltyReward

logger = logging.getLogger(__name__)

#: The actor's and critics' input when ``--policy-keys`` names several keys.
POLICY_INPUT = "policy_input"
#: Added to ``--seed`` to seed the periodic evaluations' episodes, which select the kept policy.
SELECTION_SEED_OFFSET = 10_000
#: Added to ``--seed`` to seed the episodes that re-evaluate the kept policy after training.
REEVALUATION_SEED_OFFSET = 20_000


def make_env(env_id: str, seed: int, policy_keys: Sequence[str] = ("observation",), num_envs: int = 0) -> TransformedEnv:
    """A gymnasium env as TorchRL's SAC examples build it, seeded; ``num_envs > 0`` batches it."""
    if env_id not in gym.registry:
        try:  # the mazes and robots register on import
            import gymnasium_robotics  # noqa: F401
        except ImportError:
            pass
    try:
        if num_envs:  # in this process: GymEnv(num_envs=n) would start n worker processes
            base = GymWrapper(gym.vector.SyncVectorEnv(
                [lambda: gym.make(env_id)] * num_envs, autoreset_mode=gym.vector.AutoresetMode.DISABLED))
        else:
            base = GymEnv(env_id)
    except gym.error.Error as err:  # gymnasium's own message names registered ids; ours names the flag
        raise ValueError(f"--env {env_id!r} could not be made by gymnasium: {err}") from err
    missing = [key for key in policy_keys if key not in base.observation_spec.keys()]
    if missing:
        raise ValueError(
            f"--policy-keys {missing} are not observations of {env_id}; it has "
            f"{sorted(map(str, base.observation_spec.keys()))}"
        )
    transforms = [DoubleToFloat(), StepCounter(), RewardSum()]
    if len(policy_keys) > 1:
        transforms.append(CatTensors(list(policy_keys), POLICY_INPUT, del_keys=False))
    env = TransformedEnv(base, Compose(*transforms))
    env.set_seed(seed)
    return env


def policy_key(policy_keys: Sequence[str]) -> str:
    return policy_keys[0] if len(policy_keys) == 1 else POLICY_INPUT


def make_sac(env: TransformedEnv, in_key: str, hidden: Sequence[int]) -> tuple[ProbabilisticActor, ValueOperator]:
    """A tanh-Gaussian actor and a Q network, as in TorchRL's sota-implementations/sac."""
    action_spec = env.action_spec_unbatched
    n_actions = action_spec.shape[-1]
    actor = ProbabilisticActor(
        TensorDictModule(
            nn.Sequential(MLP(out_features=2 * n_actions, num_cells=list(hidden), activation_class=nn.ReLU),
                          NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=0.1)),
            in_keys=[in_key], out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"], spec=action_spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high, "tanh_loc": False},
        default_interaction_type=InteractionType.RANDOM, return_log_prob=False,
    )
    qvalue = ValueOperator(MLP(out_features=1, num_cells=list(hidden), activation_class=nn.ReLU),
                           in_keys=["action", in_key])
    with torch.no_grad():  # materialise the lazy layers
        td = env.fake_tensordict()
        actor(td)
        qvalue(td)
    return actor, qvalue


@torch.no_grad()
def evaluate(actor: ProbabilisticActor, env: TransformedEnv, max_steps: int) -> dict[str, float]:
    """The greedy (deterministic) policy's first episode in each of ``env``'s sub-envs.

    Returns the mean return and the share of episodes with a positive reward at some step (a success
    for sparse-reward tasks), over ``env.batch_size[0]`` episodes.
    """
    td = env.reset()
    n = env.batch_size[0]
    returns, alive, success = torch.zeros(n), torch.ones(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps):
            td = actor(td)
            td, td_next = env.step_and_maybe_reset(td)
            reward = td["next", "reward"].reshape(n)
            returns += torch.where(alive, reward, 0.0)
            success |= alive & (reward > 0)
            alive &= ~td["next", "done"].reshape(n)
            if not alive.any():
                break
            td = td_next
    return {"mean_return": returns.mean().item(), "success_rate": success.float().mean().item()}


class BestPolicy:
    """The actor's weights at its best greedy evaluation so far (the first of equal bests).

    Examples:
        >>> best = BestPolicy()
        >>> actor = nn.Linear(1, 1)
        >>> best.offer(actor, {"frames": 5000, "mean_return": 10.0})
        True
        >>> best.offer(actor, {"frames": 10000, "mean_return": 10.0})
        False
        >>> best.frames, best.mean_return
        (5000, 10.0)
    """

    def __init__(self) -> None:
        self.frames: int | None = None
        self.mean_return = -float("inf")
        self.state_dict: dict[str, torch.Tensor] | None = None

    def offer(self, actor: nn.Module, evaluation: dict[str, float]) -> bool:
        """Keeps a copy of ``actor``'s weights if ``evaluation`` beats the best so far; says whether it did."""
        if not evaluation["mean_return"] > self.mean_return:
            return False
        self.frames, self.mean_return = int(evaluation["frames"]), evaluation["mean_return"]
        self.state_dict = copy.deepcopy(actor.state_dict())
        return True

    def policy(self, actor: nn.Module) -> nn.Module:
        """A copy of ``actor`` holding the kept weights."""
        if self.state_dict is None:
            raise ValueError("no evaluation was offered, so no policy was kept")
        kept = copy.deepcopy(actor)
        kept.load_state_dict(self.state_dict)
        return kept


def mix_rewards(batch: TensorDictBase, beta: float) -> TensorDictBase:
    """Eq. 4: ``("next", "mixed_reward") = reward + beta * intrinsic_reward``."""
    batch["next", "mixed_reward"] = batch["next", "reward"] + beta * batch["next", "intrinsic_reward"]
    return batch


class Parts:
    """What a run is made of: the envs, the SAC loss and its optimisers, the buffer, the detector."""

    def __init__(self, env: TransformedEnv, eval_env: TransformedEnv, actor: ProbabilisticActor, loss: SACLoss,
                 target_update: SoftUpdate, optimizers: list[torch.optim.Optimizer], buffer: TensorDictReplayBuffer,
                 beta: float) -> None:
        self.env, self.eval_env, self.actor, self.loss = env, eval_env, actor, loss
        self.target_update, self.optimizers, self.buffer, self.beta = target_update, optimizers, buffer, beta
        self.novelty: NoveltyReward | None = None
        self.novelty_loss: NoveltyLoss | None = None
        self.novelty_optimizer: torch.optim.Optimizer | None = None


def build(env_id: str = "MountainCarContinuous-v0", seed: int = 0, frames: int = 40_000, bonus: bool = True,
          beta: float = 0.5, policy_keys: Sequence[str] = ("observation",), novelty_key: str = "observation",
          hidden: Sequence[int] = (64, 64), batch_size: int = 128, lr: float = 3e-4, gamma: float = 0.99,
          eval_episodes: int = 100) -> Parts:
    """Seeds torch and builds a run's :class:`Parts`; ``bonus=False`` leaves the detector out."""
    policy_keys = list(policy_keys)
    torch.manual_seed(seed)
    env = make_env(env_id, seed, policy_keys)
    if novelty_key not in env.observation_spec.keys():
        raise ValueError(f"--novelty-key {novelty_key!r} is not an observation of {env_id}; it has "
                         f"{sorted(map(str, env.observation_spec.keys()))}")
    eval_env = make_env(env_id, seed + SELECTION_SEED_OFFSET, policy_keys, num_envs=eval_episodes)
    actor, qvalue = make_sac(env, policy_key(policy_keys), hidden)

    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", delay_qvalue=True, alpha_init=1.0)
    loss.make_value_estimator(gamma=gamma)
    parts = Parts(
        env=env, eval_env=eval_env, actor=actor, loss=loss,
        target_update=SoftUpdate(loss, eps=0.995),
        optimizers=[torch.optim.Adam(loss.actor_network_params.flatten_keys().values(), lr=lr),
                    torch.optim.Adam(loss.qvalue_network_params.flatten_keys().values(), lr=lr),
                    torch.optim.Adam([loss.log_alpha], lr=lr)],
        buffer=TensorDictReplayBuffer(storage=LazyTensorStorage(frames), batch_size=batch_size),
        beta=beta,
    )
    if bonus:
        n_features = env.observation_spec[novelty_key].shape[-1]
        parts.novelty = NoveltyReward(NormalizedObservations(AutoEncoder(n_features)), in_keys=novelty_key)
        parts.buffer.append_transform(parts.novelty)  # each sampled batch is scored by the current detector
        loss.set_keys(reward="mixed_reward")
        parts.novelty_loss = NoveltyLoss(parts.novelty.detector)
        parts.novelty_loss.set_keys(observation=novelty_key)
        parts.novelty_optimizer = torch.optim.Adam(parts.novelty.detector.parameters(), lr=lr)
    return parts


def update(parts: Parts) -> TensorDictBase:
    """One gradient step on a sampled batch: SAC on eq. 4's reward, then the detector; returns the losses."""
    batch = parts.buffer.sample()
    if parts.novelty is not None:
        mix_rewards(batch, parts.beta)
    losses = parts.loss(batch)
    for optimizer in parts.optimizers:
        optimizer.zero_grad()
    (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
    for optimizer in parts.optimizers:
        optimizer.step()
    parts.target_update.step()
    if parts.novelty is not None:
        parts.novelty_optimizer.zero_grad()
        parts.novelty_loss(batch)["loss_novelty"].backward()
        parts.novelty_optimizer.step()
    return losses.detach()


def train(env_id: str = "MountainCarContinuous-v0", seed: int = 0, frames: int = 40_000, bonus: bool = True,
          beta: float = 0.5, policy_keys: Sequence[str] = ("observation",), novelty_key: str = "observation",
          hidden: Sequence[int] = (64, 64), batch_size: int = 128, init_random_frames: int = 5_000,
          frames_per_batch: int = 1_000, utd_ratio: float = 0.5, lr: float = 3e-4, gamma: float = 0.99,
          eval_every: int = 5_000, eval_episodes: int = 100, eval_max_steps: int = 1_000,
          threshold: float | None = None) -> dict:
    """Trains SAC (with the novelty bonus unless ``bonus=False``) and evaluates the greedy policy.

    Returns a dict with the settings, the periodic evaluations (``frames``, ``mean_return``,
    ``success_rate``), the final one, the first evaluated frame count whose mean reached ``threshold``,
    and ``best``: the kept policy's ``frames`` and ``selection_mean_return`` (its periodic evaluation),
    and its ``mean_return`` and ``success_rate`` over ``eval_episodes`` fresh episodes seeded with
    ``seed + REEVALUATION_SEED_OFFSET`` (``eval_seed``). ``"best_state_dict"`` holds its weights.
    """
    _check(frames=frames, beta=beta, batch_size=batch_size, frames_per_batch=frames_per_batch,
           eval_every=eval_every, eval_episodes=eval_episodes, eval_max_steps=eval_max_steps,
           utd_ratio=utd_ratio, init_random_frames=init_random_frames, lr=lr)
    settings = dict(locals())
    parts = build(env_id, seed, frames, bonus, beta, policy_keys, novelty_key, hidden, batch_size, lr, gamma,
                  eval_episodes)
    collector = Collector(parts.env, parts.actor, frames_per_batch=frames_per_batch, total_frames=frames,
                          init_random_frames=init_random_frames, auto_register_policy_transforms=False)
    collector.set_seed(seed)
    evaluations, best, collected, next_eval, start = [], BestPolicy(), 0, eval_every, time.perf_counter()
    for data in collector:
        parts.buffer.extend(data.reshape(-1))
        collected += data.numel()
        if collected >= init_random_frames:
            for _ in range(int(data.numel() * utd_ratio)):
                update(parts)
        collector.update_policy_weights_()
        if collected >= next_eval or collected >= frames:
            evaluations.append({"frames": collected, **evaluate(parts.actor, parts.eval_env, eval_max_steps)})
            best.offer(parts.actor, evaluations[-1])
            logger.info("%s", evaluations[-1])
            next_eval += eval_every
    collector.shutdown()
    eval_seed = seed + REEVALUATION_SEED_OFFSET
    fresh_env = make_env(env_id, eval_seed, policy_keys, num_envs=eval_episodes)
    reevaluation = evaluate(best.policy(parts.actor), fresh_env, eval_max_steps)
    logger.info("kept best from %d frames, re-evaluated: %s", best.frames, reevaluation)
    seconds = time.perf_counter() - start
    reached = [e["frames"] for e in evaluations if threshold is not None and e["mean_return"] >= threshold]
    return {
        "settings": settings,
        "evaluations": evaluations,
        "final": evaluations[-1],
        "frames_to_threshold": reached[0] if reached else None,
        "best": {"frames": best.frames, "selection_mean_return": best.mean_return, "eval_seed": eval_seed,
                 **reevaluation},
        "best_state_dict": best.state_dict,
        "seconds": seconds,
        "frames_per_second": collected / seconds,
    }


def _check(**values: float) -> None:
    for name, value in values.items():
        if name == "beta":
            if not value >= 0:
                raise ValueError(f"--beta must be >= 0 (eq. 4 adds beta times the bonus); got {value!r}")
        elif name in ("init_random_frames",):
            if not value >= 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0; got {value!r}")
        elif not value > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0; got {value!r}")


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="MountainCarContinuous-v0", help="gymnasium env id")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=40_000, help="env steps of training")
    parser.add_argument("--beta", type=float, default=0.5, help="weight of the novelty bonus (eq. 4)")
    parser.add_argument("--no-bonus", action="store_true", help="plain SAC on the env's reward")
    parser.add_argument("--policy-keys", nargs="+", default=["observation"],
                        help="observation keys the actor and critics read (concatenated)")
    parser.add_argument("--novelty-key", default="observation", help="observation key the detector reads")
    parser.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--init-random-frames", type=int, default=5_000)
    parser.add_argument("--frames-per-batch", type=int, default=1_000, help="frames collected between updates")
    parser.add_argument("--utd-ratio", type=float, default=0.5, help="gradient steps per collected frame")
    parser.add_argument("--eval-every", type=int, default=5_000, help="frames between greedy evaluations")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--eval-max-steps", type=int, default=1_000)
    parser.add_argument("--threshold", type=float, default=None,
                        help="mean greedy return that counts as solved (MountainCarContinuous: 90)")
    parser.add_argument("--output", type=Path, default=None, help="write the result as JSON here")
    parser.add_argument("--best-output", type=Path, default=None,
                        help="torch.save the kept best actor's state_dict here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    result = train(args.env, seed=args.seed, frames=args.frames, bonus=not args.no_bonus, beta=args.beta,
                   policy_keys=args.policy_keys, novelty_key=args.novelty_key, hidden=args.hidden, batch_size=args.batch_size,
                   init_random_frames=args.init_random_frames, frames_per_batch=args.frames_per_batch,
                   utd_ratio=args.utd_ratio,
                   eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                   eval_max_steps=args.eval_max_steps, threshold=args.threshold)
    best_state_dict = result.pop("best_state_dict")
    if args.best_output is not None:
        args.best_output.parent.mkdir(parents=True, exist_ok=True)
        torch.save(best_state_dict, args.best_output)
    result["machine"] = {"cpu": _cpu_name(), "torch_threads": torch.get_num_threads(), "torch": torch.__version__,
                         "torchrl": torchrl.__version__}
    text = json.dumps(result, indent=1)
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text + "\n")
    print(json.dumps({"final": result["final"], "best": result["best"],
                      "frames_to_threshold": result["frames_to_threshold"],
                      "frames_per_second": round(result["frames_per_second"], 1)}))
    return result


if __name__ == "__main__":
    main()
