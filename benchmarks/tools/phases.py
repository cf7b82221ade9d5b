"""Where a frame's time goes: CPU ms per phase of our loop beside the plain-PyTorch loop.

Both loops run at the paper's settings (intrinsic reward, ``timing=update``) for
``--frames`` frames. Ours is ``torchrl_novelty.app.train.train`` itself, unchanged:
its components are wrapped so that each call ends a phase (the collector's
iteration, the buffer's ``extend`` and ``sample``, the two losses, the optimizer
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
from unittest import mock

import torch
from hydra import compose, initialize_config_dir

import torchrl_novelty.app.train as train_module
from benchmarks.common import ENVS, RESULTS, ROOT, git_commit
from benchmarks.tools.plain_dqn import run as run_plain
from torchrl_novelty.app.builders import Components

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


def _instrumented(parts: Components, clock: PhaseClock) -> Components:
    def ending(phase: str, fn):
        def call(*args, **kwargs):
            clock.mark("loop rest")
            out = fn(*args, **kwargs)
            clock.mark(phase)
            return out
        return call

    parts.buffer.extend = ending("store", parts.buffer.extend)
    parts.buffer.sample = ending("sample + reward", parts.buffer.sample)
    parts.target_updater.step = ending("target update", parts.target_updater.step)
    for module, phase in ((parts.novelty_loss, "detector loss"), (parts.dqn_loss, "DQN loss")):
        module.register_forward_pre_hook(lambda *_: clock.mark("loop rest"))
        module.register_forward_hook(lambda *_, phase=phase: clock.mark(phase))
    return parts


def run_ours(env_name: str, frames: int) -> dict[str, float]:
    """CPU seconds per phase of ``train`` over ``frames`` frames."""
    clock = PhaseClock()
    real_build, real_step, real_collector = train_module.build, train_module._optimizer_step, train_module.Collector

    detector_optimizers = []

    def build(cfg, first_episode=0):
        parts = _instrumented(real_build(cfg, first_episode), clock)
        detector_optimizers.append(parts.novelty_optimizer)
        return parts

    def optimizer_step(optimizer, loss, clip):
        clock.mark("loop rest")
        real_step(optimizer, loss, clip)
        clock.mark("detector backward + step" if optimizer in detector_optimizers else "DQN backward + step")

    class Collector(real_collector):
        def __iter__(self):
            clock.mark("setup")
            for batch in super().__iter__():
                clock.mark("collect")
                yield batch
                clock.mark("loop rest")

    overrides = [f"env={env_name}", "reward=intrinsic", "timing=update", f"budget.max_frames={frames}",
                 "logger.progress=false", "logger.backend=none", "logger.checkpoint_every=0", "threads=1"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    with mock.patch.object(train_module, "build", build), mock.patch.object(train_module, "Collector", Collector), \
            mock.patch.object(train_module, "_optimizer_step", optimizer_step), tempfile.TemporaryDirectory() as run_dir:
        train_module.train(cfg, run_dir)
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
