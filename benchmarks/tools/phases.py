"""Where a frame's time goes: CPU ms per phase of our loop beside the plain-PyTorch loop.

Both loops run at the paper's settings (intrinsic reward, ``timing=update``) for
``--frames`` frames. Ours is ``torchrl_novelty.app.train.train`` itself, with a
callback that wraps the agent's components so that each call ends a phase (the
collection, the buffer's ``extend`` and ``sample``, the two losses, the optimizer
steps, the target update); whatever runs between them is "loop rest" (building
everything before the first frame is left out, in both loops). The plain
loop (``benchmarks/tools/plain_dqn.py``) marks the same phases inline. Time is
``time.thread_time()``, so other processes on the machine inflate it less than
wall time; the two loops alternate for ``--rounds`` rounds and each phase's
median is reported, per frame (warm-up frames included). Results go to
``benchmarks/results/phases.md``.

Example (from the repo root):
    python -m benchmarks.tools.phases --frames 1500 --rounds 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from benchmarks.common import ENVS, RESULTS, ROOT, git_commit
from benchmarks.tools.plain_dqn import run as run_plain
from torchrl_novelty.app.agent import Agent
from torchrl_novelty.app.callbacks import Callback
from torchrl_novelty.app.train import train

OUT = RESULTS / "phases.md"
PHASES = ("collect", "store", "sample + reward", "detector loss", "detector backward + step", "DQN loss",
          "DQN backward + step", "target update", "loop rest")


class PhaseClock:
    """Adds the CPU time since the previous mark to the phase named at each mark."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._last = time.thread_time()

    def mark(self, phase: str) -> None:
        now = time.thread_time()
        self.seconds[phase] += now - self._last
        self._last = now


class PhaseTimer(Callback):
    """Marks the phases of our loop: each agent's components are wrapped when it starts, so that each call
    ends a phase; the optimizer steps end where the next component is called."""

    def __init__(self, clock: PhaseClock) -> None:
        self.clock = clock

    def on_agent_start(self, agent: Agent) -> None:
        clock, parts = self.clock, agent.parts
        clock.mark("setup")

        def ending(phase: str, fn, before: str = "loop rest"):
            def call(*args, **kwargs):
                clock.mark(before)
                out = fn(*args, **kwargs)
                clock.mark(phase)
                return out
            return call

        agent.collect = ending("collect", agent.collect)
        parts.buffer.extend = ending("store", parts.buffer.extend)
        parts.buffer.sample = ending("sample + reward", parts.buffer.sample)
        # the Q-network's backward and step run between its loss and the target update
        parts.target_updater.step = ending("target update", parts.target_updater.step, before="DQN backward + step")
        # the detector's, between its loss and the Q-network's
        dqn_before = "detector backward + step" if parts.novelty_loss is not None else "loop rest"
        parts.dqn_loss.register_forward_pre_hook(lambda *_: clock.mark(dqn_before))
        parts.dqn_loss.register_forward_hook(lambda *_: clock.mark("DQN loss"))
        if parts.novelty_loss is not None:
            parts.novelty_loss.register_forward_pre_hook(lambda *_: clock.mark("loop rest"))
            parts.novelty_loss.register_forward_hook(lambda *_: clock.mark("detector loss"))


def run_ours(env_name: str, frames: int) -> dict[str, float]:
    """CPU seconds per phase of ``train`` over ``frames`` frames."""
    clock = PhaseClock()
    overrides = [f"env={env_name}", "reward=intrinsic", "timing=update", f"budget.max_frames={frames}",
                 "logger.progress=false", "logger.backend=none", "logger.checkpoint_every=0", "threads=1"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    with tempfile.TemporaryDirectory() as run_dir:
        train(cfg, run_dir, callbacks=[PhaseTimer(clock)])
    return {phase: clock.seconds[phase] for phase in PHASES}


def run_plain_phases(env_id: str, frames: int) -> dict[str, float]:
    """CPU seconds per phase of the plain loop over ``frames`` frames."""
    clock = PhaseClock()
    run_plain(env_id, frames, intrinsic=True, mark=clock.mark)
    return {phase: clock.seconds[phase] for phase in PHASES}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1500)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--envs", nargs="+", default=["MountainCar-v0"], choices=list(ENVS))
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    lines = ["# Where a frame's time goes: CPU ms per frame, per phase", "",
             f"Command: `python -m benchmarks.tools.phases {' '.join(argv if argv is not None else sys.argv[1:])}`; "
             f"commit {git_commit()}; torch {torch.__version__}, 1 thread; intrinsic reward, `timing=update`, "
             f"{args.frames} frames (256 warm-up frames without updates included); median of {args.rounds} "
             "alternating rounds (`time.thread_time()`).", ""]
    for env_id in args.envs:
        seconds = {"ours": defaultdict(list), "plain": defaultdict(list)}
        for _ in range(args.rounds):
            for name, result in (("ours", run_ours(ENVS[env_id], args.frames)),
                                 ("plain", run_plain_phases(env_id, args.frames))):
                for phase, value in result.items():
                    seconds[name][phase].append(value)
        per_frame = {name: {phase: statistics.median(values) / args.frames * 1e3 for phase, values in by_phase.items()}
                     for name, by_phase in seconds.items()}
        lines += [f"## {env_id}", "", "| phase | ours ms | plain ms | ours − plain ms |", "|---|---|---|---|"]
        for phase in PHASES:
            ours, plain = per_frame["ours"][phase], per_frame["plain"][phase]
            lines.append(f"| {phase} | {ours:.3f} | {plain:.3f} | {ours - plain:+.3f} |")
        ours, plain = sum(per_frame["ours"].values()), sum(per_frame["plain"].values())
        lines += [f"| **total** | {ours:.3f} | {plain:.3f} | {ours - plain:+.3f} |", ""]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
